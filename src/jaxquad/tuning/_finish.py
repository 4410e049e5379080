"""The finish phase: choose the gains, evaluate them on held-out winds, write the outputs.

The search's best (the GA's or CMA-ES's) is kept unless the refinement found a lower
objective; ``summary.json`` names J of the search's best ``objective_search`` and what
was kept ``kept``: "refined", or the search's method ("ga", "cmaes"). (Summaries written
before had ``objective_ga`` and ``kept: "ga"`` whichever the method; :func:`search_objective`
reads both.) Held-out evaluation flies the tuned gains on the nominal plant over the
held-out gust seeds, on each held-out path, plant and delay (``[heldout]``), and the
paper's gains on the job's own plant and delay (:func:`heldout_tables`). Outputs in the job folder:

    best_gains.json   the tuned gains (all six, a gains file for ``--gains``)
    heldout.json      per held-out path, law and mean wind speed: tuned vs paper gains
    summary.json      objectives (search, refined, kept, the paper's gains), settings
    history.csv       one row per search generation; refine.csv one per Adam step
    timings.json      seconds per generation / step and of the run (not committed)
    convergence.png   history and refinement (with matplotlib)

Every file but timings.json depends only on the job, so a rerun reproduces it exactly.
"""

from __future__ import annotations

import math
import os
import time

import jax.numpy as jnp
import numpy as np

import jaxquad as jq
from jaxquad._io import finite_or_none, machine_info, write_csv, write_json
from jaxquad._summary import summarize
from jaxquad.tuning._genome import genome_to_gains
from jaxquad.tuning._objective import (
    n_train_winds,
    objective_settings,
    paper_objective,
    replicated,
)

HISTORY_COLUMNS = ("generation", "best", "median", "worst_finite", "frac_diverged", "best_so_far")
REFINE_COLUMNS = ("step", "objective", "grad_norm", "tries", "accepted")


def write_history(out, meta) -> None:
    write_csv(os.path.join(out, "history.csv"), meta["history"], HISTORY_COLUMNS)


def write_refine(out, meta) -> None:
    write_csv(os.path.join(out, "refine.csv"), meta["refine"], REFINE_COLUMNS)


def _choose(ctx, meta, state):
    """(J of the search's best, the refinement's best, whether it is kept, the final
    genome). The search's J is the one its population evaluation gave (``best_f``), so a
    job without refinement compiles no single-genome objective."""
    search_best_x = replicated(jnp.asarray(state.best_x, ctx.dtype))
    j_search = float(state.best_f)
    refined = meta.get("refine_best", {"objective": math.inf, "genome": None})
    keep = refined["genome"] is not None and refined["objective"] < j_search
    x_final = jnp.asarray(refined["genome"], ctx.dtype) if keep else search_best_x
    return j_search, refined, keep, x_final


def _per_flight_ise(costs) -> list:
    """Each flight's ISE, None where it diverged (JSON has no penalty to mistake)."""
    ise, div = np.asarray(costs.ise, np.float64).ravel(), np.asarray(costs.diverged).ravel()
    return [None if d else float(v) for v, d in zip(ise, div, strict=True)]


def _path_block(job, name, tuned, paper, winds) -> dict:
    """One held-out path: its cells (plant x delay x law: the tuned gains' summary rows and
    per-flight ISE) and, on the job's plant at its delay, the legacy "tuned" and "paper"
    rows. Every delay of a (plant, law) flies one compiled loop, the longest delay sizing
    the delay line (docs/model.md §14)."""
    line = max(job.heldout_delays)
    n_seeds = len(job.heldout_seeds)
    block = {"trained": name in job.paths, "tuned": [], "paper": [], "cells": []}
    for plant in job.heldout_plants:
        base = job.path_config(name, plant)
        if line > 0:
            base = base.replace(control="sampled", delay=line)
        for law in job.laws:
            cfg = base.replace(law=law)
            for d in job.heldout_delays:
                kw = {"delay": d} if line > 0 else {}
                costs = jq.evaluate(tuned, cfg, winds, **kw)
                rows = summarize(costs, law, job.mean_speeds, n_seeds)
                cell = {"plant": plant, "delay": d, "law": law, "rows": rows}
                block["cells"].append({**cell, "ise": _per_flight_ise(costs)})
                if plant == job.config.plant and d == job.config.delay:
                    block["tuned"] += rows
                    paper_costs = jq.evaluate(paper, cfg, winds, **kw)
                    block["paper"] += summarize(paper_costs, law, job.mean_speeds, n_seeds)
    return block


