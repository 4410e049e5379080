"""The benchmark's settings and its command line (``python -m benchmarks.bench --help``).

Bad input raises :class:`UsageError` with a one-line message; the entry point prints it and
exits with status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os

DEFAULT_OUT = os.path.join("results", "bench.json")
DEFAULT_PLOT = os.path.join("results", "scaling.png")


class UsageError(ValueError):
    """A bad command-line value: the message names the flag."""


@dataclasses.dataclass
class Settings:
    batches: tuple = (1, 64, 1024, 8192)
    dtypes: tuple = ("float32", "float64")  # jaxquad's and the numba peer's
    laws: tuple = (1, 2)
    large_laws: tuple = (1,)  # laws timed at batches > 1024 (default: the first of laws)
    repeats: int = 5
    peer_repeats: int = 3
    numpy_batches: tuple = (1, 64, 1024)
    numpy_max_seconds: float = 60.0
    numba: bool = True
    numba_scalar: bool = True
    numba_batches: tuple = (1, 64, 1024)
    scipy: bool = True
    grad_batches: tuple = (64, 1024)
    grad_dtypes: tuple = ("float32",)
    grad_laws: tuple = (1,)
    grad_repeats: int = 3
    ga: bool = True
    ga_job: str = os.path.join("tuning", "paper.toml")
    ga_repeats: int = 3
    check_batch: int = 8
    duration: float = 30.0
    dt: float = 0.005
    horizon_override: bool = False  # --duration / --dt given: applied to the GA job too
    scaling: bool = True  # the sections of benchmarks._scaling
    alt_batches: tuple = (1024,)
    alt_rounds: int = 5
    sweep_batches: tuple = (1, 16, 64, 256, 1024, 4096, 16384, 65536)
    sweep_duration: float = 7.5
    sweep_repeats: int = 2
    durations: tuple = (7.5, 15.0, 30.0, 60.0, 120.0)
    duration_batch: int = 1024
    plot: str = DEFAULT_PLOT
    law2_gains: str = "flying"
    out: str = DEFAULT_OUT
    quick: bool = False
    argv: tuple = ()  # the command line, for the record


QUICK = {
    "batches": (1, 16, 64),
    "numpy_batches": (1, 16),
    "numba_batches": (1, 16, 64),
    "grad_batches": (16,),
    "repeats": 5,
    "peer_repeats": 2,
    "grad_repeats": 2,
    "ga_repeats": 1,
    "check_batch": 4,
    "alt_batches": (64,),
    "alt_rounds": 2,
    "sweep_batches": (1, 64),
    "sweep_duration": 0.5,
    "sweep_repeats": 1,
    "durations": (0.5, 1.0),
    "duration_batch": 16,
}


class Parser(argparse.ArgumentParser):
    """argparse that raises :class:`UsageError` instead of printing usage and exiting."""

    def error(self, message):
        raise UsageError(f"bench: {message}")


def _list(text, name, cast, kind):
    try:
        return tuple(cast(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise UsageError(
            f"--{name}: expected a comma-separated list of {kind}, got {text!r}"
        ) from None


def _ints(text, name):
    vals = _list(text, name, int, "integers")
    if any(v < 1 for v in vals):
        raise UsageError(f"--{name}: values must be >= 1, got {text!r}")
    return vals


def _floats(text, name):
    vals = _list(text, name, float, "numbers")
    if not vals or any(not (math.isfinite(v) and v > 0) for v in vals):
        raise UsageError(f"--{name}: values must be positive numbers, got {text!r}")
    return vals


def _dtypes(text, name):
    vals = tuple(v.strip() for v in text.split(",") if v.strip())
    if not vals or any(v not in ("float32", "float64") for v in vals):
        raise UsageError(f"--{name}: accepted float32, float64 (comma-separated), got {text!r}")
    return vals


def _laws(text, name):
    vals = _ints(text, name)
    if not vals or any(v not in (1, 2) for v in vals):
        raise UsageError(f"--{name}: accepted 1, 2 (comma-separated), got {text!r}")
    return vals


def _add_sizes(a, d: Settings) -> None:
    a(
        "--quick",
        action="store_true",
        help="a smoke run: batches 1,16,64, numpy 1,16, grad 16, fewer repeats",
    )
    a("--batches", help=f"jaxquad batch sizes (default {','.join(map(str, d.batches))})")
    a("--dtypes", help="float32,float64 for jaxquad and the numba peer (default both)")
    a("--laws", help="1,2 (default both)")
    a("--large-laws", help="laws timed at batches > 1024 (default: the first of --laws)")
    a("--repeats", type=int, help=f"timed calls per jaxquad size after a warm-up ({d.repeats})")
    a("--duration", type=float, help="T [s] (default 30; also applied to the GA job)")
    a("--dt", type=float, help="RK4 step [s] (default 0.005; also applied to the GA job)")
    a(
        "--law2-gains",
        choices=["flying", "paper"],
        help="law-2 gain set: 'flying' (paper with mu_v = 3, default) or 'paper' (diverges)",
    )
    a("--check-batch", type=int, help=f"flights in the agreement check ({d.check_batch})")
    a("--out", help=f"json path (default {DEFAULT_OUT})")  # fmt: skip


def _add_peers(a, d: Settings) -> None:
    a("--peer-repeats", type=int, help=f"timed calls per peer size (default {d.peer_repeats})")
    a("--numpy-batches", help="NumPy peer batches (default 1,64,1024)")
    a("--skip-numpy-1024", action="store_true", help="drop batches >= 1024 from the NumPy peer")
    a(
        "--numpy-max-seconds",
        type=float,
        help=f"skip a NumPy batch estimated longer than this (default {d.numpy_max_seconds:g})",
    )
    a("--no-numba", action="store_true", help="skip both numba peers")
    a("--no-numba-scalar", action="store_true", help="skip the naive scalar numba peer")
    a("--numba-batches", help="numba peer batches (default 1,64,1024)")
    a("--no-scipy", action="store_true", help="skip the solve_ivp peer")  # fmt: skip


def _add_extras(a, d: Settings) -> None:
    a("--grad-batches", help="batches for jax.grad (default 64,1024)")
    a("--grad-dtypes", help="dtypes for jax.grad (default float32)")
    a("--grad-laws", help="laws for jax.grad (default 1)")
    a("--grad-repeats", type=int, help=f"timed gradient calls (default {d.grad_repeats})")
    a("--no-grad", action="store_true", help="skip the gradient")
    a("--no-ga", action="store_true", help="skip the GA generation")
    a("--ga-job", help=f"tuning job for the GA generation (default {d.ga_job})")
    a("--ga-repeats", type=int, help=f"timed GA generations after a warm-up ({d.ga_repeats})")
    a("--no-scaling", action="store_true", help="skip the scaling sections and their plot")
    a("--sweep-batches", help="batches of the throughput sweep (default 1,16,...,65536)")
    a("--sweep-duration", type=float, help=f"flight length of the sweep [s] ({d.sweep_duration:g})")
    a("--durations", help="flight lengths [s] of the duration sweep (default 7.5,...,120)")
    a("--alt-rounds", type=int, help=f"alternated jaxquad/numba rounds ({d.alt_rounds})")
    a("--plot", help=f"scaling figure path (default {DEFAULT_PLOT})")


def build_parser(prog="python -m benchmarks.bench", description=None) -> Parser:
    p = Parser(prog=prog, description=description)
    d = Settings()
    for add in (_add_sizes, _add_peers, _add_extras):
        add(p.add_argument, d)
    return p


def _counts(args, s: Settings) -> None:
    for name in ("repeats", "peer_repeats", "grad_repeats", "ga_repeats", "check_batch",
                 "alt_rounds"):  # fmt: skip
        v = getattr(args, name)
        if v is not None:
            if v < 1:
                raise UsageError(f"--{name.replace('_', '-')}: must be >= 1, got {v}")
            setattr(s, name, v)


def _horizon(args, s: Settings) -> None:
    from jaxquad import Config

    for name in ("duration", "dt"):
        v = getattr(args, name)
        if v is not None:
            if not (math.isfinite(v) and v > 0):
                raise UsageError(f"--{name}: must be a positive number, got {v}")
            setattr(s, name, v)
            s.horizon_override = True
    try:
        Config(duration=s.duration, dt=s.dt)
    except ValueError as e:
        raise UsageError(f"--duration/--dt: {e}") from None


def _lists(args, s: Settings) -> None:
    parse = {"batches": _ints, "dtypes": _dtypes, "laws": _laws, "numpy_batches": _ints,
             "numba_batches": _ints, "grad_batches": _ints, "grad_dtypes": _dtypes,
             "grad_laws": _laws, "sweep_batches": _ints, "durations": _floats}  # fmt: skip
    for name, fn in parse.items():
        text = getattr(args, name)
        if text is not None:
            setattr(s, name, fn(text, name.replace("_", "-")))
    s.large_laws = _laws(args.large_laws, "large-laws") if args.large_laws else s.laws[:1]


def settings_from(args) -> Settings:
    """Settings from parsed arguments; ``UsageError`` names a bad flag."""
    s = dataclasses.replace(Settings(), quick=True, **QUICK) if args.quick else Settings()
    _lists(args, s)
    _counts(args, s)
    _horizon(args, s)
    if args.skip_numpy_1024:
        s.numpy_batches = tuple(b for b in s.numpy_batches if b < 1024)
    if args.numpy_max_seconds is not None:
        s.numpy_max_seconds = args.numpy_max_seconds
    s.numba, s.scipy, s.ga = not args.no_numba, not args.no_scipy, not args.no_ga
    s.scaling = s.numba and not args.no_scaling  # the sweeps set jaxquad against numba
    if args.sweep_duration is not None:
        s.sweep_duration = _floats(str(args.sweep_duration), "sweep-duration")[0]
    s.numba_scalar = s.numba and not args.no_numba_scalar
    if args.no_grad:
        s.grad_batches = ()
    for name in ("ga_job", "law2_gains", "out", "plot"):
        if getattr(args, name):
            setattr(s, name, getattr(args, name))
    if s.ga and not os.path.exists(s.ga_job):
        raise UsageError(
            f"--ga-job: {s.ga_job!r} not found (run from the repository root or pass --no-ga)"
        )
    return s
