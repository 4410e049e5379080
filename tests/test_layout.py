"""The code base's shape, as invariants: the CLI on top (nothing imports it), no import
circle between the library's modules, no x64 switch below the CLI, importing the library
changes no JAX setting, no file past MAX_FILE_LINES and no function past
MAX_FUNCTION_LINES."""

import ast
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "jaxquad"
MAX_FILE_LINES = 800  # lines per file
MAX_FUNCTION_LINES = 100  # lines per function, its docstring included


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


def _module(path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _cycles(graph) -> list:
    """Import circles among the modules at their top level (a package's __init__ that
    re-exports its own modules is not a circle: those edges are dropped)."""
    edges = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}
    found, state = [], {}

    def visit(m, stack):
        state[m] = "open"
        for d in sorted(edges.get(m, ())):
            if state.get(d) == "open":
                found.append(stack[stack.index(d) :] + [d])
            elif d not in state:
                visit(d, stack + [d])
        state[m] = "done"

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    return found


def _top_level_graph() -> dict:
    """{module: the jaxquad modules it imports at module level}: the imports that run when
    it is imported, where a circle breaks (imports inside functions run later)."""
    files = {_module(p): p for p in sorted(SRC.rglob("*.py"))}
    graph = {}
    for name, path in files.items():
        deps = set()
        for node in ast.parse(path.read_text()).body:
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                mods = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for imported in mods:
                while imported and imported not in files:
                    imported = imported.rpartition(".")[0]
                if imported and imported != name:
                    deps.add(imported)
        graph[name] = deps
    return graph


def test_no_import_circle():
    assert _cycles(_top_level_graph()) == []


def test_the_circle_check_can_fail():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]
    assert _cycles({"p": {"p.x"}, "p.x": {"p"}}) == []  # a package re-exporting its module


def _too_long(paths):
    """[(file, what, lines)] for each file past MAX_FILE_LINES and each function (or
    method) past MAX_FUNCTION_LINES, counted from ``def`` to its last line."""
    out = []
    for p in paths:
        text = p.read_text()
        if text.count("\n") > MAX_FILE_LINES:
            out.append((p.name, "file", text.count("\n")))
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    out.append((p.name, node.name, n))
    return out


def test_files_and_functions_read_in_one_sitting():
    """No file of the library or the benchmarks past MAX_FILE_LINES, no function past
    MAX_FUNCTION_LINES: one concept per file, split by concept."""
    paths = [*sorted(SRC.rglob("*.py")), *sorted((ROOT / "benchmarks").rglob("*.py"))]
    assert _too_long(paths) == []


def test_the_length_check_can_fail(tmp_path):
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    f = tmp_path / "long.py"
    f.write_text(f"def f():\n{body}\n\ndef g():\n    return 1\n")
    assert _too_long([f]) == [("long.py", "f", MAX_FUNCTION_LINES + 1)]
    f.write_text("x = 1\n" * (MAX_FILE_LINES + 1))
    assert _too_long([f]) == [("long.py", "file", MAX_FILE_LINES + 1)]


def test_model_options_are_declared_once():
    """OPTIONS is what Config accepts (its defaults the first values), what the command's
    flags offer, and what docs/model.md §1's table lists."""
    import dataclasses

    import pytest

    import jaxquad as jq
    from jaxquad._config import OPTIONS
    from jaxquad.cli import build_parser

    defaults = {f.name: f.default for f in dataclasses.fields(jq.Config)}
    assert all(defaults[name] == option.values[0] for name, option in OPTIONS.items())
    for name in OPTIONS:
        with pytest.raises(ValueError, match=f"config.{name}: unknown value 'nope'"):
            jq.Config(**{name: "nope"})
    simulate = build_parser()._subparsers._group_actions[0].choices["simulate"]
    flags = {a.dest: a for a in simulate._actions}
    for name, option in OPTIONS.items():
        assert tuple(flags[name].choices) == option.values
        assert flags[name].help.startswith(option.help + " (default: ")
    doc = (ROOT / "docs" / "model.md").read_text()
    for name, option in OPTIONS.items():
        values = ", ".join(f'`"{v}"`' for v in option.values)
        assert f"| `{name}` | {values} | {option.help} |" in doc, name
