"""Test helpers shared by the command-line tests: the ``jaxquad`` command in a fresh
process, and the one-line usage error every bad input gives."""

import subprocess
import sys


def run_cli(*args, timeout=180, env=None) -> subprocess.CompletedProcess:
    """``python -m jaxquad.cli ARGS`` in a fresh process; stdout and stderr as text."""
    return subprocess.run(
        [sys.executable, "-m", "jaxquad.cli", *args], capture_output=True, text=True,
        timeout=timeout, env=env,
    )  # fmt: skip


def one_line(err: str, needle: str) -> str:
    """The one line of ``err`` (stripped), asserted to be one and to hold ``needle``."""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], lines
    return lines[0]


def assert_usage_error(out: subprocess.CompletedProcess, needle: str) -> None:
    """A command's usage error: exit status 2, one line on stderr holding ``needle``, no
    traceback."""
    assert out.returncode == 2, out.stderr
    one_line(out.stderr, needle)
    assert "Traceback" not in out.stderr
