"""Running a job: the search phase, the refinement phase, then the finish (``_finish.py``).

Phases search -> refine -> heldout -> done, the search phase named by its method ("ga" or
"cmaes", ``_search.py``). The search (the GA, ``jaxquad._ga``, one jit-compiled ask /
evaluate / tell per generation; or CMA-ES, ``jaxquad._cmaes``) looks for log-gains within
the bounds; the refinement (``_refine``: Adam steps through the differentiable rollout,
each kept only where the objective falls) then starts from its best. The job
checkpoints every ``checkpoint_every`` generations / steps and at each phase's end, so a
killed job resumed with ``resume=True`` produces bitwise the same results as an
uninterrupted one (docs/model.md §19).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._io import remove_orphans
from jaxquad.tuning import _finish, _refine
from jaxquad.tuning._checkpoint import (
    damaged,
    load_checkpoint,
    restore,
    save_checkpoint,
)
from jaxquad.tuning._job import Job, JobError
from jaxquad.tuning._lock import job_lock
from jaxquad.tuning._log import Log
from jaxquad.tuning._objective import make_objective, replicated
from jaxquad.tuning._refine import RefineState
from jaxquad.tuning._search import Search, make_search


@dataclasses.dataclass
class RunContext:
    """What every phase of one run shares."""

    job: Job
    out: str
    log: Log
    dtype: object
    lower: jax.Array  # (D,) log-bounds
    upper: jax.Array
    single: object  # jit J(genome)
    population: object  # jit (P, D) -> ((P,), diverged fraction)
    t_start: float
    search: Search  # the search phase's method


def run_job(job: Job, out: str, resume: bool = False, log=None) -> dict:
    """Run (or, with ``resume``, continue) a tuning job: search, refine, held-out.

    While it runs the folder is locked (``out/.lock``). The job runs in its own dtype
    (``job.dtype``: float32 unless ``x64 = true``), inside ``job.precision()``, a scoped
    ``jax.enable_x64``: the process's default does not change what the job computes, and
    the global flag is left as it is. A killed job resumed gives bitwise the results of
    an uninterrupted run.

    Args:
        job: the job.
        out: the job folder (created if missing): checkpoint and output files.
        resume: continue from the folder's checkpoint (start afresh when there is none).
        log: the stream for notes and progress (default: ``sys.stderr`` at call time).

    Returns:
        The run's summary, as written to ``out/summary.json``.

    Raises:
        JobError: for a damaged checkpoint, a busy folder or a checkpoint of another job
            file or search, raised before any file of ``out`` changes.
    """
    log = log if isinstance(log, Log) else Log(log)
    with job.precision(), job_lock(out, job.name, log):
        ctx = _context(job, out, log, job.dtype)
        meta, state, arrays = _start(ctx, resume)
        for name in remove_orphans(out):
            log.note(f"{out}: removed {name}, left by a write that was cut short")
        state = _search_phase(ctx, meta, state)
        if meta["phase"] == "refine":
            _refine_phase(ctx, meta, state, arrays)
        summary = _finish.finish(ctx, meta, state)
        meta["phase"] = "done"
        checkpoint(ctx, meta, state)
        return summary


def _context(job, out, log, dtype) -> RunContext:
    lower = jnp.log(jnp.asarray(job.lower, dtype))
    upper = jnp.log(jnp.asarray(job.upper, dtype))
    single, population = make_objective(job)
    search = make_search(job, lower, upper, population, dtype)
    t0 = time.perf_counter()
    return RunContext(job, out, log, dtype, lower, upper, single, population, t0, search)


def _start(ctx: RunContext, resume: bool):
    """(meta, search state, checkpoint arrays) of a fresh run or of the checkpoint resumed."""
    job, search = ctx.job, ctx.search
    template = search.init()
    ck = load_checkpoint(ctx.out) if resume else None
    if ck is None:
        if resume:
            ctx.log.note(f"--resume: no checkpoint in {ctx.out}; starting {job.name} afresh")
        meta = {"source_hash": job.source_hash, "search": job.search_settings(),
                "phase": search.method, "history": [], "refine": []}  # fmt: skip
        meta["timings"] = {"generation": [], "refine": []}
        return meta, search.place(template), {}
    meta, arrays = ck
    if meta["source_hash"] != job.source_hash:
        raise JobError(f"--resume: the checkpoint in {ctx.out} belongs to a different job file")
    # a checkpoint from before [search] existed was made by the GA with the job's seed
    made_by = meta.setdefault("search", {"method": "ga", "seed": job.seed})
    if made_by != job.search_settings():
        raise JobError(
            f"--resume: the checkpoint in {ctx.out} was made by the search {made_by}, this run "
            f"asks for {job.search_settings()}; resume with the same search or rerun without "
            "--resume"
        )
    meta.setdefault("timings", {"generation": [], "refine": []})
    state = search.place(restore(ctx.out, arrays, search.method, template, search.to_array))
    ctx.log.note(f"resuming {job.name} at phase {meta['phase']}")
    return meta, state, arrays


def is_finished(job: Job, out: str) -> bool:
    """Whether ``out`` holds a finished run of ``job``: its summary.json and a checkpoint
    at phase "done" made by the same job file and search (what ``run_job(job, out,
    resume=True)`` would only read back)."""
    if not os.path.exists(os.path.join(out, "summary.json")):
        return False
    ck = load_checkpoint(out)
    if ck is None:
        return False
    meta = ck[0]
    return (
        meta["phase"] == "done"
        and meta["source_hash"] == job.source_hash
        and meta.get("search") == job.search_settings()
    )


def checkpoint(ctx: RunContext, meta, state, refine=None) -> None:
    """The checkpoint, and history.csv as it stands."""
    save_checkpoint(ctx.out, meta, state, refine, prefix=ctx.search.method)
    _finish.write_history(ctx.out, meta)


def _due(done: int, total: int, every: int) -> bool:
    return done % every == 0 or done == total


# --------------------------------------------------------------------------- search


def _history_row(generation, fit, div, state) -> dict:
    fit = np.asarray(fit, dtype=np.float64)
    finite = fit[np.isfinite(fit)]
    return {
        "generation": generation,
        "best": float(finite.min()) if finite.size else math.inf,
        "median": float(np.median(finite)) if finite.size else math.inf,
        "worst_finite": float(finite.max()) if finite.size else math.inf,
        "frac_diverged": float(div),
        "best_so_far": float(state.best_f),
    }


def _search_phase(ctx: RunContext, meta, state):
    """Generations until ``job.generations``; the search state at the end."""
    if meta["phase"] != ctx.search.method:
        return state
    job = ctx.job
    generation = ctx.search.generation
    while len(meta["history"]) < job.generations:
        t0 = time.perf_counter()
        state, fit, div = jax.block_until_ready(generation(state))
        seconds = time.perf_counter() - t0
        g = len(meta["history"]) + 1
        meta["history"].append(_history_row(g, fit, div, state))
        meta["timings"]["generation"].append(seconds)
        best = meta["history"][-1]["best_so_far"]
        ctx.log.progress(
            f"{job.name} {ctx.search.label}",
            g,
            job.generations,
            f"best J {best:.5g} ({seconds:.2f} s/gen)",
        )
        if _due(g, job.generations, job.checkpoint_every):
            if g == job.generations:
                meta["phase"] = "refine"
            checkpoint(ctx, meta, state)
    return state


# --------------------------------------------------------------------------- refinement


def _refine_start(ctx: RunContext, meta, state, arrays, opt, objectives) -> RefineState:
    """The refinement's state: from the checkpoint, else at the search's best (its J from
    ``objectives``, the candidates' batched objective)."""
    x0 = replicated(jnp.asarray(state.best_x, ctx.dtype))
    template = _refine.init(x0, jnp.asarray(math.inf, ctx.dtype), opt)
    if not any(k.startswith("refine") for k in arrays):
        j0 = _refine.start_objective(x0, objectives, ctx.job.backtracks)
        return replicated(_refine.init(x0, j0, opt))
    carry = restore(ctx.out, arrays, "refine", template)
    if int(carry.step) != len(meta["refine"]):
        raise damaged(ctx.out, f"refine step {int(carry.step)} but {len(meta['refine'])} rows")
    return replicated(carry)


def _refine_phase(ctx: RunContext, meta, state, arrays) -> None:
    """Refinement steps (``_refine``), if the job has any, then the move to the held-out
    phase. A job with ``refine_steps = 0`` compiles and flies no single-genome objective."""
    carry = _refine_steps(ctx, meta, state, arrays) if ctx.job.refine_steps else None
    meta["phase"] = "heldout"
    checkpoint(ctx, meta, state, carry)
    _finish.write_refine(ctx.out, meta)


def _refine_steps(ctx: RunContext, meta, state, arrays) -> RefineState:
    """Steps until ``job.refine_steps`` or the first that finds no lower J; records the
    kept iterate as meta["refine_best"] and returns the refinement's state."""
    job = ctx.job
    opt = _refine.optimizer(job.learning_rate, job.clip_norm)

    def objectives(genomes):  # every candidate of a step in one batched call
        return ctx.population(genomes)[0]

    carry = _refine_start(ctx, meta, state, arrays, opt, objectives)
    value_and_grad = jax.jit(jax.value_and_grad(ctx.single))

    while len(meta["refine"]) < job.refine_steps and not meta.get("refine_stopped"):
        t0 = time.perf_counter()
        carry, row = _refine.step(
            carry, value_and_grad, objectives, opt, ctx.lower, ctx.upper, job.backtracks
        )
        meta["timings"]["refine"].append(time.perf_counter() - t0)
        meta["refine"].append({"step": len(meta["refine"]), **row})
        meta["refine_stopped"] = not row["accepted"]
        k = len(meta["refine"])
        what = f"J {row['objective']:.5g}" + ("" if row["accepted"] else ", no lower J: stops")
        ctx.log.progress(f"{job.name} refine", k, job.refine_steps, what)
        if _due(k, job.refine_steps, job.checkpoint_every) or meta["refine_stopped"]:
            checkpoint(ctx, meta, state, carry)
    meta["refine_best"] = {
        "objective": float(carry.objective),
        "genome": np.asarray(carry.params).tolist(),
    }
    return carry
