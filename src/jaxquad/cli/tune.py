"""``jaxquad tune``: run a tuning job (GA, then optax refinement through the simulator),
then print the tuned gains and the held-out table."""

from __future__ import annotations

import os
import time

DEFAULT_OUT = "runs"  # jaxquad tune JOB writes into runs/<job name>/ (git-ignored)


def register(sub) -> None:
    from jaxquad.tuning import bundled_jobs

    t = sub.add_parser(
        "tune", help="run a tuning job (GA + optax refinement)",
        description="Run a tuning job: a GA over the training winds, Adam refinement through "
        "the differentiable rollout, held-out evaluation against the paper's gains. Progress "
        "and notes go to stderr; the tuned gains and the held-out table to stdout.",
    )  # fmt: skip
    t.add_argument("job", help=f"a TOML file or a bundled job name ({', '.join(bundled_jobs())})")
    t.add_argument(
        "--out", metavar="DIR",
        help=f"output folder (default: {DEFAULT_OUT}/<job name>, ignored by git; pass "
        "results/tuning/<job name> to update the committed results)",
    )  # fmt: skip
    t.add_argument(
        "--resume", action="store_true",
        help="continue from the folder's checkpoint (starts afresh when there is none)",
    )  # fmt: skip
    t.set_defaults(func=run)


def run(args) -> None:
    import jax

    from jaxquad import tuning

    job = tuning.find_job(args.job)
    if job.x64:  # the command, not the library, switches x64 on
        jax.config.update("jax_enable_x64", True)
    out = args.out or os.path.join(DEFAULT_OUT, job.name)
    t0 = time.perf_counter()
    summary = tuning.run_job(job, out, resume=args.resume)
    print(tuning.report(out))
    print(
        f"{job.name}: J ga {summary['objective_ga']:.6g}, "
        f"refined {summary['objective_refined']:.6g}, kept {summary['kept']}; "
        f"{time.perf_counter() - t0:.1f} s; outputs in {out}"
    )
