"""Fixed-step RK4 rollout of the closed loop in one ``jax.lax.scan`` (spec section 10).

:func:`rollout` flies one wind realisation and returns its time series and costs;
:func:`evaluate` returns the costs only, for a batch of winds (and optionally a batch of
gain sets), ``vmap``-ed at this edge over the unbatched step. Both are jit-compiled once
per ``Config`` (a static pytree), shape and dtype, and differentiable in the gains; the
scan step is wrapped in ``jax.checkpoint`` so reverse-mode memory stays bounded.

The reference path is sampled once on the grid t_k and the half steps t_k + dt/2 (it is
the same for every flight of a batch); the gusts are drawn step by step inside the scan
(:mod:`jaxquad._wind`), so no (B, N, 3) wind array is ever stored. The computation runs
in the dtype of the gains (float32 or float64); the library never switches x64 on.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.sharding import AxisType, PartitionSpec

from jaxquad._closed_loop import field, initial_state, split
from jaxquad._config import Config, Physical
from jaxquad._cost import Costs, final_costs, is_healthy
from jaxquad._dynamics import kinematics
from jaxquad._gains import Gains, check_gains
from jaxquad._guidance import wrap
from jaxquad._paths import path_function, reference
from jaxquad._wind import (
    NOISE_BLOCK,
    Wind,
    check_wind,
    gust_initial,
    gust_next,
    gust_noise_block,
    gust_params,
)


class Trajectory(NamedTuple):
    """One flight on the grid t_k, k = 0..N (shapes for N+1 samples).

    t (N+1,) [s]; position, reference, velocity, wind (N+1, 3) [m, m, m/s, m/s];
    attitude (N+1, 3) (phi, theta, psi) [rad]; forward_speed (N+1,) [m/s];
    velocity_command (N+1, 2) the guidance law's V_c [m/s]; speed_command (N+1,) ||V_c||;
    heading_command (N+1,) filtered chi_d [rad]; inputs (N+1, 4) (u1 [N], u2..u4 [N m]);
    error (N+1, 3) p - p_ref [m]; heading_error (N+1,) wrap(psi - chi_ref) [rad];
    ise, ise_planar, ise_heading, diverged: the costs; diverged_at: time of divergence
    [s] (inf if none). After divergence the series hold the frozen state.
    """

    t: jax.Array
    position: jax.Array
    reference: jax.Array
    velocity: jax.Array
    attitude: jax.Array
    forward_speed: jax.Array
    velocity_command: jax.Array
    speed_command: jax.Array
    heading_command: jax.Array
    inputs: jax.Array
    error: jax.Array
    heading_error: jax.Array
    wind: jax.Array
    ise: jax.Array
    ise_planar: jax.Array
    ise_heading: jax.Array
    diverged: jax.Array
    diverged_at: jax.Array


def _dtype_of(gains):
    """The rollout's dtype: the gains' floating dtype (integers promote to the default float)."""
    return jnp.result_type(*jax.tree.leaves(gains), float)


def reference_grid(config: Config, dtype):
    """RefSample at t = j dt / 2, j = 0..2N (leading axis 2N+1)."""
    ts = jnp.arange(2 * config.n_steps + 1, dtype=dtype) * jnp.asarray(config.dt / 2, dtype)
    return jax.vmap(lambda t: reference(path_function(config), t))(ts)


def _simulate(gains, config: Config, wind: Wind, phys: Physical, record: bool):
    """The scan. Returns (costs, diverged_step, outputs or None). Unbatched."""
    dtype = _dtype_of(gains)
    gains = Gains(*(jnp.asarray(g, dtype) for g in gains))
    phys = Physical(*(jnp.asarray(v, dtype) for v in phys))
    n, dt = config.n_steps, config.dt
    refs = reference_grid(config, dtype)
    at = lambda sl: jax.tree.map(lambda a: a[sl], refs)  # noqa: E731
    ref_full, ref_half = at(slice(0, None, 2)), at(slice(1, None, 2))
    gp = gust_params(wind, dt, dtype)
    g0 = gust_initial(gp)
    x0, delta0 = initial_state(at(0), gp.mean + g0, gains, config, dtype)

    def f(x, r, w):
        return field(x, r, w, gains, phys, delta0, config)

    @jax.checkpoint
    def step(carry, inp):
        x, g, dead, dead_at = carry
        (k, r0, rh, r1), n_k = inp
        valid = k < n  # the last noise block may run past the grid
        g1 = jnp.where(valid, gust_next(g, n_k, gp), g)
        w0, w1 = gp.mean + g, gp.mean + g1
        wh = 0.5 * (w0 + w1)
        k1, sig = f(x, r0, w0)
        k2, _ = f(x + (dt / 2) * k1, rh, wh)
        k3, _ = f(x + (dt / 2) * k2, rh, wh)
        k4, _ = f(x + dt * k3, r1, w1)
        x1 = x + (dt / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        kin = kinematics(split(x1, config).vehicle, w1, config)
        dead1 = dead | (valid & ~is_healthy(x1, kin.p, kin.att, r1.p, config))
        dead_at = jnp.where(dead1 & ~dead, k + 1, dead_at)
        x1 = jnp.where(dead1 | ~valid, x, x1)
        out = (x, w0, sig) if record else None
        return (x1, g1, dead1, dead_at), out

    def block(carry, inp):
        c, xs_block = inp
        return jax.lax.scan(step, carry, (xs_block, gust_noise_block(gp, c)))

    # per-step inputs, padded to whole noise blocks and shaped (blocks, NOISE_BLOCK, ...)
    n_blocks = -(-n // NOISE_BLOCK)
    pad = n_blocks * NOISE_BLOCK - n
    xs = (jnp.arange(n), at(slice(0, -1, 2)), ref_half, at(slice(2, None, 2)))
    xs = jax.tree.map(
        lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]).reshape(
            n_blocks, NOISE_BLOCK, *a.shape[1:]
        ),
        xs,
    )
    xs = (xs[0].at[-1, NOISE_BLOCK - pad :].set(n) if pad else xs[0], *xs[1:])
    carry0 = (x0, g0, jnp.asarray(False), jnp.asarray(-1))
    (xn, gn, dead, dead_at), outs = jax.lax.scan(block, carry0, (jnp.arange(n_blocks), xs))
    if record:
        outs = jax.tree.map(lambda a: a.reshape(-1, *a.shape[2:])[:n], outs)
    costs = final_costs(split(xn, config).cost, dead, config)
    if not record:
        return costs, dead_at, None
    wn = gp.mean + gn
    _, sig_n = f(xn, at(-1), wn)
    xs_all = jnp.concatenate([outs[0], xn[None]])
    w_all = jnp.concatenate([outs[1], wn[None]])
    sig_all = jax.tree.map(lambda a, b: jnp.concatenate([a, b[None]]), outs[2], sig_n)
    return costs, dead_at, (xs_all, w_all, sig_all, ref_full)


def _trajectory(config, costs, dead_at, outs, dtype) -> Trajectory:
    xs, ws, sig, ref = outs
    blocks = jax.vmap(lambda x: split(x, config))(xs)
    kin = jax.vmap(lambda v, w: kinematics(v, w, config))(blocks.vehicle, ws)
    t = jnp.arange(config.n_steps + 1, dtype=dtype) * jnp.asarray(config.dt, dtype)
    inf = jnp.asarray(math.inf, dtype)
    return Trajectory(
        t=t,
        position=kin.p,
        reference=ref.p,
        velocity=kin.vel,
        attitude=kin.att,
        forward_speed=kin.speed,
        velocity_command=sig.v_c,
        speed_command=sig.speed_cmd,
        heading_command=blocks.heading[:, 0],
        inputs=sig.u,
        error=kin.p - ref.p,
        heading_error=wrap(kin.att[:, 2] - ref.chi),
        wind=ws,
        ise=costs.ise,
        ise_planar=costs.ise_planar,
        ise_heading=costs.ise_heading,
        diverged=costs.diverged,
        diverged_at=jnp.where(dead_at >= 0, dead_at * jnp.asarray(config.dt, dtype), inf),
    )


@jax.jit
def _rollout_jit(gains, config, wind, phys):
    costs, dead_at, outs = _simulate(gains, config, wind, phys, record=True)
    return _trajectory(config, costs, dead_at, outs, _dtype_of(gains))


def _check_inputs(gains, config, wind):
    if not isinstance(gains, Gains):
        raise ValueError(f"gains: expected a jaxquad.Gains, got {type(gains).__name__}")
    if not isinstance(config, Config):
        raise ValueError(f"config: expected a jaxquad.Config, got {type(config).__name__}")
    check_gains(gains)
    shapes = {jnp.shape(g) for g in gains}
    if len(shapes) != 1:
        raise ValueError(f"gains: every field must have the same batch shape, got {sorted(shapes)}")
    return shapes.pop(), check_wind(wind)


def rollout(gains: Gains, config: Config, wind: Wind | None = None, phys: Physical | None = None):
    """Fly one flight: scalar ``gains``, one unbatched ``wind`` (default: calm air).

    Returns a :class:`Trajectory` (time series and costs). ``phys`` overrides the
    config's vehicle constants (e.g. for domain randomisation under ``vmap``).
    """
    wind = Wind.calm() if wind is None else wind
    gshape, wshape = _check_inputs(gains, config, wind)
    if gshape != () or wshape != ():
        raise ValueError(
            f"rollout: expects scalar gains and one unbatched wind, got gains shape {gshape} "
            f"and wind shape {wshape}; use jaxquad.evaluate for batches"
        )
    dtype = _dtype_of(gains)
    return _rollout_jit(gains, config, wind, config.physical(dtype) if phys is None else phys)


@functools.cache
def batch_mesh():
    """A one-axis mesh ("batch") over all devices (None on one device)."""
    if jax.device_count() == 1:
        return None
    return jax.make_mesh((jax.device_count(),), ("batch",), axis_types=(AxisType.Auto,))


@jax.jit
def _evaluate_jit(gains, config, winds, phys):
    def one(g, w):
        return _simulate(g, config, w, phys, record=False)[0]

    def local(gains, winds):
        over_winds = jax.vmap(one, in_axes=(None, 0))
        if jnp.ndim(gains.lambda_v) == 0:
            return over_winds(gains, winds)
        return jax.vmap(over_winds, in_axes=(0, None))(gains, winds)

    mesh = batch_mesh()
    if mesh is None or winds.speed.shape[0] < jax.device_count():
        return local(gains, winds)
    # each device flies its slice of the winds; gains and constants are replicated
    w_axis = PartitionSpec("batch")
    out_axis = (
        PartitionSpec("batch") if jnp.ndim(gains.lambda_v) == 0 else PartitionSpec(None, "batch")
    )
    sharded = jax.shard_map(
        local, mesh=mesh, in_specs=(PartitionSpec(), w_axis), out_specs=out_axis, check_vma=False
    )
    return sharded(gains, winds)


def _pad_to_devices(flat_w):
    """Repeat the last wind so the flat batch divides evenly across devices (a batch
    smaller than the device count stays on one device)."""
    n = jnp.shape(flat_w.speed)[0]
    pad = -n % jax.device_count()
    if pad == 0 or n < jax.device_count():
        return flat_w
    return jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]), flat_w)


def evaluate(gains: Gains, config: Config, winds: Wind, phys: Physical | None = None) -> Costs:
    """Costs of every flight of a batch, without time series.

    ``winds``: a :class:`Wind` whose leaves carry batch axes L (e.g. from
    :func:`jaxquad.wind_batch`); ``gains``: scalar leaves, or leaves with common batch
    axes G (every gain set flies every wind, with the same gusts). Returns
    :class:`Costs` with leading axes G + L. Differentiable in the gains; safe under
    ``vmap`` and ``grad`` (the input checks skip traced values). With more than one
    device the wind batch is sharded across ``jax.devices()`` automatically.
    """
    gshape, wshape = _check_inputs(gains, config, winds)
    flat_w = jax.tree.map(lambda a: jnp.reshape(a, (-1, *jnp.shape(a)[len(wshape) :])), winds)
    n_w = jnp.shape(flat_w.speed)[0]
    flat_w = _pad_to_devices(flat_w)
    flat_g = gains if gshape == () else jax.tree.map(lambda a: jnp.reshape(a, (-1,)), gains)
    dtype = _dtype_of(gains)
    costs = _evaluate_jit(flat_g, config, flat_w, config.physical(dtype) if phys is None else phys)
    return jax.tree.map(lambda a: jnp.reshape(a[..., :n_w], (*gshape, *wshape)), costs)
