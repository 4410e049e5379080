"""The code base's shape, as invariants: the CLI on top (nothing imports it), no x64
switch below it, importing the library changes no JAX setting, files and functions small
enough to read in one sitting."""

import ast
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "jaxquad"
MAX_FILE_LINES = 400
MAX_FUNCTION_LINES = 60


def _library_files():
    return [p for p in sorted(SRC.rglob("*.py")) if "cli" not in p.relative_to(SRC).parts]


def _imports(path):
    names = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names += [node.module] + [f"{node.module}.{a.name}" for a in node.names]
    return names


def test_nothing_below_the_cli_imports_it():
    users = [
        str(p.relative_to(ROOT))
        for p in [*_library_files(), *sorted((ROOT / "benchmarks").rglob("*.py"))]
        if any(n == "jaxquad.cli" or n.startswith("jaxquad.cli.") for n in _imports(p))
    ]
    assert users == []


def test_no_library_module_switches_x64():
    switching = [
        str(p.relative_to(ROOT)) for p in _library_files() if 'jax_enable_x64",' in p.read_text()
    ]
    assert switching == []


def _printed(code):
    """What a fresh Python process prints, as words."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_importing_the_library_changes_no_jax_setting():
    code = (
        "import jax, jaxquad, jaxquad.tuning, jaxquad.reproduce, jaxquad.robustness, "
        "jaxquad.plots; print(jax.config.jax_enable_x64, jax.device_count())"
    )
    assert _printed(code) == ["False", "1"]


def test_use_cpu_cores_gives_one_device_per_core():
    code = "import jax, jaxquad as jq; n = jq.use_cpu_cores(2); print(n, jax.device_count())"
    assert _printed(code) == ["2", "2"]


def test_files_and_functions_are_small():
    long_files, long_functions = [], []
    for p in sorted(SRC.rglob("*.py")):
        text = p.read_text()
        rel = str(p.relative_to(ROOT))
        if text.count("\n") > MAX_FILE_LINES:
            long_files.append((rel, text.count("\n")))
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long_functions.append((rel, node.name, n))
    assert long_files == [] and long_functions == []
