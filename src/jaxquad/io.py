"""Files and command lines for the code around the library: the ``jaxquad`` command, the
benchmarks (``python -m benchmarks``) and scripts. The one documented seam to
``jaxquad._io``, and the argument parser whose errors are one line.

Files: :func:`atomic_write` (a reader sees the old file or the new one, never a part),
:func:`write_json` and :func:`read_json` (a ``ValueError`` naming the file), a gains file
(:func:`read_gains`, all six fields), a config's settings as JSON (:func:`config_settings`)
and seed lists such as ``"0-15"`` or ``"0,3,7"`` (:func:`parse_seeds`).

Command lines: :class:`Parser` is argparse whose errors raise :class:`UsageError`, one
line naming the subcommand; the program prints it on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import functools

from jaxquad._io import (
    atomic_write,
    config_settings,
    parse_seeds,
    read_gains,
    read_json,
    write_json,
)

__all__ = [
    "Parser",
    "UsageError",
    "atomic_write",
    "config_settings",
    "parse_seeds",
    "read_gains",
    "read_json",
    "write_json",
]


class UsageError(Exception):
    """A user error: reported as one line on stderr, exit status 2."""


class Parser(argparse.ArgumentParser):
    """argparse whose errors raise :class:`UsageError`: ``"SUBCOMMAND: message"``, the
    subcommand being the parser's ``prog`` after its root program's (``root``, default its
    own ``prog``; its subparsers inherit it), so the program's own name is left to the
    line it prints (``jaxquad: tune: ...``)."""

    def __init__(self, *args, root: str | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.root = self.prog if root is None else root

    def add_subparsers(self, **kwargs):
        """argparse's, whose parsers (of ``parser_class``, default this class, a
        :class:`Parser`) have this parser's root."""
        cls = kwargs.get("parser_class", type(self))
        if not issubclass(cls, Parser):
            raise TypeError(f"Parser.add_subparsers: parser_class must be a Parser, got {cls}")
        kwargs["parser_class"] = functools.partial(cls, root=self.root)
        return super().add_subparsers(**kwargs)

    def error(self, message):
        command = self.prog.removeprefix(self.root).strip()
        raise UsageError(f"{command}: {message}" if command else message)
