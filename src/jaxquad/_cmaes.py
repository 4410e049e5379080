"""CMA-ES over a box, as pure ask/tell functions over a NamedTuple state: the second search
of the tuning step (docs/model.md §19), beside the GA of ``jaxquad._ga``.

The optimiser is the ``cmaes`` package's :class:`cmaes.CMA` (Hansen's CMA-ES with the
active covariance update, as Optuna uses it), not a re-implementation. This module only
holds its state: :class:`CMAState` carries every attribute that ``ask`` and ``tell``
change (the mean, step size, covariance and its cached eigen-decomposition, the evolution
paths, the generation count, the fitness history ring and the Mersenne-Twister state of
its RNG), so :func:`cma_ask` and :func:`cma_tell` rebuild the library's object from the
state, step it, and read the state back. Nothing else is kept between calls: a state
saved to a checkpoint and read back continues bitwise as the uninterrupted object would.

It is a *minimiser* over a flat vector ``x`` in ``[lower, upper]`` (the tuning job passes
log-gain bounds), like the GA, and treats non-finite fitness as the worst (+inf). The
search starts at the centre of the box with the covariance diag((upper - lower)^2) and
step ``sigma``, so each coordinate's initial standard deviation is ``sigma`` times its
width; samples outside the box are drawn again (up to 100 times, then clipped), as the
library does. The state lives on the host in float64 (NumPy), whatever the dtype the
caller evaluates in; the library runs its own sampling and updates there.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from cmaes import CMA


class CMAParams(NamedTuple):
    """Static settings (hashable Python numbers)."""

    pop_size: int = 64  # lambda, samples per generation
    sigma: float = 0.25  # initial step, a fraction of each coordinate's width


class CMAState(NamedTuple):
    """CMA-ES state (a pytree of NumPy arrays; D = dimension, P = pop_size).

    Fields (the library's attribute in brackets):
        mean: (D,) distribution mean [_mean].
        sigma: () step size [_sigma].
        cov: (D, D) covariance matrix [_C].
        eig_basis, eig_scale: (D, D), (D,) its cached eigen-decomposition B, D [_B, _D],
            valid when ``has_eig`` (after an ask; a tell clears it).
        has_eig: () bool.
        p_sigma, p_c: (D,) evolution paths of the step size and the covariance.
        count: () int64, the library's generation counter [_g], tells so far.
        funhist: (2 * k,) best and worst fitness of the last k generations [_funhist_values].
        rng_key: (624,) uint32, rng_pos: () int64, rng_has_gauss: () int64,
            rng_gauss: () float64: the state of its ``np.random.RandomState`` [_rng].
        population: (P, D) the samples last asked.
        fitness: (P,) their fitness (+inf before they are told).
        best_x: (D,) best sample told so far; best_f: () its fitness (+inf before any).
    """

    mean: np.ndarray
    sigma: np.ndarray
    cov: np.ndarray
    eig_basis: np.ndarray
    eig_scale: np.ndarray
    has_eig: np.ndarray
    p_sigma: np.ndarray
    p_c: np.ndarray
    count: np.ndarray
    funhist: np.ndarray
    rng_key: np.ndarray
    rng_pos: np.ndarray
    rng_has_gauss: np.ndarray
    rng_gauss: np.ndarray
    population: np.ndarray
    fitness: np.ndarray
    best_x: np.ndarray
    best_f: np.ndarray


# the attributes of cmaes.CMA that ask and tell change (all others are fixed by __init__)
DYNAMIC = ("_mean", "_sigma", "_C", "_B", "_D", "_p_sigma", "_pc", "_g", "_funhist_values",
           "_rng")  # fmt: skip


def _box(lower, upper):
    lower = np.asarray(lower, np.float64).reshape(-1)
    upper = np.asarray(upper, np.float64).reshape(-1)
    if lower.shape != upper.shape or not np.all(lower < upper):
        raise ValueError("cmaes: need lower < upper, one bound per coordinate")
    return lower, upper


def _fresh(lower, upper, params: CMAParams, seed: int) -> CMA:
    """The library's optimiser as ``cma_init`` makes it (fixed attributes included)."""
    lower, upper = _box(lower, upper)
    width = upper - lower
    return CMA(
        mean=(lower + upper) / 2,
        sigma=float(params.sigma),
        bounds=np.stack([lower, upper], axis=1),
        seed=seed,
        population_size=params.pop_size,
        cov=np.diag(width**2),
    )


def _read(opt: CMA, population, fitness, best_x, best_f) -> CMAState:
    """The state of ``opt`` (copies), with the caller's population and best."""
    _, key, pos, has_gauss, gauss = opt._rng.get_state()
    dim = opt.dim
    has_eig = opt._B is not None and opt._D is not None
    return CMAState(
        mean=np.array(opt._mean, np.float64),
        sigma=np.asarray(opt._sigma, np.float64),
        cov=np.array(opt._C, np.float64),
        eig_basis=np.array(opt._B, np.float64) if has_eig else np.zeros((dim, dim)),
        eig_scale=np.array(opt._D, np.float64) if has_eig else np.zeros(dim),
        has_eig=np.asarray(has_eig),
        p_sigma=np.array(opt._p_sigma, np.float64),
        p_c=np.array(opt._pc, np.float64),
        count=np.asarray(opt._g, np.int64),
        funhist=np.array(opt._funhist_values, np.float64),
        rng_key=np.array(key, np.uint32),
        rng_pos=np.asarray(pos, np.int64),
        rng_has_gauss=np.asarray(has_gauss, np.int64),
        rng_gauss=np.asarray(gauss, np.float64),
        population=np.array(population, np.float64),
        fitness=np.array(fitness, np.float64),
        best_x=np.array(best_x, np.float64),
        best_f=np.asarray(best_f, np.float64),
    )


def _rebuild(state: CMAState, lower, upper, params: CMAParams) -> CMA:
    """The library's optimiser in ``state``: built as ``cma_init`` builds it (so every
    fixed attribute is the same), then every attribute ``ask`` and ``tell`` change set."""
    opt = _fresh(lower, upper, params, seed=0)
    opt._mean = np.array(state.mean, np.float64)
    opt._sigma = float(state.sigma)
    opt._C = np.array(state.cov, np.float64)
    if bool(state.has_eig):
        opt._B = np.array(state.eig_basis, np.float64)
        opt._D = np.array(state.eig_scale, np.float64)
    else:
        opt._B = opt._D = None
    opt._p_sigma = np.array(state.p_sigma, np.float64)
    opt._pc = np.array(state.p_c, np.float64)
    opt._g = int(state.count)
    opt._funhist_values = np.array(state.funhist, np.float64)
    rng = ("MT19937", np.array(state.rng_key, np.uint32), int(state.rng_pos),
           int(state.rng_has_gauss), float(state.rng_gauss))  # fmt: skip
    opt._rng.set_state(rng)
    return opt


def cma_init(seed: int, lower, upper, params: CMAParams) -> CMAState:
    """A fresh search seeded with ``seed`` (an int): mean at the box centre, nothing
    asked or told yet. The library's fitness history starts at zeros (it leaves it
    uninitialised; nothing reads it before it is written)."""
    opt = _fresh(lower, upper, params, seed=int(seed))
    opt._funhist_values = np.zeros_like(opt._funhist_values)
    dim = opt.dim
    inf = np.inf
    return _read(opt, np.zeros((params.pop_size, dim)), np.full(params.pop_size, inf),
                 opt._mean, inf)  # fmt: skip


def cma_ask(state: CMAState, lower, upper, params: CMAParams) -> tuple[np.ndarray, CMAState]:
    """``pop_size`` samples (P, D) inside the box (the library's ``ask``, P times), and
    the state holding them (their fitness +inf)."""
    opt = _rebuild(state, lower, upper, params)
    pop = np.stack([opt.ask() for _ in range(params.pop_size)])
    return pop, _read(opt, pop, np.full(params.pop_size, np.inf), state.best_x, state.best_f)


def cma_tell(state: CMAState, population, fitness, lower, upper, params: CMAParams) -> CMAState:
    """Update the distribution with the fitness (P,) of ``population`` (P, D) (the
    library's ``tell``); non-finite fitness counts as +inf. Updates the running best
    (the first of equal minima, as the GA does)."""
    population = np.asarray(population, np.float64)
    fitness = np.asarray(fitness, np.float64).reshape(-1)
    fitness = np.where(np.isfinite(fitness), fitness, np.inf)
    opt = _rebuild(state, lower, upper, params)
    opt.tell([(x, float(f)) for x, f in zip(population, fitness, strict=True)])
    i = int(np.argmin(fitness))
    better = fitness[i] < float(state.best_f)
    best_x = population[i] if better else state.best_x
    best_f = fitness[i] if better else state.best_f
    return _read(opt, population, fitness, best_x, best_f)
