"""Tests of the genetic algorithm in jaxquad._ga (minimiser, NaN as worst, elitism, bounds)
and of the tuning job's generation, which is one ask / evaluate / tell."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad._ga import GAParams, GAState, ga_ask, ga_init, ga_minimize, ga_step, ga_tell
from jaxquad.tuning._search import make_search

X_STAR = np.array([0.3, -1.2, 2.0, 0.7])


def sphere(pop):
    return jnp.sum((pop - jnp.asarray(X_STAR, pop.dtype)) ** 2, axis=1)


def rosenbrock(pop):
    return (1.0 - pop[:, 0]) ** 2 + 100.0 * (pop[:, 1] - pop[:, 0] ** 2) ** 2


def corner(pop):
    """Optimum outside the box [-1, 0.5] x [0, 2]: drives individuals onto the bounds."""
    return jnp.sum((pop - jnp.array([5.0, -5.0], pop.dtype)) ** 2, axis=1)


def nan_right(pop):
    """Sphere around (0.5, 0.5), NaN for x0 > 0 and +inf for x1 < -1; optimum (0, .5)."""
    f = jnp.sum((pop - 0.5) ** 2, axis=1)
    f = jnp.where(pop[:, 0] > 0.0, jnp.nan, f)
    return jnp.where(pop[:, 1] < -1.0, jnp.inf, f)


def box(dim, lo, hi):
    return jnp.full((dim,), lo), jnp.full((dim,), hi)


def run_generations(fitness_fn, key, lower, upper, params, n):
    """Python loop over the jitted ga_step; returns the list of states after each tell."""
    state = ga_init(key, lower, upper, params)
    states = [state]
    for _ in range(n):
        state, _ = ga_step(state, fitness_fn, lower, upper, params)
        states.append(state)
    return states


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sphere_reaches_optimum(seed):
    lower, upper = box(4, -3.0, 3.0)
    state = ga_minimize(sphere, jax.random.PRNGKey(seed), lower, upper, GAParams(), 80)
    assert np.max(np.abs(np.asarray(state.best_x) - X_STAR)) < 0.01
    assert float(state.best_f) < 1e-3
    assert int(state.generation) == 80


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rosenbrock_reaches_one_one(seed):
    # 20 seeds observed: worst max-abs error 0.008 at this budget.
    lower, upper = box(2, -2.0, 2.0)
    params = GAParams(pop_size=128)
    state = ga_minimize(rosenbrock, jax.random.PRNGKey(seed), lower, upper, params, 400)
    assert np.max(np.abs(np.asarray(state.best_x) - 1.0)) < 0.05


def test_deterministic_and_seed_dependent():
    lower, upper = box(4, -3.0, 3.0)
    params = GAParams(pop_size=32)
    a = ga_minimize(sphere, jax.random.PRNGKey(7), lower, upper, params, 20)
    b = ga_minimize(sphere, jax.random.PRNGKey(7), lower, upper, params, 20)
    c = ga_minimize(sphere, jax.random.PRNGKey(8), lower, upper, params, 20)
    for leaf_a, leaf_b in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(leaf_a), np.asarray(leaf_b))
    assert not np.array_equal(np.asarray(a.population), np.asarray(c.population))
    assert not np.array_equal(np.asarray(a.best_x), np.asarray(c.best_x))
    # A typed key works too and is just as reproducible.
    t1 = ga_minimize(sphere, jax.random.key(7), lower, upper, params, 5)
    t2 = ga_minimize(sphere, jax.random.key(7), lower, upper, params, 5)
    np.testing.assert_array_equal(np.asarray(t1.population), np.asarray(t2.population))


def test_every_individual_inside_bounds():
    lower, upper = jnp.array([-1.0, 0.0]), jnp.array([0.5, 2.0])
    params = GAParams(pop_size=32, mutation_rate=0.9, mutation_scale=1.0, mutation_decay=1.0)
    states = run_generations(corner, jax.random.PRNGKey(3), lower, upper, params, 25)
    pops = np.stack([np.asarray(s.population) for s in states])  # (G+1, P, 2)
    assert pops.shape == (26, 32, 2)
    assert np.all(pops >= np.asarray(lower)) and np.all(pops <= np.asarray(upper))
    # The pressure towards (5, -5) must actually reach the corner (0.5, 0) of the box.
    np.testing.assert_allclose(np.asarray(states[-1].best_x), [0.5, 0.0], atol=1e-6)


def test_nan_and_inf_fitness_treated_as_worst():
    lower, upper = box(2, -2.0, 2.0)
    params = GAParams(pop_size=32)
    states = run_generations(nan_right, jax.random.PRNGKey(4), lower, upper, params, 40)
    for s in states[1:]:
        assert np.isfinite(float(s.best_f))
        assert float(s.best_x[0]) <= 0.0 and float(s.best_x[1]) >= -1.0
        fit = np.asarray(s.fitness)
        assert not np.any(np.isnan(fit))
        bad = (np.asarray(s.population)[:, 0] > 0.0) | (np.asarray(s.population)[:, 1] < -1.0)
        assert np.all(np.isposinf(fit[bad]))
    np.testing.assert_allclose(np.asarray(states[-1].best_x), [0.0, 0.5], atol=0.05)
    # An all-NaN generation leaves the running best untouched.
    s = states[-1]
    told = ga_tell(s, s.population, jnp.full_like(s.fitness, jnp.nan), params)
    assert float(told.best_f) == float(s.best_f)
    assert np.all(np.isposinf(np.asarray(told.fitness)))


def test_elitism_best_f_non_increasing_and_elite_survives():
    lower, upper = box(4, -3.0, 3.0)
    params = GAParams(pop_size=24, n_elite=2)
    states = run_generations(sphere, jax.random.PRNGKey(5), lower, upper, params, 30)
    best = np.array([float(s.best_f) for s in states[1:]])
    assert np.all(np.diff(best) <= 0.0)
    assert best[-1] < best[0]
    for prev, nxt in zip(states[1:-1], states[2:], strict=True):
        # Generation t's best individual is in generation t+1 unchanged, so its min cannot rise.
        elite = np.asarray(prev.population)[np.argmin(np.asarray(prev.fitness))]
        assert np.any(np.all(np.asarray(nxt.population) == elite, axis=1))
        assert np.min(np.asarray(nxt.fitness)) <= np.min(np.asarray(prev.fitness))
        assert float(nxt.best_f) == np.min(np.asarray(nxt.fitness))


def test_ask_tell_state_contract_and_jit():
    lower, upper = box(3, -1.0, 1.0)
    lower, upper = lower.astype(jnp.float32), upper.astype(jnp.float32)
    params = GAParams(pop_size=10, n_elite=1)
    state = ga_init(jax.random.PRNGKey(0), lower, upper, params)
    assert isinstance(state, GAState)
    assert state.population.shape == (10, 3) and state.population.dtype == jnp.float32
    assert np.all(np.isposinf(np.asarray(state.fitness))) and np.isposinf(float(state.best_f))
    np.testing.assert_array_equal(np.asarray(state.best_x), np.asarray(state.population[0]))
    ask = jax.jit(ga_ask, static_argnames="params")
    tell = jax.jit(ga_tell, static_argnames="params")
    pop0, state = ask(state, lower, upper, params=params)
    np.testing.assert_array_equal(np.asarray(pop0), np.asarray(state.population))
    state = tell(state, pop0, jnp.sum(pop0**2, axis=1), params=params)
    assert int(state.generation) == 1 and state.generation.dtype == jnp.int32
    np.testing.assert_allclose(float(state.mutation_scale), 0.2 * 0.97, rtol=1e-6)
    pop1, state = ask(state, lower, upper, params=params)
    assert pop1.shape == (10, 3) and pop1.dtype == jnp.float32
    assert not np.array_equal(np.asarray(pop1), np.asarray(pop0))
    # The scale decays to its floor and stays there.
    for _ in range(300):
        state = tell(state, pop1, jnp.zeros(10), params=params)
    np.testing.assert_allclose(float(state.mutation_scale), 0.005, rtol=1e-6)


def test_operators_crossover_and_mutation_switches():
    lower, upper = box(4, -3.0, 3.0)

    def next_gen(**kw):
        params = GAParams(pop_size=16, **kw)
        states = run_generations(sphere, jax.random.PRNGKey(6), lower, upper, params, 2)
        return np.asarray(states[1].population), np.asarray(states[2].population)

    # Without crossover or mutation every child is an exact copy of a parent row.
    old, new = next_gen(crossover_rate=0.0, mutation_rate=0.0)
    assert all(np.any(np.all(old == row, axis=1)) for row in new)
    # SBX alone creates new gene values (and keeps them inside the box).
    old, new = next_gen(crossover_rate=1.0, mutation_rate=0.0)
    assert np.sum(~np.isin(new, old)) > 8
    assert np.all(new >= -3.0) and np.all(new <= 3.0)


def test_tuning_generation_is_one_ga_step():
    """The tuning job's jitted generation (ask, population objective, tell) is ga_step."""
    lower, upper = box(4, -3.0, 3.0)
    params = GAParams(pop_size=16, n_elite=2)
    job = type("Job", (), {"ga": params, "search": "ga", "search_key": 9})()

    def population(pop):  # the tuning objective's shape: (J per individual, diverged share)
        return sphere(pop), jnp.asarray(0.0)

    search = make_search(job, lower, upper, population, lower.dtype)
    generation = search.generation
    mine = theirs = ga_init(jax.random.PRNGKey(9), lower, upper, params)
    for a, b in zip(jax.tree.leaves(search.init()), jax.tree.leaves(mine), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # seeded by search_key
    for _ in range(4):
        mine, fit, div = generation(mine)
        theirs, f = ga_step(theirs, sphere, lower, upper, params)
        np.testing.assert_array_equal(np.asarray(fit), np.asarray(f))
        for a, b in zip(jax.tree.leaves(mine), jax.tree.leaves(theirs), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(mine.generation) == 4 and float(div) == 0.0
    assert float(mine.best_f) <= float(np.min(np.asarray(fit)))
