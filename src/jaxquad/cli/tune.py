"""``jaxquad tune``: run a tuning job (GA, then optax refinement through the simulator)."""

from __future__ import annotations

import os
import time


def register(sub) -> None:
    t = sub.add_parser("tune", help="run a tuning job (GA + optax refinement)")
    t.add_argument("job", help="TOML job file, e.g. tuning/paper.toml")
    t.add_argument("--out", help="output folder (default results/tuning/<job name>/)")
    t.add_argument("--resume", action="store_true", help="continue from the folder's checkpoint")
    t.set_defaults(func=run)


def run(args) -> None:
    import jax

    from jaxquad import tuning

    job = tuning.load_job(args.job)
    if job.x64:  # the command, not the library, switches x64 on
        jax.config.update("jax_enable_x64", True)
    out = args.out or os.path.join("results", "tuning", job.name)
    t0 = time.perf_counter()
    summary = tuning.run_job(job, out, resume=args.resume)
    print(
        f"{job.name}: J ga {summary['objective_ga']:.6g}, "
        f"refined {summary['objective_refined']:.6g}, kept {summary['kept']}; "
        f"{time.perf_counter() - t0:.1f} s; outputs in {out}"
    )
