"""The search phase's two methods behind one interface (docs/model.md §19).

``[search] method`` chooses the GA (``jaxquad._ga``, its state on the device, one
jit-compiled ask / evaluate / tell per generation) or CMA-ES (``jaxquad._cmaes`` over the
``cmaes`` package, its state on the host: the library's ask, one batched evaluation of
the population, its tell). Both search the same flat log-gain genome inside the same
log-bounds, evaluate ``[ga] population`` genomes a generation with the same compiled
population objective, and keep a running best (``best_x``, ``best_f``), which is all the
refinement and the finish read. CMA-ES's samples are rounded to the job's dtype before
they are flown and told, so its best is exactly a genome that was evaluated.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._cmaes import cma_ask, cma_init, cma_tell
from jaxquad._ga import ga_ask, ga_init, ga_tell
from jaxquad.tuning._objective import replicated

LABELS = {"ga": "GA", "cmaes": "CMA-ES"}


class Search(NamedTuple):
    """One search method, bound to a job: ``init()`` a fresh state; ``generation(state)``
    -> (state, fitness (P,), diverged fraction); ``place(state)`` puts a fresh state or
    one read back from a checkpoint where ``generation`` expects it; ``to_array``
    converts a checkpoint's array into a leaf."""

    method: str  # "ga" | "cmaes": the phase's name and the checkpoint's array prefix
    label: str  # "GA" | "CMA-ES": progress lines, the report and the plot
    init: Any
    generation: Any
    place: Any
    to_array: Any


def make_search(job, lower, upper, population, dtype) -> Search:
    """The job's search (``job.search``) over the log-bounds ``lower``, ``upper`` ((D,) in
    ``dtype``) with the population objective ``population`` ((P, D) -> ((P,), div))."""
    if job.search == "cmaes":
        return _cmaes_search(job, lower, upper, population, dtype)
    return _ga_search(job, lower, upper, population)


def _ga_search(job, lower, upper, population) -> Search:
    @jax.jit
    def generation(state):
        pop, state = ga_ask(state, lower, upper, job.ga)
        fit, div = population(pop)
        return ga_tell(state, pop, fit, job.ga), fit, div

    def init():
        return ga_init(jax.random.PRNGKey(job.search_key), lower, upper, job.ga)

    return Search("ga", LABELS["ga"], init, generation, replicated, jnp.asarray)


def _cmaes_search(job, lower, upper, population, dtype) -> Search:
    lo, hi = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
    params = job.cma

    def generation(state):
        pop, state = cma_ask(state, lo, hi, params)
        flown = replicated(jnp.asarray(pop, dtype))  # the genomes in the job's dtype
        fit, div = population(flown)
        told = np.asarray(flown, np.float64)  # what was flown, exactly
        return cma_tell(state, told, np.asarray(fit, np.float64), lo, hi, params), fit, div

    def init():
        return cma_init(job.search_key, lo, hi, params)

    return Search("cmaes", LABELS["cmaes"], init, generation, lambda s: s, np.asarray)
