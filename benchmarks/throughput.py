"""Rollout-steps per second of ``jaxquad.evaluate`` for a few batch sizes (float32).

A small probe for before/after comparisons of the core (see compare_revisions.sh): it
uses only the public API every revision has. Prints one line per batch size. The full
benchmark, jaxquad against its NumPy, numba and SciPy peers, is ``python -m benchmarks.bench``
(this checkout only); the fast numba peer alone is ``python -m benchmarks.numba_speed``.
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxquad as jq

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--batches", default="1,64,1024")
p.add_argument("--repeats", type=int, default=3)
p.add_argument("--devices", type=int, default=1, help="JAX CPU devices (sharding, if supported)")
args = p.parse_args()
if args.devices > 1:
    jax.config.update("jax_num_cpu_devices", args.devices)
print(f"jaxquad from {jq.__file__}")
cfg = jq.Config()  # default scenario: 30 s at dt = 5 ms, law 1
gains = jq.Gains.paper(jnp.float32)
for b in (int(v) for v in args.batches.split(",")):
    winds = jq.wind_batch([5.0], range(b), turbulence=0.2)

    def run(winds=winds):
        return jax.block_until_ready(jq.evaluate(gains, cfg, winds).ise)

    run()
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    rate = b * cfg.n_steps / np.median(times)
    print(f"batch {b:>6}: {rate / 1e6:7.3f} M rollout-steps/s (median of {args.repeats})")
