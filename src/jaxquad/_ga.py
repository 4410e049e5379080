"""Real-coded genetic algorithm in pure JAX: the GA of the tuning step.

The paper (section V) tunes the controller gains with a genetic algorithm; this module is that
optimiser, written in the optax/evosax style: pure functions over NamedTuple states, one
generation = one jit-compilable ``ga_ask`` / ``ga_tell`` pair. It is a *minimiser* over a flat
vector ``x`` in the box ``[lower, upper]`` (the caller passes log-gain bounds; the GA itself is
agnostic), and it treats NaN (and any other non-finite) fitness as the worst possible value.

One generation: elitism (the ``n_elite`` best survive unchanged), tournament selection, bounded
simulated binary crossover (SBX, Deb & Agrawal), per-gene Gaussian mutation with a decaying
scale, clipping into the box. The working dtype is that of ``lower`` (float32 or float64).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp


class GAParams(NamedTuple):
    """Static hyper-parameters (Python numbers, hashable so usable as a jit static argument)."""

    pop_size: int = 64  # P, individuals per generation
    n_elite: int = 4  # best n_elite copied unchanged to the next generation
    tournament_size: int = 3  # candidates per tournament
    crossover_rate: float = 0.9  # probability that a parent pair undergoes SBX
    sbx_eta: float = 15.0  # SBX distribution index (larger: children closer to parents)
    mutation_rate: float = 0.2  # per-gene mutation probability
    mutation_scale: float = 0.2  # initial Gaussian std as a fraction of (upper - lower)
    mutation_decay: float = 0.97  # scale multiplied by this each generation
    min_mutation_scale: float = 0.005  # floor of the scale fraction


class GAState(NamedTuple):
    """GA state (a pytree; D = search dimension, P = pop_size).

    Fields:
        key: PRNG key (raw ``jax.random.PRNGKey`` or typed key).
        population: (P, D) current population (the one last asked / told).
        fitness: (P,) fitness of ``population`` (+inf before it is told).
        best_x: (D,) best individual seen over all generations.
        best_f: () its fitness (+inf before the first tell).
        generation: () int32, number of tells so far.
        mutation_scale: () current mutation std as a fraction of (upper - lower).
    """

    key: jax.Array
    population: jax.Array
    fitness: jax.Array
    best_x: jax.Array
    best_f: jax.Array
    generation: jax.Array
    mutation_scale: jax.Array


def _bounds(lower, upper):
    lower = jnp.asarray(lower)
    if not jnp.issubdtype(lower.dtype, jnp.floating):
        lower = lower.astype(jnp.result_type(float))
    return lower, jnp.asarray(upper, lower.dtype)


def ga_init(key, lower, upper, params: GAParams) -> GAState:
    """Uniform initial population in ``[lower, upper]`` (each (D,)); nothing evaluated yet."""
    lower, upper = _bounds(lower, upper)
    key, sub = jax.random.split(key)
    shape = (params.pop_size, lower.shape[-1])
    pop = lower + (upper - lower) * jax.random.uniform(sub, shape, lower.dtype)
    inf = jnp.asarray(jnp.inf, lower.dtype)
    return GAState(
        key=key,
        population=pop,
        fitness=jnp.full((params.pop_size,), inf),
        best_x=pop[0],
        best_f=inf,
        generation=jnp.asarray(0, jnp.int32),
        mutation_scale=jnp.asarray(params.mutation_scale, lower.dtype),
    )


def _sbx(key, p1, p2, lower, upper, params: GAParams):
    """Bounded SBX on parent arrays (N, D) -> two children (N, D); per gene with prob 0.5."""
    k_u, k_gene, k_swap, k_pair = jax.random.split(key, 4)
    eta = params.sbx_eta
    y1, y2 = jnp.minimum(p1, p2), jnp.maximum(p1, p2)
    delta = y2 - y1
    ok = delta > 1e-12 * (upper - lower)
    d = jnp.where(ok, delta, 1.0)
    u = jax.random.uniform(k_u, p1.shape, p1.dtype)

    def betaq(beta):
        alpha = 2.0 - beta ** -(eta + 1.0)
        ua = u * alpha
        return jnp.where(
            u <= 1.0 / alpha, ua ** (1.0 / (eta + 1.0)), (1.0 / (2.0 - ua)) ** (1.0 / (eta + 1.0))
        )

    c1 = 0.5 * (y1 + y2 - betaq(1.0 + 2.0 * (y1 - lower) / d) * d)
    c2 = 0.5 * (y1 + y2 + betaq(1.0 + 2.0 * (upper - y2) / d) * d)
    swap = jax.random.bernoulli(k_swap, 0.5, p1.shape)
    c1, c2 = jnp.where(swap, c2, c1), jnp.where(swap, c1, c2)
    pair = jax.random.bernoulli(k_pair, params.crossover_rate, (p1.shape[0], 1))
    apply = ok & pair & jax.random.bernoulli(k_gene, 0.5, p1.shape)
    return jnp.where(apply, c1, p1), jnp.where(apply, c2, p2)


def _breed(key, state: GAState, lower, upper, params: GAParams):
    """Next population from (state.population, state.fitness): elites + offspring."""
    pop, fit = state.population, state.fitness
    n_p, dim = pop.shape
    n_off = n_p - params.n_elite
    n_pairs = (n_off + 1) // 2
    k_sel, k_sbx, k_mask, k_noise = jax.random.split(key, 4)
    elites = pop[jnp.argsort(fit)[: params.n_elite]]
    cand = jax.random.randint(k_sel, (2 * n_pairs, params.tournament_size), 0, n_p)
    winners = jnp.take_along_axis(cand, jnp.argmin(fit[cand], axis=1)[:, None], axis=1)[:, 0]
    parents = pop[winners].reshape(n_pairs, 2, dim)
    c1, c2 = _sbx(k_sbx, parents[:, 0], parents[:, 1], lower, upper, params)
    kids = jnp.stack([c1, c2], axis=1).reshape(2 * n_pairs, dim)[:n_off]
    mask = jax.random.bernoulli(k_mask, params.mutation_rate, kids.shape)
    noise = jax.random.normal(k_noise, kids.shape, kids.dtype)
    kids = kids + jnp.where(mask, noise * state.mutation_scale * (upper - lower), 0.0)
    return jnp.concatenate([elites, jnp.clip(kids, lower, upper)], axis=0)


def ga_ask(state: GAState, lower, upper, params: GAParams) -> tuple[jax.Array, GAState]:
    """Population (P, D) to evaluate next, and the state holding it (its fitness set to +inf).

    Generation 0 returns the initial population as is; later generations breed it from the last
    told population (elitism, tournament, SBX, mutation, clipping). Jit-compatible.
    """
    lower, upper = _bounds(lower, upper)
    key, sub = jax.random.split(state.key)
    pop = jax.lax.cond(
        state.generation == 0,
        lambda: state.population,
        lambda: _breed(sub, state, lower, upper, params),
    )
    fit = jnp.full_like(state.fitness, jnp.inf)
    return pop, state._replace(key=key, population=pop, fitness=fit)


def ga_tell(state: GAState, population, fitness, params: GAParams) -> GAState:
    """Record fitness (P,) of ``population`` (P, D); non-finite fitness becomes +inf (worst).

    Updates the running best, increments ``generation`` and decays ``mutation_scale``.
    """
    fitness = jnp.asarray(fitness, state.best_f.dtype)
    fitness = jnp.where(jnp.isfinite(fitness), fitness, jnp.inf)
    population = jnp.asarray(population, state.population.dtype)
    i = jnp.argmin(fitness)
    better = fitness[i] < state.best_f
    scale = jnp.maximum(state.mutation_scale * params.mutation_decay, params.min_mutation_scale)
    return state._replace(
        population=population,
        fitness=fitness,
        best_x=jnp.where(better, population[i], state.best_x),
        best_f=jnp.where(better, fitness[i], state.best_f),
        generation=state.generation + 1,
        mutation_scale=scale.astype(state.mutation_scale.dtype),
    )


@partial(jax.jit, static_argnames=("fitness_fn", "params"))
def ga_step(state: GAState, fitness_fn, lower, upper, params: GAParams):
    """One generation: ask, evaluate ``fitness_fn`` ((P, D) -> (P,)), tell. Returns (state, f)."""
    pop, state = ga_ask(state, lower, upper, params)
    f = fitness_fn(pop)
    return ga_tell(state, pop, f, params), f


@partial(jax.jit, static_argnames=("fitness_fn", "params", "n_generations"))
def ga_minimize(fitness_fn, key, lower, upper, params: GAParams, n_generations: int) -> GAState:
    """Run ``n_generations`` generations from ``ga_init(key, ...)`` in a ``lax.scan``."""
    state = ga_init(key, lower, upper, params)

    def body(s, _):
        return ga_step(s, fitness_fn, lower, upper, params)[0], None

    return jax.lax.scan(body, state, None, length=n_generations)[0]
