"""The ``jaxquad`` command: simulate, evaluate, tune, reproduce, robustness, envelope.

A thin layer over the library, imported by nothing: one module per command, each with a
``register(sub)`` that adds its parser. Code below raises ``ValueError`` (a ``JobError``
among them); here it becomes one line on stderr, prefixed ``jaxquad:``, and exit status 2.
The command, not the library, chooses every CPU core as a device, float64 where asked,
and JAX's persistent compilation cache (``$XDG_CACHE_HOME/jaxquad/jax-compilation``,
default ``~/.cache/...``; ``JAXQUAD_COMPILE_CACHE=0`` turns it off, and
``JAX_COMPILATION_CACHE_DIR`` moves it).
"""

from __future__ import annotations

import os
import sys

from jaxquad.cli import envelope, evaluate, reproduce, robustness, simulate, tune
from jaxquad.cli._common import PREFIX, Parser, UsageError

EXIT_USAGE = 2
COMMANDS = (simulate, evaluate, tune, reproduce, robustness, envelope)


def build_parser() -> Parser:
    p = Parser(prog="jaxquad", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in COMMANDS:
        command.register(sub)
    return p


def compile_cache_dir() -> str | None:
    """The persistent compilation cache folder the command uses, or None when off."""
    if os.environ.get("JAXQUAD_COMPILE_CACHE", "1") == "0":
        return None
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return os.environ["JAX_COMPILATION_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxquad", "jax-compilation")


def _configure_jax(args) -> None:
    import jax

    from jaxquad import use_cpu_cores

    use_cpu_cores()
    if getattr(args, "x64", False):
        jax.config.update("jax_enable_x64", True)
    folder = compile_cache_dir()
    if folder is not None:
        jax.config.update("jax_compilation_cache_dir", folder)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        _configure_jax(args)
        args.func(args)
    except (UsageError, ValueError) as e:
        print(f"{PREFIX}{e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PREFIX}interrupted", file=sys.stderr)
        return 130
    return 0
