"""The headline ratio: jaxquad ``evaluate`` against the fast numba peer, alternated in one
process, plus the flight preset and (optionally) the gradient, at one batch size.

    python -m benchmarks.headline [--batch 1024] [--devices 2] [--rounds 3] [--grad]

Each round times, in turn and for float32 then float64: jaxquad on the default scenario
(law 1, the benchmark's winds of ``benchmarks._flights``), the fast numba peer on the same
winds, and jaxquad on the flight preset (``Config.flight()``, the rigid body with the
side-slip loop, rotors, sampled delayed control; no peer implements it). Every timing is
the best of 2 calls after a warm-up; a figure is the median over rounds, and the ratio
is the median of the per-round ratios, so a load change between rounds cancels. With
``--grad``, ``jax.grad`` of the batch-mean ISE against the forward pass (float32, the
default scenario, law 1), with XLA's memory analysis of the compiled gradient.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time


def _best(fn, calls=2):
    import jax

    jax.block_until_ready(fn())  # warm-up (compile on the first round)
    out = []
    for _ in range(calls):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        out.append(time.perf_counter() - t0)
    return min(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.headline", description=__doc__)
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--devices", type=int, default=2)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--grad", action="store_true")
    args = p.parse_args(argv)
    if min(args.batch, args.devices, args.rounds) < 1:
        print("headline: --batch, --devices and --rounds must be >= 1", file=sys.stderr)
        return 2
    import jaxquad as jq

    jq.use_cpu_cores(args.devices)
    import jax
    import numba
    import numpy as np

    from benchmarks._flights import bench_winds, flight_call, gains_for

    jax.config.update("jax_enable_x64", True)  # the float64 wind grid the peer flies
    print(
        f"jax {jax.__version__}, numba {numba.__version__}, {len(jax.devices())} JAX devices, "
        f"{numba.config.NUMBA_NUM_THREADS} numba threads, batch {args.batch}"
    )
    default = jq.Config(law=1)
    flight = jq.Config.flight()
    winds = bench_winds(args.batch)
    calls = {}
    for dt in ("float32", "float64"):
        calls[("jaxquad", dt)] = flight_call("jaxquad", default, dt, args.batch)
        calls[("numba", dt)] = flight_call("numba", default, dt, args.batch)
        g = gains_for(1, dtype=np.dtype(dt))
        calls[("flight preset", dt)] = lambda g=g: jq.evaluate(g, flight, winds)
    rates = {k: [] for k in calls}
    for r in range(args.rounds):
        for key, fn in calls.items():
            n = (flight if key[0] == "flight preset" else default).n_steps
            rates[key].append(args.batch * n / _best(fn) / 1e6)
        load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
        print(f"round {r + 1}: " + ", ".join(f"{k[0]} {k[1]} {v[-1]:.2f}" for k, v in
              rates.items()) + f" M steps/s (load {load})", flush=True)  # fmt: skip
    for dt in ("float32", "float64"):
        jx, nb, fl = (rates[(k, dt)] for k in ("jaxquad", "numba", "flight preset"))
        ratio = statistics.median(a / b for a, b in zip(jx, nb, strict=True))
        print(
            f"{dt}: jaxquad {statistics.median(jx):.2f}, fast numba {statistics.median(nb):.2f} "
            f"M steps/s: {ratio:.3f}x; flight preset {statistics.median(fl):.2f} M steps/s"
        )
    if args.grad:
        g = gains_for(1, dtype=np.float32)

        def loss(gains):
            return jq.evaluate(gains, default, winds).ise.mean()

        fwd = jax.jit(loss).lower(g).compile()
        grad = jax.jit(jax.grad(loss)).lower(g).compile()
        mem = grad.memory_analysis()
        ratios = [_best(lambda: grad(g)) / _best(lambda: fwd(g)) for _ in range(args.rounds)]
        print(
            f"grad float32 B={args.batch}: {statistics.median(ratios):.2f}x forward "
            f"(rounds {', '.join(f'{x:.2f}' for x in ratios)}); XLA temp "
            f"{mem.temp_size_in_bytes / 1e6:.0f} MB, arguments+outputs "
            f"{(mem.argument_size_in_bytes + mem.output_size_in_bytes) / 1e6:.1f} MB"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
