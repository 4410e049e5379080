"""Rollout-steps per second of ``jaxquad.evaluate`` for a few batch sizes, and optionally
``jax.grad`` of the batch-mean ISE as a multiple of the forward pass.

A small probe for before/after comparisons of the core (see compare_revisions.sh): it
uses only the public API every revision has. Prints one line per measurement, each
starting with a key (``batch B`` or ``grad B``) that compare_revisions.sh collects. The
full benchmark, jaxquad against its NumPy, numba and SciPy peers, is ``python -m
benchmarks.bench`` (this checkout only); the fast numba peer alone is ``python -m
benchmarks.numba_speed``.
"""

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxquad as jq

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--batches", default="1,64,1024", help="comma-separated batch sizes ('' for none)")
p.add_argument("--repeats", type=int, default=3)
p.add_argument("--devices", type=int, default=1, help="JAX CPU devices (sharding, if supported)")
p.add_argument("--grad", type=int, default=0, help="also time jax.grad at this batch (0: no)")
p.add_argument("--jacfwd", action="store_true", help="with --grad: also forward mode (jacfwd)")
p.add_argument("--law", type=int, default=1, choices=(1, 2))
p.add_argument("--dtype", default="float32", choices=("float32", "float64"))
p.add_argument("--duration", type=float, default=30.0, help="flight length [s] (dt = 5 ms)")
p.add_argument(
    "--scenario",
    default="paper",
    choices=("paper", "flight"),
    help="the paper's loop (default) or the flight preset (docs/model.md §17)",
)
p.add_argument("--json", action="store_true", help="print one JSON line per batch instead")
args = p.parse_args()
if args.devices > 1:
    jax.config.update("jax_num_cpu_devices", args.devices)
if args.dtype == "float64":
    jax.config.update("jax_enable_x64", True)
if not args.json:
    print(f"jaxquad from {jq.__file__}")
preset = jq.Config.flight if args.scenario == "flight" else jq.Config
cfg = preset(law=args.law, duration=args.duration)
gains = jq.Gains.paper(jnp.dtype(args.dtype))


def median_s(fn):
    jax.block_until_ready(fn())
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


for b in (int(v) for v in args.batches.split(",") if v):
    winds = jq.wind_batch([5.0], range(b), turbulence=0.2)
    med = median_s(lambda winds=winds: jq.evaluate(gains, cfg, winds).ise)
    rate = b * cfg.n_steps / med
    if args.json:
        row = {"batch": b, "dtype": args.dtype, "devices": jax.device_count(), "median_s": med,
               "steps_per_s": rate, "n_steps": cfg.n_steps, "repeats": args.repeats}  # fmt: skip
        print(json.dumps(row))
    else:
        print(f"batch {b:>6}: {rate / 1e6:7.3f} M rollout-steps/s (median of {args.repeats})")

if args.grad:
    winds = jq.wind_batch([5.0], range(args.grad), turbulence=0.2)

    def loss(g):
        return jq.evaluate(g, cfg, winds).ise.mean()

    fwd, grad = jax.jit(loss).lower(gains).compile(), jax.jit(jax.grad(loss)).lower(gains).compile()
    jacfwd = jax.jit(jax.jacfwd(loss)).lower(gains).compile() if args.jacfwd else None
    calls = {"forward": fwd, "grad": grad, **({"jacfwd": jacfwd} if jacfwd else {})}
    jax.block_until_ready([c(gains) for c in calls.values()])
    times = {k: [] for k in calls}
    for _ in range(args.repeats):  # alternated, so a change in the load hits every one
        for k, fn in calls.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(gains))
            times[k].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in times.items()}
    for k in calls:
        if k == "forward":
            continue
        m = calls[k].memory_analysis()
        mem = m.temp_size_in_bytes + m.argument_size_in_bytes + m.output_size_in_bytes
        mem -= m.alias_size_in_bytes
        key = "grad" if k == "grad" else "jacfwd"
        print(
            f"{key} {args.grad:>6}: {med[k] / med['forward']:7.3f} x forward "
            f"({med[k]:.3f} s vs {med['forward']:.3f} s; XLA memory {mem / 1e6:.0f} MB)"
        )
