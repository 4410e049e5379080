"""Batch gain tuning (paper section V; docs/model.md §9 and §19), as resumable jobs.

A *job* is a TOML file (``tuning/*.toml``, installed as the package data ``jaxquad.jobs``:
``find_job("paper")`` or a path). It names the laws, the gains to tune and their bounds,
the scenario and ``[config]`` fields, the training and held-out reference paths
(``paths``, ``heldout_paths``: built-in names or ``[waypoints.NAME]`` tables; default the
config's one path), the training and held-out winds (mean speeds x gust seeds), optional
``[objective]`` weights and ``[randomize]`` plant ranges, the search (``[search]``:
the GA or CMA-ES) and the GA and refinement settings. Its objective J(gains) is the mean
flight cost (ISE, eq. 42, plus the optional terms; a diverged flight costs the divergence
penalty ``config.penalty``) over the training flights (paths x winds, path-major) and the
laws. The genome is the log of the tuned gains; every individual flies the same gusts and
plants (common random numbers).

A run goes through phases search -> refine -> heldout -> done: a search, the genetic
algorithm (``jaxquad._ga``, phase "ga") or CMA-ES (the ``cmaes`` package through
``jaxquad._cmaes``, phase "cmaes"), then Adam (optax) through the differentiable rollout,
then held-out evaluation of the kept gains against the paper's on every held-out path. A
job runs in its own dtype (float32 unless ``x64 = true``), whatever the process's default
(``Job.precision``; docs/model.md §19). It checkpoints
atomically, so ``run_job(..., resume=True)`` after a kill gives bitwise the results of an
uninterrupted run, and it locks its folder (``<out>/.lock``) while it runs.

Outputs in the job folder (``jaxquad tune`` writes ``runs/<job name>``, ignored by git,
unless ``--out`` names another; the committed results are ``results/tuning/<job name>``):
best_gains.json, heldout.json (per held-out path), summary.json, history.csv, refine.csv,
convergence.png (with matplotlib), timings.json (seconds, not committed) and
checkpoint.npz; :func:`report` formats the first three for a reader.

Modules: ``_job`` (schema, :class:`Job`, its reference paths), ``_values`` (its value
checks), ``_genome``, ``_objective``, ``_search`` (the two searches),
``_checkpoint``, ``_lock``, ``_log``, ``_run`` (phases), ``_refine`` (the refinement),
``_finish`` (held-out, files, plot), ``_report``, ``_criterion`` (:func:`decide`, the rule
that chooses between two tunings: the bundled jobs' searches, a job's variants). The study
that runs the tunings it compares lives beside the benchmarks (``python -m benchmarks
search``); what it needs of a job is public here: :func:`with_overrides` (a job's variant),
:func:`is_finished`, :func:`heldout_flights`, :class:`RunEvidence` and :func:`decide`.
"""

from jaxquad.tuning._criterion import RunEvidence, decide, heldout_flights
from jaxquad.tuning._finish import kept_name, search_objective
from jaxquad.tuning._genome import LAW_GAINS, gains_to_genome, genome_to_gains
from jaxquad.tuning._job import (
    DEFAULT_BOUNDS,
    SEARCHES,
    Job,
    JobError,
    bundled_jobs,
    find_job,
    load_job,
    parse_job,
    waypoint,
    with_overrides,
    with_search,
)
from jaxquad.tuning._objective import (
    flight_cost,
    make_objective,
    objective_settings,
    plant_draws,
)
from jaxquad.tuning._refine import RefineState
from jaxquad.tuning._report import refinement_text, report
from jaxquad.tuning._run import is_finished, run_job

__all__ = [
    "DEFAULT_BOUNDS",
    "LAW_GAINS",
    "Job",
    "JobError",
    "RefineState",
    "RunEvidence",
    "SEARCHES",
    "bundled_jobs",
    "decide",
    "find_job",
    "flight_cost",
    "gains_to_genome",
    "genome_to_gains",
    "heldout_flights",
    "is_finished",
    "kept_name",
    "load_job",
    "make_objective",
    "objective_settings",
    "parse_job",
    "plant_draws",
    "refinement_text",
    "report",
    "run_job",
    "search_objective",
    "waypoint",
    "with_overrides",
    "with_search",
]
