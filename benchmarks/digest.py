"""Fingerprints of jaxquad's results, to compare revisions bit for bit:
``python -m benchmarks.digest [--batch 256]``.

For float32 and float64, it prints a SHA-256 prefix of the ISE of ``--batch`` of the
benchmark's flights (``benchmarks._flights.bench_winds``, gains of law 1 or 2) on
``Config(law=1)``, ``Config(law=2)`` and ``Config.flight()``, and the gradient of the
batch-mean ISE over 5 s flights of law 1. Run it at two revisions (``PYTHONPATH=<worktree>/src
python -m benchmarks.digest``, as ``benchmarks/compare_revisions.sh`` runs its probe) and
compare the lines: equal hashes are equal costs, bit for bit.
"""

from __future__ import annotations

import argparse
import hashlib
import sys


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.digest", description=__doc__)
    p.add_argument("--batch", type=int, default=256)
    args = p.parse_args(argv)
    if args.batch < 1:
        print("digest: --batch must be >= 1", file=sys.stderr)
        return 2
    import jax
    import numpy as np

    import jaxquad as jq
    from benchmarks._flights import bench_winds, gains_for

    jax.config.update("jax_enable_x64", True)
    winds = bench_winds(args.batch)
    print(f"jaxquad {jq.__file__}, batch {args.batch}")
    for dtype in ("float32", "float64"):
        for name, cfg in (
            ("law 1", jq.Config(law=1)),
            ("law 2", jq.Config(law=2)),
            ("flight", jq.Config.flight()),
        ):
            gains = gains_for(cfg.law, dtype=np.dtype(dtype))
            ise = np.asarray(jq.evaluate(gains, cfg, winds).ise)
            print(f"{dtype} {name:6s} ISE sha256 {hashlib.sha256(ise.tobytes()).hexdigest()[:16]}")
        short = jq.Config(law=1, duration=5.0)
        grad = jax.grad(lambda g, c=short: jq.evaluate(g, c, winds).ise.mean())(
            gains_for(1, dtype=np.dtype(dtype))
        )
        print(f"{dtype} grad, law 1, 5 s: " + " ".join(f"{float(v):.9e}" for v in grad))
    return 0


if __name__ == "__main__":
    sys.exit(main())
