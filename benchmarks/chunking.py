"""Chunked vs one-pass ``evaluate`` at large batches, alternated in one process:
``python -m benchmarks.chunking [--batches 8192,65536] [--duration 7.5]``. Prints
M rollout-steps/s (best of 3 after a warm-up) for ``chunk=CHUNK`` and ``chunk=batch``."""

from __future__ import annotations

import argparse
import time


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.chunking")
    p.add_argument("--batches", default="1024,8192,65536")
    p.add_argument("--duration", type=float, default=7.5)
    args = p.parse_args(argv)
    import jax

    import jaxquad as jq

    jq.use_cpu_cores()
    from jaxquad._evaluate import CHUNK

    cfg = jq.Config(duration=args.duration)
    gains = jq.Gains.paper()
    for batch in (int(b) for b in args.batches.split(",")):
        winds = jq.wind_batch([5.0], range(batch))

        def call(c, w=winds):
            return jax.block_until_ready(jq.evaluate(gains, cfg, w, chunk=c))

        calls = {c: (lambda c=c: call(c)) for c in (CHUNK, batch)}
        best = {c: float("inf") for c in calls}
        for f in calls.values():
            f()  # compile and warm up
        for _ in range(3):  # alternated
            for c, f in calls.items():
                t = time.perf_counter()
                f()
                best[c] = min(best[c], time.perf_counter() - t)
        steps = batch * cfg.n_steps
        print(
            f"B={batch} on {jax.device_count()} devices, {cfg.n_steps} steps: "
            + ", ".join(f"chunk={c}: {steps / best[c] / 1e6:.2f} M steps/s" for c in calls),
            flush=True,
        )


if __name__ == "__main__":
    main()
