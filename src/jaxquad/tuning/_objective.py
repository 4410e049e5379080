"""The tuning objective (paper section V, docs/model.md §19).

J(gains) is the mean, over the training flights (every training path x mean speed x gust
seed, §3-4) and over the job's laws, of the flight cost: the ISE (eq. 42, §8), plus
``effort`` x the flight's control effort, ``pitch_weight`` x max(0, peak_pitch -
pitch_limit)^2 and ``roll_weight`` x max(0, peak_roll - roll_limit)^2. A diverged flight
costs the divergence penalty ``config.penalty`` alone (§8). With a ``[randomize]``
section each training flight flies its own plant, mass and drag scaled by factors drawn
once from the job's seed (§15): n_paths x n_winds draws in one call, path-major (path i
flies draws [i n_winds, (i + 1) n_winds)). Every individual flies the same gusts and
plants (common random numbers). With one path (no ``paths`` key) all of this is the
single-path objective it always was, bit for bit.

Precision: a job computes in its own dtype (``Job.dtype``: float32 unless ``x64 = true``),
whatever the process's default. Everything here builds its arrays inside
``Job.precision()`` (a scoped ``jax.enable_x64``), and the functions
:func:`make_objective` returns enter it on every call, so a float32 job flies float32 in a
process with x64 on, and an x64 job float64 in one without.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

import jaxquad as jq
from jaxquad._evaluate import batch_mesh
from jaxquad.tuning._genome import gains_to_genome, genome_to_gains
from jaxquad.tuning._job import Job

# fold_in constant of the plant draws' key (the GA uses PRNGKey(seed) itself)
_PLANT_STREAM = 0x504C414E  # "PLAN"


def plant_draws(job: Job, n_flights: int, dtype=None):
    """The training plants' scale factors ([randomize], docs/model.md §15).

    Drawn from the job's ranges with a key from the job's seed, the same draws every call
    (common random numbers): uniformly inside each range, or with ``[randomize] draw =
    "corners"`` at one of its two ends with probability 1/2 each (the four mass/drag
    corners of the robustness check, docs/model.md §20).

    Args:
        job: the job.
        n_flights: the number of draws (training paths x winds, path-major).
        dtype: the draws' dtype (default the job's, ``Job.dtype``).

    Returns:
        (mass_scale, drag_scale), each (n_flights,); a factor the job does not randomise
        is all ones. None when the job randomises nothing.
    """
    if job.mass_scale_range is None and job.drag_scale_range is None:
        return None
    dtype = job.dtype if dtype is None else dtype
    with job.precision():
        key = jax.random.fold_in(jax.random.PRNGKey(job.seed), _PLANT_STREAM)
        out = []
        ranges = (job.mass_scale_range, job.drag_scale_range)
        for k, rng in zip(jax.random.split(key), ranges, strict=True):
            if rng is None:
                out.append(jnp.ones((n_flights,), dtype))
            else:
                u = jax.random.uniform(k, (n_flights,), dtype, rng[0], rng[1])
                if job.plant_draw == "corners":  # the same key: an end where u falls nearer
                    u = jnp.where(u < (rng[0] + rng[1]) / 2, rng[0], rng[1]).astype(dtype)
                out.append(u)
    return tuple(out)


def flight_cost(costs: jq.Costs, job: Job):
    """The per-flight cost the objective averages (docs/model.md §19).

    ISE + effort x effort + saturation x the fraction of saturated steps + pitch_weight x
    max(0, peak_pitch - pitch_limit)^2 + roll_weight x max(0, peak_roll - roll_limit)^2;
    the penalty alone (``costs.ise``) for a diverged flight.

    Args:
        costs: :class:`jaxquad.Costs` of any batch shape.
        job: the job, whose [objective] weights and limits apply.

    Returns:
        The cost [m^2 for the ISE term], shaped like ``costs.ise``; with every weight 0
        it is ``costs.ise`` itself (the paper's objective, bit for bit).
    """
    extra = None
    if job.effort_weight:
        extra = job.effort_weight * costs.effort
    if job.saturation_weight:
        term = job.saturation_weight * costs.saturation
        extra = term if extra is None else extra + term
    for weight, peak, limit in (
        (job.pitch_weight, costs.peak_pitch, job.pitch_limit),
        (job.roll_weight, costs.peak_roll, job.roll_limit),
    ):
        if weight:
            term = weight * jnp.maximum(peak - limit, 0.0) ** 2
            extra = term if extra is None else extra + term
    if extra is None:
        return costs.ise
    return jnp.where(costs.diverged, costs.ise, costs.ise + extra)


def n_train_winds(job: Job) -> int:
    """Winds of the training batch (mean speeds x gust seeds), flown on every path."""
    return len(job.mean_speeds) * len(job.train_seeds)


def training_runs(job: Job, n_winds: int, dtype=None) -> list:
    """[(config, plant or None)] of the training flights, one per training path and law,
    path-major: the job's config on the path with the law, and for a randomised job the
    path's slice of the plant draws (one plant per wind); ``dtype`` default the job's."""
    dtype = job.dtype if dtype is None else dtype
    with job.precision():
        return _training_runs(job, n_winds, dtype)


def _training_runs(job: Job, n_winds: int, dtype) -> list:
    draws = plant_draws(job, len(job.paths) * n_winds, dtype)
    runs = []
    for i, name in enumerate(job.paths):
        phys = None
        if draws is not None:  # one plant per flight (scaled_physical broadcasts every leaf)
            part = [d[i * n_winds : (i + 1) * n_winds] for d in draws]
            phys = jq.scaled_physical(job.config.physical(dtype), *part)
        config = job.path_config(name)
        runs += [(config.replace(law=law), phys) for law in job.laws]
    return runs


def in_precision(job: Job, fn):
    """``fn`` called inside ``job.precision()``, whatever the caller's precision."""

    @functools.wraps(fn)
    def call(*args):
        with job.precision():
            return fn(*args)

    return call


def make_objective(job: Job, seeds=None):
    """The job's objective J(genome): the single and the population version.

    Common random numbers: one wind batch, flown on every training path, and, for a
    randomised job, one plant per flight (:func:`plant_draws`, :func:`training_runs`).
    Every (path, law) flies as many flights, so the mean of their means is the mean over
    all flights.

    Args:
        job: the job.
        seeds: the gust seeds of the wind batch (default ``job.train_seeds``).

    Returns:
        (single, population): ``single(genome)`` maps a (D,) genome to J, a scalar;
        ``population(genomes)`` maps (P, D) to ((P,) J, the fraction of flights that
        diverged). Both are jit-compiled and run in the job's precision
        (``Job.precision``; pass genomes of ``job.dtype``); ``single`` is differentiable.
    """
    with job.precision():
        return _make_objective(job, job.train_seeds if seeds is None else seeds)


def _make_objective(job: Job, seeds):
    winds = jq.wind_batch(job.mean_speeds, seeds, job.direction, job.turbulence)
    runs = training_runs(job, int(winds.speed.shape[0]), job.dtype)

    def costs(gains):
        return [jq.evaluate(gains, c, winds, phys) for c, phys in runs]

    def population(genomes):
        gains = genome_to_gains(genomes, job.tune, job.base_gains)
        cs = costs(gains)
        j = sum(flight_cost(c, job).mean(axis=-1) for c in cs) / len(cs)
        div = sum(c.diverged.mean() for c in cs) / len(cs)
        return j, div

    def single(genome):
        gains = genome_to_gains(genome, job.tune, job.base_gains)
        return sum(flight_cost(c, job).mean() for c in costs(gains)) / len(runs)

    return in_precision(job, jax.jit(single)), in_precision(job, jax.jit(population))


def replicated(tree):
    """``tree`` replicated on every device of the batch mesh (``evaluate`` shards the winds
    over it, docs/model.md §10), as the jitted objective and phases return their arrays:
    a fresh state or one read back from a checkpoint then hits the same compiled step
    instead of compiling a second one."""
    mesh = batch_mesh()
    return tree if mesh is None else jax.device_put(tree, NamedSharding(mesh, PartitionSpec()))


def paper_note(j: float, div: float, penalty: float) -> str | None:
    """What the paper gains' J is made of when some of their training flights diverged
    (each contributes the penalty, so div x penalty of the mean J is penalty); else None."""
    if not div > 0:
        return None
    return (
        f"the paper's gains diverge on {100 * div:.3g}% of the training flights; each counts "
        f"as the divergence penalty config.penalty = {penalty:g} m^2 (not a measured error), "
        f"so {div * penalty:.6g} of this J = {j:.6g} is penalty"
    )


def paper_objective(job: Job, population) -> dict:
    """J of the paper's gains on the training batch, the fraction of its flights that
    diverged and, when some did, a note that J is then made of the divergence penalty.
    All None when the job's fixed gains are not the paper's (J would mean another set)."""
    dtype = job.dtype
    paper = jq.Gains.paper(dtype)
    if any(getattr(job.base_gains, n) != getattr(paper, n) for n in jq.Gains._fields):
        return {"objective_paper": None, "objective_paper_diverged": None,
                "objective_paper_note": None}  # fmt: skip
    genome = replicated(gains_to_genome(paper, job.tune).astype(dtype))
    # the population objective is compiled for pop_size individuals: fly P copies
    js, div = population(jnp.tile(genome, (job.ga.pop_size, 1)))
    j, div = float(js[0]), float(div)
    note = paper_note(j, div, job.config.penalty)
    return {"objective_paper": j, "objective_paper_diverged": div, "objective_paper_note": note}


def objective_settings(job: Job) -> dict:
    """The job's paths, objective and plant randomisation, JSON-able (for summary.json).

    Args:
        job: the job.

    Returns:
        {"scenario", "train_paths", "heldout_paths", "waypoints", "train_flights",
        "objective", "randomize"}; ``train_flights``: flights per law (training paths x
        winds), one plant draw each; ``randomize`` lists the draws themselves.
    """
    n_flights = len(job.paths) * n_train_winds(job)
    draws = plant_draws(job, n_flights)
    return {
        "scenario": job.scenario,
        "train_paths": list(job.paths),
        "heldout_paths": list(job.heldout_paths),
        "waypoints": {
            name: {"times": list(times), "points": [list(p) for p in points]}
            for name, times, points in job.waypoints
        },
        "train_flights": n_flights,
        "objective": {
            "effort": job.effort_weight,
            "saturation": job.saturation_weight,
            "pitch_limit": job.pitch_limit,
            "pitch_weight": job.pitch_weight,
            "roll_limit": job.roll_limit,
            "roll_weight": job.roll_weight,
        },
        "randomize": {
            "mass_scale": None if job.mass_scale_range is None else list(job.mass_scale_range),
            "drag_scale": None if job.drag_scale_range is None else list(job.drag_scale_range),
            "draw": job.plant_draw,
            "seed": job.seed if draws is not None else None,
            "train_mass_scale": None if draws is None else np.asarray(draws[0]).tolist(),
            "train_drag_scale": None if draws is None else np.asarray(draws[1]).tolist(),
        },
    }
