"""``jaxquad tune``: run a tuning job (a search, the GA or CMA-ES, then optax refinement
through the simulator), then print the tuned gains and the held-out table."""

from __future__ import annotations

import os
import time

DEFAULT_OUT = "runs"  # jaxquad tune JOB writes into runs/<job name>/ (git-ignored)


def register(sub) -> None:
    from jaxquad.tuning import SEARCHES, bundled_jobs

    t = sub.add_parser(
        "tune", help="run a tuning job (GA or CMA-ES search + optax refinement)",
        description="Run a tuning job: a search (the GA or CMA-ES, as the job's [search] "
        "method says) over the training winds, Adam refinement through the differentiable "
        "rollout, held-out evaluation against the paper's gains. Progress and notes go to "
        "stderr; the tuned gains and the held-out table to stdout.",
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
    t.add_argument(
        "--search", choices=SEARCHES, metavar="|".join(SEARCHES),
        help="the search method, over the job's [search] method (default: the job's)",
    )  # fmt: skip
    t.add_argument(
        "--search-seed", type=int, metavar="S",
        help="the search's seed, over the job's [search] seed (default: the job's; the "
        "training plants keep the job's seed, so every search seed flies the same batch)",
    )  # fmt: skip
    t.set_defaults(func=run)


def run(args) -> None:
    from jaxquad import tuning

    job = tuning.find_job(args.job)  # it runs in its own dtype (x64 = true: float64)
    job = tuning.with_search(job, args.search, args.search_seed)
    out = args.out or os.path.join(DEFAULT_OUT, job.name)
    t0 = time.perf_counter()
    summary = tuning.run_job(job, out, resume=args.resume)
    print(tuning.report(out))
    print(
        f"{job.name}: J {job.search} {summary['objective_search']:.6g}, "
        f"{tuning.refinement_text(summary)}; {time.perf_counter() - t0:.1f} s; outputs in {out}"
    )
