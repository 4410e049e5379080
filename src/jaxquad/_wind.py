"""Wind: a mean lateral wind plus Ornstein-Uhlenbeck gusts (docs/model.md §3).

    w(t) = W (cos beta_w, sin beta_w, 0) + g(t)

g(t) is three independent first-order Gauss-Markov processes (the first-order form of
the Dryden model near the ground), sigma = (I_h W, I_h W, I_v W), correlation times
tau = (L_h, L_h, L_v) / max(W, 1 m/s), sampled on the rollout's time grid with the exact
discretisation g_{k+1} = a g_k + sigma sqrt(1 - a^2) n_k, a = exp(-dt / tau),
g_0 ~ N(0, sigma^2). The n_k are drawn in blocks of ``NOISE_BLOCK`` steps from
``fold_in(split(key)[1], block index)``, so the gusts of a realisation depend only on its
key and grid (common random numbers), and the rollout draws them block by block inside
its scan without storing a (N+1, 3) grid per flight. The normals are
drawn in float32 whatever the rollout's dtype, so float32 and float64 rollouts fly the
same gusts. Between grid
points the wind is linear in time.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._trig import cos, sin

LENGTH_SCALE_H = 15.0  # L_h [m]
LENGTH_SCALE_V = 2.0  # L_v [m]


class Wind(NamedTuple):
    """One wind realisation (or a batch, with leading axes on every leaf).

    The mean wind W (cos beta_w, sin beta_w, 0) plus Ornstein-Uhlenbeck gusts drawn from
    ``key`` (docs/model.md §3).

    Attributes:
        speed: mean speed W [m/s] >= 0.
        direction: beta_w [rad] (pi/2 = +Y).
        intensity_h: horizontal turbulence intensity I_h (sigma = I_h W).
        intensity_v: vertical turbulence intensity I_v (sigma = I_v W).
        key: PRNG key (uint32 (..., 2)) of the gusts.
    """

    speed: jax.Array
    direction: jax.Array
    intensity_h: jax.Array
    intensity_v: jax.Array
    key: jax.Array

    @classmethod
    def create(cls, speed=0.0, direction=math.pi / 2, turbulence=0.2, intensity_v=None, seed=0):
        """One realisation.

        Args:
            speed: mean speed W [m/s], >= 0.
            direction: beta_w [rad] (default pi/2: +Y).
            turbulence: I_h.
            intensity_v: I_v (default ``turbulence / 2``).
            seed: the gust seed: the gusts of ``PRNGKey(seed)``.

        Returns:
            An unbatched :class:`Wind` (floats of JAX's default float dtype).

        Raises:
            ValueError: for a negative or non-finite speed or intensity, or a non-finite
                direction (naming the field).
        """
        iv = turbulence / 2 if intensity_v is None else intensity_v
        w = cls(
            jnp.asarray(speed, dtype=float),
            jnp.asarray(direction, dtype=float),
            jnp.asarray(turbulence, dtype=float),
            jnp.asarray(iv, dtype=float),
            jax.random.PRNGKey(seed),
        )
        check_wind(w)
        return w

    @classmethod
    def calm(cls) -> Wind:
        """No wind at all.

        Returns:
            An unbatched :class:`Wind` of speed 0 and no turbulence (seed 0).
        """
        return cls.create(0.0, turbulence=0.0)


def wind_batch(mean_speeds, seeds, direction=math.pi / 2, turbulence=0.2, intensity_v=None) -> Wind:
    """Every mean speed with every seed, as one batch of winds.

    Args:
        mean_speeds: the mean speeds W [m/s], each >= 0.
        seeds: the gust seeds (integers); seed s draws the gusts of ``PRNGKey(s)``.
        direction: beta_w [rad] of every wind (default pi/2: +Y).
        turbulence: I_h of every wind.
        intensity_v: I_v of every wind (default ``turbulence / 2``).

    Returns:
        A :class:`Wind` with one leading axis of ``len(mean_speeds) * len(seeds)``,
        speed-major (index = i_speed * n_seeds + i_seed); floats of JAX's default float
        dtype.

    Raises:
        ValueError: for empty ``mean_speeds`` or ``seeds``, non-integer seeds, or
            negative or non-finite speeds and intensities (naming the field).
    """
    speeds = np.asarray(mean_speeds, dtype=np.float64).reshape(-1)
    seeds = np.asarray(seeds).reshape(-1)
    if speeds.size == 0 or seeds.size == 0:
        raise ValueError("wind_batch: mean_speeds and seeds must be non-empty")
    if seeds.dtype.kind not in "iu":
        raise ValueError("wind_batch.seeds: must be integers")
    iv = turbulence / 2 if intensity_v is None else intensity_v
    sp = np.repeat(speeds, seeds.size)
    sd = np.tile(seeds, speeds.size)
    n = sp.size
    w = Wind(
        jnp.asarray(sp, dtype=float),
        jnp.full((n,), direction, dtype=float),
        jnp.full((n,), turbulence, dtype=float),
        jnp.full((n,), iv, dtype=float),
        jax.vmap(jax.random.PRNGKey)(jnp.asarray(sd)),
    )
    check_wind(w)
    return w


def check_wind(wind: Wind) -> tuple[int, ...]:
    """Validate a (possibly batched) wind; returns its batch shape.

    Raises ``ValueError`` naming the field for negative or non-finite speeds and
    intensities, non-finite directions, or leaves whose leading shapes disagree.
    """
    if not isinstance(wind, Wind):
        raise ValueError(f"wind: expected a jaxquad.Wind, got {type(wind).__name__}")
    shape = jnp.shape(wind.speed)
    for name in ("direction", "intensity_h", "intensity_v"):
        if jnp.shape(getattr(wind, name)) != shape:
            raise ValueError(
                f"wind.{name}: batch shape {jnp.shape(getattr(wind, name))} does not match "
                f"wind.speed's {shape}"
            )
    key_shape = jnp.shape(wind.key)
    if key_shape != (*shape, 2):
        raise ValueError(
            f"wind.key: expected shape {(*shape, 2)} (uint32 PRNG keys), got {key_shape}"
        )
    for name, lo in (("speed", 0), ("intensity_h", 0), ("intensity_v", 0), ("direction", None)):
        value = getattr(wind, name)
        if isinstance(value, jax.core.Tracer):
            continue
        arr = np.asarray(value)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"wind.{name}: must be finite")
        if lo is not None and np.any(arr < lo):
            raise ValueError(
                f"wind.{name}: must be >= 0 (accepted range [0, inf)), got {arr.min()}"
            )
    return shape


class GustParams(NamedTuple):
    """Per-realisation gust constants on grid step dt: mean wind (3,), OU a (3,) and
    b = sigma sqrt(1 - a^2) (3,), sigma (3,), and the key the step noises come from."""

    mean: jax.Array
    a: jax.Array
    b: jax.Array
    sigma: jax.Array
    step_key: jax.Array
    init_key: jax.Array


def gust_params(wind: Wind, dt: float, dtype) -> GustParams:
    """Mean wind vector and OU coefficients a = exp(-dt/tau), b = sigma sqrt(1 - a^2)."""
    speed = jnp.asarray(wind.speed, dtype)
    beta = jnp.asarray(wind.direction, dtype)
    mean = jnp.stack([speed * cos(beta), speed * sin(beta), jnp.zeros_like(speed)])
    sig_h = jnp.asarray(wind.intensity_h, dtype) * speed
    sig_v = jnp.asarray(wind.intensity_v, dtype) * speed
    sigma = jnp.stack([sig_h, sig_h, sig_v])
    va = jnp.maximum(speed, 1.0)
    tau = jnp.stack([LENGTH_SCALE_H / va, LENGTH_SCALE_H / va, LENGTH_SCALE_V / va])
    a = jnp.exp(-dt / tau)
    init_key, step_key = jax.random.split(wind.key)
    return GustParams(mean, a, sigma * jnp.sqrt(1 - a**2), sigma, step_key, init_key)


def gust_initial(gp: GustParams):
    """g_0 ~ N(0, sigma^2) (stationary start), (3,)."""
    return gp.sigma * jax.random.normal(gp.init_key, (3,), jnp.float32).astype(gp.sigma.dtype)


NOISE_BLOCK = 64  # grid steps whose normals are drawn together


def gust_noise_block(gp: GustParams, c):
    """n_k for the grid steps k = c B .. c B + B - 1 (B = NOISE_BLOCK): (B, 3) standard
    normals drawn in float32 from fold_in(step_key, c), cast to the rollout's dtype."""
    n = jax.random.normal(jax.random.fold_in(gp.step_key, c), (NOISE_BLOCK, 3), jnp.float32)
    return n.astype(gp.sigma.dtype)


def gust_next(g, n_k, gp: GustParams):
    """g_{k+1} = a g_k + sigma sqrt(1 - a^2) n_k."""
    return gp.a * g + gp.b * n_k


def wind_grid(wind: Wind, config, dtype=None) -> jax.Array:
    """The wind w(t_k) on the rollout's grid, k = 0..N (unbatched).

    The gusts are those the rollout flies (the same noise blocks, docs/model.md §3).

    Args:
        wind: one unbatched :class:`Wind`.
        config: the :class:`jaxquad.Config` whose grid (``dt``, ``n_steps``) is sampled.
        dtype: the result's dtype (default: JAX's default float).

    Returns:
        The (N+1, 3) wind [m/s], N = ``config.n_steps``.
    """
    dtype = jnp.result_type(float) if dtype is None else dtype
    gp = gust_params(wind, config.dt, dtype)
    n_blocks = -(-config.n_steps // NOISE_BLOCK)
    noise = jax.vmap(lambda c: gust_noise_block(gp, c))(jnp.arange(n_blocks))
    noise = noise.reshape(-1, 3)[: config.n_steps]

    def step(g, n_k):
        g_next = gust_next(g, n_k, gp)
        return g_next, g_next

    g0 = gust_initial(gp)
    _, gs = jax.lax.scan(step, g0, noise)
    return gp.mean + jnp.concatenate([g0[None], gs])


def wind_at(t, grid, dt):
    """Linear interpolation of a (N+1, 3) grid at scalar time t (clamped at the ends)."""
    n = grid.shape[0] - 1
    s = jnp.clip(t / dt, 0.0, n)
    i = jnp.clip(jnp.floor(s).astype(jnp.int32), 0, n - 1)
    f = s - i
    return grid[i] * (1 - f) + grid[i + 1] * f
