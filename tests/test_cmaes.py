"""CMA-ES in jaxquad._cmaes: the state steps bitwise as the ``cmaes`` package's own object,
holds every attribute ask and tell change, survives a save and load, is seeded, keeps its
samples in the box, treats NaN as worst, starts where docs/model.md §19 says; and the
tuning job's CMA-ES generation (ask, one population evaluation, tell)."""

import io

import jax.numpy as jnp
import numpy as np
import pytest
from cmaes import CMA

from jaxquad import _cmaes
from jaxquad._cmaes import CMAParams, CMAState, cma_ask, cma_init, cma_tell
from jaxquad.tuning._search import make_search

X_STAR = np.array([0.3, -1.2, 2.0, 0.7])
LOWER, UPPER = np.full(4, -3.0), np.full(4, 3.0)


def sphere(pop):
    return np.sum((np.asarray(pop) - X_STAR) ** 2, axis=1)


def _npz_round_trip(state: CMAState) -> CMAState:
    """The state through np.savez / np.load, as the job's checkpoint stores it."""
    buf = io.BytesIO()
    np.savez(buf, **state._asdict())
    buf.seek(0)
    with np.load(buf) as z:
        return CMAState(**{k: z[k] for k in CMAState._fields})


def _library(params, seed):
    """The cmaes package's optimiser built as cma_init documents: the box centre, the
    covariance diag(width^2), step sigma, the box as bounds."""
    width = UPPER - LOWER
    return CMA(mean=(LOWER + UPPER) / 2, sigma=params.sigma, bounds=np.stack([LOWER, UPPER], 1),
               seed=seed, population_size=params.pop_size, cov=np.diag(width**2))  # fmt: skip


def test_steps_bitwise_as_the_library_object_through_save_and_load():
    params = CMAParams(pop_size=10, sigma=0.3)
    state = cma_init(7, LOWER, UPPER, params)
    lib = _library(params, 7)
    for g in range(40):
        state = _npz_round_trip(state)  # a checkpoint between every call
        pop, state = cma_ask(state, LOWER, UPPER, params)
        want = np.stack([lib.ask() for _ in range(params.pop_size)])
        np.testing.assert_array_equal(pop, want, err_msg=f"generation {g}")
        state = _npz_round_trip(state)
        fit = sphere(pop)
        state = cma_tell(state, pop, fit, LOWER, UPPER, params)
        lib.tell([(x, float(f)) for x, f in zip(pop, fit, strict=True)])
        np.testing.assert_array_equal(state.mean, lib.mean)
        np.testing.assert_array_equal(state.cov, lib._C)
        assert float(state.sigma) == lib._sigma and int(state.count) == lib.generation == g + 1
    # and it minimises: the best of 400 samples is near the optimum (f at the start ~ 10)
    assert float(state.best_f) < 1e-3 and np.abs(state.best_x - X_STAR).max() < 0.03
    assert float(state.best_f) == pytest.approx(float(sphere(state.best_x[None])[0]), rel=1e-12)


def test_every_attribute_ask_and_tell_change_is_in_the_state():
    """A cmaes release that keeps more state would fail here, not silently break resume."""
    params = CMAParams(pop_size=6, sigma=0.2)
    lib, fresh = _library(params, 1), _library(params, 1)
    for _ in range(3):
        pop = [lib.ask() for _ in range(params.pop_size)]
        lib.tell([(x, float(sphere(x[None])[0])) for x in pop])
    lib.ask()
    for name, value in vars(lib).items():
        if name in _cmaes.DYNAMIC:
            continue
        other = vars(fresh)[name]
        same = np.array_equal(value, other) if isinstance(value, np.ndarray) else value == other
        assert same, f"cmaes.CMA.{name} changed but is not held by CMAState"
    assert set(_cmaes.DYNAMIC) <= set(vars(lib))