def heldout_tables(job, tuned: jq.Gains, dtype) -> dict:
    """heldout.json: per held-out path (``paths``: {name: {"trained", "tuned", "paper",
    "cells"}}, in the job's order) the tuned gains on every held-out plant and delay
    (``cells``, with each flight's ISE for paired comparisons), and the tuned and the
    paper's gains on the job's own plant and delay ("tuned", "paper"); with the training
    and held-out path names and the shared settings."""
    paper = jq.Gains.paper(dtype)
    winds = jq.wind_batch(job.mean_speeds, job.heldout_seeds, job.direction, job.turbulence)
    per_path = {name: _path_block(job, name, tuned, paper, winds) for name in job.heldout_paths}
    return {
        "train_paths": list(job.paths),
        "heldout_paths": list(job.heldout_paths),
        "mean_speeds": list(job.mean_speeds),
        "seeds": list(job.heldout_seeds),
        "turbulence": job.turbulence,
        "delays": list(job.heldout_delays),
        "plants": list(job.heldout_plants),
        "flight_order": "per cell: mean speed-major, then gust seed",
        "tuned_gains": tuned.to_dict(),
        "paper_gains": paper.to_dict(),
        "paths": per_path,
    }


def search_objective(summary: dict) -> float:
    """J of the search's best in a summary.json, new (``objective_search``) or old
    (``objective_ga``, whichever the method)."""
    return summary["objective_search"] if "objective_search" in summary else summary["objective_ga"]


def kept_name(summary: dict) -> str:
    """What a summary.json kept: "refined" or the search's method; an old summary's
    ``kept: "ga"`` read as its search's method (summaries before [search]: the GA)."""
    kept = summary["kept"]
    if kept == "ga" and "objective_search" not in summary:
        return (summary.get("search") or {}).get("method", "ga")
    return kept


def _summary(ctx, j_search, refined, keep) -> dict:
    job = ctx.job
    return {
        "job": job.name,
        "laws": list(job.laws),
        "tuned_fields": list(job.tune),
        "search": job.search_settings(),
        "objective_search": j_search,  # the search phase's best
        "objective_refined": finite_or_none(refined["objective"]),
        "kept": "refined" if keep else job.search,  # or the search's method: "ga", "cmaes"
        "objective_final": refined["objective"] if keep else j_search,
        **paper_objective(job, ctx.population),
        "penalty": job.config.penalty,
        "generations": job.generations,
        "population": job.ga.pop_size,
        "refine_steps": job.refine_steps,
        "train_winds": n_train_winds(job),
        **objective_settings(job),
        "dtype": str(np.dtype(ctx.dtype)),
    }


def _timings(ctx, meta) -> dict:
    gens, steps = meta["timings"]["generation"], meta["timings"]["refine"]
    return {
        "job": ctx.job.name,
        "seconds_this_run": time.perf_counter() - ctx.t_start,
        "seconds_per_generation_median": float(np.median(gens)) if gens else None,
        "seconds_per_generation": gens,
        "seconds_per_refine_step": steps,
        "seconds_heldout": meta["timings"].get("heldout"),
        "note": "generations and steps of earlier runs of a resumed job included",
        "machine": machine_info(),
    }


def objective_label(job) -> str:
    """The convergence plot's y label: what J is made of."""
    terms = "ISE"
    if job.effort_weight:
        terms += " + effort term"
    if job.saturation_weight:
        terms += " + saturation term"
    if job.pitch_weight:
        terms += " + pitch term"
    if job.roll_weight:
        terms += " + roll term"
    randomised = job.mass_scale_range is not None or job.drag_scale_range is not None
    where = "training flights (randomised plants)" if randomised else "training winds"
    if len(job.paths) > 1:
        where += f" on {len(job.paths)} paths"
    if terms == "ISE":
        return f"J = mean ISE over {where} [m^2]"
    return f"J = mean {terms}\nover {where}"


def _convergence_plot(ctx, meta, summary) -> None:
    from jaxquad import plots

    try:
        plots.pyplot()
    except ImportError:
        ctx.log.note(
            "convergence.png skipped: matplotlib not installed (pip install 'jaxquad[plot]')"
        )
        return
    reference = caption = None
    if summary["objective_paper"] is not None:
        if summary["objective_paper_note"] is None:
            reference = ("paper's gains", summary["objective_paper"])
        else:
            note = summary["objective_paper_note"]
            caption = f"{note[0].upper()}{note[1:]}; their J is not drawn."
    plots.convergence_figure(
        meta["history"], meta["refine"], os.path.join(ctx.out, "convergence.png"),
        f"tuning job '{ctx.job.name}': convergence", objective_label(ctx.job),
        reference=reference, caption=caption, search=ctx.search.label,
    )  # fmt: skip


def finish(ctx, meta, state) -> dict:
    """Choose, evaluate held-out, write every output file; returns the summary."""
    j_search, refined, keep, x_final = _choose(ctx, meta, state)
    tuned = genome_to_gains(x_final, ctx.job.tune, ctx.job.base_gains)
    t0 = time.perf_counter()
    heldout = heldout_tables(ctx.job, tuned, ctx.dtype)
    meta["timings"]["heldout"] = time.perf_counter() - t0  # its compiles included
    summary = _summary(ctx, j_search, refined, keep)
    out = ctx.out
    write_json(os.path.join(out, "best_gains.json"), tuned.to_dict())
    write_json(os.path.join(out, "heldout.json"), heldout)
    write_json(os.path.join(out, "summary.json"), summary)
    write_history(out, meta)
    write_refine(out, meta)
    write_json(os.path.join(out, "timings.json"), _timings(ctx, meta))
    _convergence_plot(ctx, meta, summary)
    return summary
