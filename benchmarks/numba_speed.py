"""Rollout-steps per second of the fast numba peer, float32 and float64, at one batch size.

    python -m benchmarks.numba_speed [--batch 1024] [--repeats 5] [--law 1]

The default scenario (30 s at dt = 5 ms, law 1) on the benchmark's gusty winds of flight i
(mean speed 5, 1, 10, 0 m/s in turn, I_h = 0.2, gust seed i), so the number is the one
``python -m benchmarks.bench`` reports for the numba peer. One untimed call per dtype
(compile and thread start), then the median of ``--repeats`` timed calls. Prints the load
average with each figure: timings mean something only on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np


def measure(batch: int, repeats: int, law: int, duration: float = 30.0, dt: float = 0.005):
    """{dtype name: (M rollout-steps/s, [seconds of each timed call])}. Needs x64 (the
    float64 wind grid)."""
    import jaxquad as jq
    from benchmarks._flights import bench_winds, gains_for, peer_gains, wind_grids
    from benchmarks.peers import numba_evaluate, time_major

    cfg = jq.Config(law=law, duration=duration, dt=dt)
    grid = wind_grids(bench_winds(batch), cfg)
    gains = peer_gains(gains_for(law))
    out = {}
    for dtype in (np.float32, np.float64):
        wind = time_major(grid, dtype)
        numba_evaluate(gains, wind, law=law, dt=dt, duration=duration)  # compile, warm up
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            numba_evaluate(gains, wind, law=law, dt=dt, duration=duration)
            times.append(time.perf_counter() - t0)
        out[np.dtype(dtype).name] = (batch * cfg.n_steps / statistics.median(times) / 1e6, times)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.numba_speed", description=__doc__)
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--law", type=int, choices=(1, 2), default=1)
    args = p.parse_args(argv)
    if args.batch < 1 or args.repeats < 1:
        print("numba_speed: --batch and --repeats must be >= 1", file=sys.stderr)
        return 2
    import jax
    import numba

    jax.config.update("jax_enable_x64", True)  # the float64 wind grid the peers fly
    print(f"numba {numba.__version__}, {numba.config.NUMBA_NUM_THREADS} threads")
    for name, (rate, times) in measure(args.batch, args.repeats, args.law).items():
        load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
        print(
            f"numba fast peer {name} law {args.law} B={args.batch}: {rate:.2f} M rollout-steps/s "
            f"(median of {len(times)}: {statistics.median(times):.3f} s; load average {load})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