def test_seeded_deterministic_and_seed_dependent():
    params = CMAParams(pop_size=8)
    a, _ = cma_ask(cma_init(3, LOWER, UPPER, params), LOWER, UPPER, params)
    b, _ = cma_ask(cma_init(3, LOWER, UPPER, params), LOWER, UPPER, params)
    c, _ = cma_ask(cma_init(4, LOWER, UPPER, params), LOWER, UPPER, params)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_initial_distribution_centre_and_per_coordinate_width():
    """Mean at the box centre, each coordinate's std sigma x its width (docs/model.md §19)."""
    lower, upper = np.array([-1.0, 0.0, 2.0]), np.array([1.0, 10.0, 2.5])
    params = CMAParams(pop_size=4000, sigma=0.05)  # no sample near the box's edge
    state = cma_init(0, lower, upper, params)
    np.testing.assert_array_equal(state.mean, [0.0, 5.0, 2.25])
    pop, _ = cma_ask(state, lower, upper, params)
    unit = (pop - lower) / (upper - lower)  # each coordinate in units of its width
    np.testing.assert_allclose(unit.mean(axis=0), 0.5, atol=0.005)
    np.testing.assert_allclose(unit.std(axis=0), 0.05, rtol=0.05)


def test_samples_inside_the_box_and_nan_is_worst():
    lower, upper = np.array([-1.0, 0.0]), np.array([0.5, 2.0])
    params = CMAParams(pop_size=12, sigma=0.5)
    state = cma_init(2, lower, upper, params)

    def f(pop):  # optimum outside the box at (5, -5); NaN for x0 > 0
        v = np.sum((pop - np.array([5.0, -5.0])) ** 2, axis=1)
        return np.where(pop[:, 0] > 0.0, np.nan, v)

    for _ in range(20):
        pop, state = cma_ask(state, lower, upper, params)
        assert np.all(pop >= lower) and np.all(pop <= upper)
        fit = f(pop)
        state = cma_tell(state, pop, fit, lower, upper, params)
        assert np.all(np.isfinite(state.mean)) and np.isfinite(float(state.sigma))
        told = np.where(np.isfinite(fit), fit, np.inf)
        np.testing.assert_array_equal(state.fitness, told)
    assert state.best_x[0] <= 0.0  # a NaN sample never becomes the best
    assert float(state.best_f) == pytest.approx(float(f(state.best_x[None])[0]), rel=1e-12)
    assert float(state.best_f) <= float(np.min(state.fitness))


def test_bad_box_is_an_error():
    with pytest.raises(ValueError, match="lower < upper"):
        cma_init(0, np.array([1.0]), np.array([1.0]), CMAParams())


def test_tuning_generation_is_ask_one_evaluation_tell():
    """The job's CMA-ES generation: the genomes asked, rounded to the job's dtype, flown in
    one population call, then told; the best is a genome that was flown."""
    lower, upper = jnp.asarray(LOWER, jnp.float32), jnp.asarray(UPPER, jnp.float32)
    params = CMAParams(pop_size=16, sigma=0.25)
    job = type("Job", (), {"search": "cmaes", "search_key": 5, "cma": params})()
    calls = []

    def population(pop):
        calls.append(pop)
        return jnp.sum((pop - jnp.asarray(X_STAR, pop.dtype)) ** 2, axis=1), jnp.asarray(0.0)

    search = make_search(job, lower, upper, population, jnp.float32)
    assert search.method == "cmaes" and search.label == "CMA-ES"
    mine = search.init()
    theirs = cma_init(5, LOWER, UPPER, params)
    for _ in range(4):
        mine, fit, _ = search.generation(mine)
        asked, theirs = cma_ask(theirs, LOWER, UPPER, params)
        flown = calls[-1]
        assert flown.shape == (16, 4) and flown.dtype == jnp.float32
        np.testing.assert_array_equal(np.asarray(flown), asked.astype(np.float32))
        told = np.asarray(flown, np.float64)
        theirs = cma_tell(theirs, told, np.asarray(fit, np.float64), LOWER, UPPER, params)
        for a, b in zip(mine, theirs, strict=True):
            np.testing.assert_array_equal(a, b)
    assert len(calls) == 4
    assert float(np.float32(mine.best_x[0])) == mine.best_x[0]  # exactly a flown genome
