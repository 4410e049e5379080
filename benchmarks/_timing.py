"""Timing helpers of the benchmark: the log line, timed calls, relative differences."""

from __future__ import annotations

import sys
import time

import numpy as np


def log(msg: str, t0: float | None = None) -> None:
    """One progress line on stderr, stamped with the seconds since ``t0``."""
    stamp = f"[{time.perf_counter() - t0:7.1f} s] " if t0 is not None else ""
    print(f"bench: {stamp}{msg}", file=sys.stderr, flush=True)


def _block(x):
    import jax

    return jax.block_until_ready(x)


def timed(fn, repeats: int, warmup: bool = True):
    """(first-call seconds or None, [seconds of each timed call], last output); every call
    waits for JAX's asynchronous results."""
    first, out = None, None
    if warmup:
        t0 = time.perf_counter()
        out = _block(fn())
        first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = _block(fn())
        times.append(time.perf_counter() - t0)
    return first, times, out


def rel(a, b):
    """Elementwise |a - b| / |b| (0 where both are 0, inf where only b is)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    den = np.abs(b)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, np.abs(a - b) / den, np.where(a == b, 0.0, np.inf))
