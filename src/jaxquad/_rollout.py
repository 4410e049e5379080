"""Fixed-step RK4 rollout of the closed loop in one ``jax.lax.scan`` (docs/model.md §10).

:func:`rollout` flies one wind realisation and returns its time series and costs;
:func:`jaxquad.evaluate` (``_evaluate.py``) returns the costs only, for a batch of winds,
``vmap``-ed at that edge over the unbatched scan of this module. Both are jit-compiled once
per ``Config`` (a static pytree), shape and dtype, and differentiable in the gains; each
noise block of the scan is wrapped in ``jax.checkpoint`` so reverse-mode memory stays
bounded (one carry per block, the block's steps recomputed in the backward pass).

The control delay (docs/model.md §14): ``config.delay`` is the delay flown and the length
of the delay line. Given ``delay`` (one per flight in ``evaluate``, as the plant), the loop
reads the line at a traced index instead, an integer argument of the compiled loop, so
one compile flies every delay up to the Config's; without it the loop is that of the
Config's fixed delay.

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
import numpy as np

from jaxquad._actuators import delay_init, delay_push, delay_rows, effort_integrand, saturated
from jaxquad._closed_loop import (
    actuator_input,
    block_field,
    build,
    control_demand,
    split,
    start_state,
)
from jaxquad._config import Config, Physical
from jaxquad._cost import final_costs, is_healthy, stats_init, stats_update
from jaxquad._gains import Gains, check_gains
from jaxquad._guidance import wrap
from jaxquad._paths import path_function, reference
from jaxquad._vector import run_time_one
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
    """One flight on the grid t_k = k dt, k = 0..N (N+1 samples), from :func:`rollout`.

    Every array is in the rollout's dtype (the gains'); after divergence the series hold
    the frozen state.

    Attributes:
        t: the times (N+1,) [s].
        position: p (N+1, 3) [m].
        reference: p_ref (N+1, 3) [m].
        velocity: the inertial velocity (N+1, 3) [m/s].
        attitude: (phi, theta, psi) (N+1, 3) [rad].
        forward_speed: the controller's forward speed (N+1,) [m/s].
        velocity_command: the guidance law's V_c (N+1, 2) [m/s].
        speed_command: ||V_c|| (N+1,) [m/s].
        heading_command: the filtered chi_d (N+1,) [rad].
        guidance_state: q (N+1, 2): law 2's integral state, law 1's fading start offset
            (zeros from the reference start), docs/model.md §5.
        inputs: the controller's demand (N+1, 4): u1 [N], u2..u4 [N m]; sampled once per
            step under sampled control.
        applied_inputs: what reaches the plant at t_k (N+1, 4): the delayed held demand,
            or M T of the rotors.
        rotor_thrust: the rotors' thrusts T (N+1, 4) [N] (zeros with ideal actuators).
        error: p - p_ref (N+1, 3) [m].
        heading_error: wrap(psi - chi_ref) (N+1,) [rad].
        ise: the flight's ISE [m^2], a scalar, as in :class:`jaxquad.Costs`
            (docs/model.md §8, §18); so are the next seven.
        ise_planar: the planar ISE [m^2].
        ise_heading: the heading ISE [rad^2].
        diverged: whether the flight diverged (bool).
        peak_pitch: max |theta| [rad].
        saturation: the fraction of saturated steps [1].
        effort: the control effort [1].
        peak_roll: max |phi| [rad].
        diverged_at: the time of divergence [s] (inf if none).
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
    guidance_state: jax.Array
    inputs: jax.Array
    applied_inputs: jax.Array
    rotor_thrust: jax.Array
    error: jax.Array
    heading_error: jax.Array
    wind: jax.Array
    ise: jax.Array
    ise_planar: jax.Array
    ise_heading: jax.Array
    diverged: jax.Array
    peak_pitch: jax.Array
    saturation: jax.Array
    effort: jax.Array
    peak_roll: jax.Array
    diverged_at: jax.Array


def _dtype_of(gains):
    """The rollout's dtype: the gains' floating dtype (integers promote to the default float)."""
    return jnp.result_type(*jax.tree.leaves(gains), float)


def reference_grid(config: Config, dtype):
    """The reference on the rollout's grid and its half steps.

    Args:
        config: the :class:`Config` whose path (``path``, ``path_params``) and grid
            (``dt``, ``n_steps``) are sampled.
        dtype: the samples' dtype.

    Returns:
        A :class:`jaxquad.RefSample` at t = j dt / 2, j = 0..2N, every leaf with a leading
        axis of 2N+1.
    """
    ts = jnp.arange(2 * config.n_steps + 1, dtype=dtype) * jnp.asarray(config.dt / 2, dtype)
    return jax.vmap(lambda t: reference(path_function(config), t))(ts)


path_grid = jax.jit(reference_grid, static_argnums=1)
path_grid.__doc__ = """:func:`reference_grid`, compiled once per path, grid and dtype."""

_LOOP_PATH = "helix"


def loop_config(config: Config) -> Config:
    """The Config the compiled loop is keyed on: ``config`` with its path set aside. The
    loop flies the reference grid it is given (:func:`path_grid`), so every path of one
    scenario flies one compiled loop (docs/model.md §10)."""
    if config.path == _LOOP_PATH and not config.path_params:
        return config
    return config.replace(path=_LOOP_PATH, path_params=())


def _cast(tree, dtype):
    return type(tree)(*(jnp.asarray(v, dtype) for v in tree))


def _step_function(gains, config: Config, nominal, plant, delta0, gp, record, delay):
    """The scan's step, and the two pieces the final sample reuses: the field ``f`` and the
    sampled ``actuation``. Unbatched. The carry is the loop's ``Blocks``: RK4 combines them
    block by block, never a flat state vector. ``delay``: None (the Config's own delay) or
    the control delay in steps, a traced integer within the delay line."""
    n, dt = config.n_steps, config.dt
    loop = build(config)
    sampled = loop.sampled

    def f(x, r, w, hold, once=None):
        return block_field(x, r, w, gains, nominal, plant, delta0, config, hold, once)

    def axpy(a, dx, x):  # x + a dx, block by block
        return jax.tree.map(lambda xi, di: xi + a * di, x, dx)

    def actuation(x, k, buf, r, w, valid=True, once=None):
        """Sampled control (docs/model.md §14): the demand at x_k, what reaches the
        actuators this step (the demand of step k - delay), and the new delay line (left
        as it is past the grid, ``valid`` False)."""
        if not sampled:
            return None, None, buf
        u_k = control_demand(x, r, w, gains, nominal, delta0, config, once)
        u_mix, buf = delay_push(buf, k, u_k, delay, valid)
        return u_k, u_mix, buf

    def step(carry, inp):
        x, g, dead, dead_at, buf, stats = carry
        (k, r0, rh, r1), n_k = inp
        once = run_time_one(k, x.vehicle.dtype)  # jaxquad._vector.computed_once
        valid = k < n  # the last noise block may run past the grid
        g1 = jnp.where(valid, gust_next(g, n_k, gp), g)
        w0, w1 = gp.mean + g, gp.mean + g1
        wh = 0.5 * (w0 + w1)
        u_k, u_mix, buf1 = actuation(x, k, buf, r0, w0, valid, once)
        hold = None if u_mix is None else actuator_input(u_mix, config)
        k1, sig = f(x, r0, w0, hold, once)
        k2, _ = f(axpy(dt / 2, k1, x), rh, wh, hold, once)
        k3, _ = f(axpy(dt / 2, k2, x), rh, wh, hold, once)
        k4, _ = f(axpy(dt, k3, x), r1, w1, hold, once)
        incr = jax.tree.map(lambda a, b, c, d: a + 2 * b + 2 * c + d, k1, k2, k3, k4)
        x1 = axpy(dt / 6, incr, x)
        kin = loop.plant.kinematics(x1.vehicle, w1)
        dead1 = dead | (valid & ~is_healthy(x1, kin.p, kin.att, r1.p, config))
        dead_at = jnp.where(dead1 & ~dead, k + 1, dead_at)
        frozen = dead1 | ~valid
        x1 = jax.tree.map(lambda a, b: jnp.where(frozen, a, b), x, x1)
        # a frozen step keeps x, whose |phi|, |theta| the peaks already hold: no second
        # kinematics
        theta1 = jnp.where(frozen, jnp.zeros_like(kin.att[1]), kin.att[1])
        phi1 = jnp.where(frozen, jnp.zeros_like(kin.att[0]), kin.att[0])
        if sampled:
            sig = sig._replace(u=u_k)
        else:
            u_mix = sig.u
        sat = saturated(u_mix, config) if loop.rotors else jnp.asarray(False)
        stats = stats_update(
            stats, phi1, theta1, sat, effort_integrand(u_mix, config), valid & ~dead1, dt
        )
        out = (x, w0, sig) if record else None
        return (x1, g1, dead1, dead_at, buf1, stats), out

    return step, f, actuation


def _scan_inputs(at, ref_half, n):
    """Per-step inputs (k, r_k, r_k+1/2, r_k+1), padded to whole noise blocks and shaped
    (blocks, NOISE_BLOCK, ...); padded steps carry k = n (no step)."""
    n_blocks = -(-n // NOISE_BLOCK)
    pad = n_blocks * NOISE_BLOCK - n
    xs = (jnp.arange(n), at(slice(0, -1, 2)), ref_half, at(slice(2, None, 2)))
    xs = jax.tree.map(
        lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]).reshape(
            n_blocks, NOISE_BLOCK, *a.shape[1:]
        ),
        xs,
    )
    return (xs[0].at[-1, NOISE_BLOCK - pad :].set(n) if pad else xs[0], *xs[1:])


def _simulate(
    gains, config: Config, wind: Wind, nominal: Physical, plant: Physical, record, delay=None,
    refs=None,
):  # fmt: skip
    """The scan. Returns (costs, diverged_step, outputs or None). Unbatched.

    ``refs``: the reference grid (:func:`reference_grid`) to fly, default the Config's
    path's; the loop reads nothing else of the path.

    ``nominal``: the vehicle the controller knows; ``plant``: the one flown; ``delay``:
    None for the Config's own delay (the delay line of exactly ``config.delay_steps``
    demands, the loop of a fixed delay), or the control delay in steps, an integer array
    read at a traced index of a line of ``config.delay_steps + 1`` demands (one compile
    for every delay; clipped to [0, ``config.delay_steps``], :func:`_delay_steps` checks
    concrete values), docs/model.md §14."""
    dtype = _dtype_of(gains)
    gains, nominal, plant = _cast(gains, dtype), _cast(nominal, dtype), _cast(plant, dtype)
    n = config.n_steps
    loop = build(config)
    traced = delay is not None
    if traced:
        delay = jnp.clip(delay, 0, config.delay_steps)
    refs = reference_grid(config, dtype) if refs is None else _cast(refs, dtype)
    at = lambda sl: jax.tree.map(lambda a: a[sl], refs)  # noqa: E731
    ref_full, ref_half = at(slice(0, None, 2)), at(slice(1, None, 2))
    gp = gust_params(wind, dt=config.dt, dtype=dtype)
    g0 = gust_initial(gp)
    x0, delta0 = start_state(at(0), gp.mean + g0, gains, config, dtype, plant)
    x0 = split(x0, config)
    step, f, actuation = _step_function(gains, config, nominal, plant, delta0, gp, record, delay)

    # reverse mode keeps one carry per noise block and recomputes the block's steps in
    # its backward pass (docs/model.md §10): per block, not per step, is faster and smaller
    @functools.partial(jax.checkpoint, prevent_cse=False)
    def block(carry, inp):
        c, xs_block = inp
        return jax.lax.scan(step, carry, (xs_block, gust_noise_block(gp, c)))

    xs = _scan_inputs(at, ref_half, n)
    buf0 = None
    if loop.sampled:
        u_0 = control_demand(x0, at(0), gp.mean + g0, gains, nominal, delta0, config)
        buf0 = delay_init(u_0, delay_rows(config.delay_steps, traced))
    att0 = loop.plant.kinematics(x0.vehicle, gp.mean + g0).att
    carry0 = (x0, g0, jnp.asarray(False), jnp.asarray(-1), buf0, stats_init(att0[0], att0[1]))
    (xn, gn, dead, dead_at, buf_n, stats), outs = jax.lax.scan(
        block, carry0, (jnp.arange(xs[0].shape[0]), xs)
    )
    costs = final_costs(xn.cost, dead, stats, config)
    if not record:
        return costs, dead_at, None
    # the series of steps 0..N-1, then the sample at t_N
    outs = jax.tree.map(lambda a: a.reshape(a.shape[0] * a.shape[1], *a.shape[2:])[:n], outs)
    wn = gp.mean + gn
    u_n, u_mix, _ = actuation(xn, jnp.asarray(n), buf_n, at(-1), wn)
    _, sig_n = f(xn, at(-1), wn, None if u_mix is None else actuator_input(u_mix, config))
    sig_n = sig_n if u_n is None else sig_n._replace(u=u_n)
    xs_all, w_all, sig_all = jax.tree.map(
        lambda a, b: jnp.concatenate([a, b[None]]), outs, (xn, wn, sig_n)
    )
    return costs, dead_at, (xs_all, w_all, sig_all, ref_full)


def _trajectory(config, costs, dead_at, outs, dtype) -> Trajectory:
    blocks, ws, sig, ref = outs
    loop = build(config)
    kin = jax.vmap(lambda v, w: loop.plant.kinematics(v, w))(blocks.vehicle, ws)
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
        guidance_state=blocks.q,
        inputs=sig.u,
        applied_inputs=sig.applied,
        rotor_thrust=blocks.rotors if loop.rotors else jnp.zeros_like(sig.u),
        error=kin.p - ref.p,
        heading_error=wrap(kin.att[:, 2] - ref.chi),
        wind=ws,
        **costs._asdict(),
        diverged_at=jnp.where(dead_at >= 0, dead_at * jnp.asarray(config.dt, dtype), inf),
    )


@jax.jit
def _rollout_jit(gains, config, wind, nominal, plant, delay, refs):
    costs, dead_at, outs = _simulate(gains, config, wind, nominal, plant, True, delay, refs)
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


def _check_plant(plant: Physical, wshape) -> bool:
    """Validate a plant's leaves: scalars (one plant) or the wind batch's shape (one per
    flight). Returns whether it is batched."""
    if not isinstance(plant, Physical):
        raise ValueError(f"phys: expected a jaxquad.Physical, got {type(plant).__name__}")
    shapes = {jnp.shape(v) for v in plant}
    if shapes == {()}:
        return False
    if shapes == {tuple(wshape)} and wshape != ():
        return True
    raise ValueError(
        f"phys: every field must be a scalar or have the wind batch's shape {tuple(wshape)}, "
        f"got shapes {sorted(shapes)}"
    )


def _delay_steps(delay, config: Config, wshape):
    """The control delay ``delay`` [s] of :func:`rollout` / :func:`jaxquad.evaluate` in grid
    steps (int32), and whether it is batched; (None, False) for ``delay=None`` (the
    Config's own). A scalar (every flight) or the wind batch's shape (one per flight);
    concrete values must be whole multiples of dt in [0, ``config.delay``], the delay
    line's length (docs/model.md §14). Traced values are rounded to whole steps here and
    clipped to the line in the loop."""
    if delay is None:
        return None, False
    shape = jnp.shape(delay)
    if shape != () and shape != tuple(wshape):
        raise ValueError(
            f"delay: must be a scalar or have the wind batch's shape {tuple(wshape)}, got "
            f"shape {shape}"
        )
    if isinstance(delay, jax.core.Tracer):
        return jnp.round(delay / config.dt).astype(jnp.int32), shape != ()
    d = np.asarray(delay, dtype=float)
    steps = d / config.dt
    whole = np.round(steps)
    bad = ~np.isfinite(steps) | (np.abs(steps - whole) > 1e-9 * np.maximum(1.0, np.abs(steps)))
    if bad.any():
        raise ValueError(
            f"delay: must be a whole multiple of dt = {config.dt} s, got {d[bad].flat[0]} s"
        )
    out = (whole < 0) | (whole > config.delay_steps)
    if out.any():
        raise ValueError(
            f"delay: accepted range [0, config.delay] = [0, {config.delay}] s (the delay "
            f"line holds config.delay / dt = {config.delay_steps} steps; set config.delay to "
            f"the longest delay to fly), got {d[out].flat[0]} s"
        )
    return jnp.asarray(whole, jnp.int32), shape != ()


def rollout(
    gains: Gains,
    config: Config,
    wind: Wind | None = None,
    phys: Physical | None = None,
    *,
    delay=None,
):
    """Fly one flight and record its time series and costs.

    Jit-compiled once per Config (its path set aside), shape and dtype; differentiable in
    the gains. The computation runs in the gains' dtype.

    Args:
        gains: scalar :class:`Gains` (float32 or float64 leaves).
        config: the scenario.
        wind: one unbatched :class:`Wind` (default: calm air, :meth:`Wind.calm`).
        phys: the plant's constants, a :class:`Physical` of scalars (default: the
            Config's; ``mass_scale``/``drag_scale`` apply on top); the controller always
            uses the Config's nominal vehicle (docs/model.md §15).
        delay: the control delay [s] flown instead of ``config.delay``, a whole multiple
            of dt in [0, ``config.delay``] (the Config's delay sizes the delay line; every
            delay up to it flies the same compiled loop, docs/model.md §14).

    Returns:
        The flight's :class:`Trajectory`.

    Raises:
        ValueError: for gains that are not scalar or not finite and > 0, a batched or bad
            wind, a ``phys`` that is not a scalar :class:`Physical`, or a delay off the
            grid or outside [0, ``config.delay``].
    """
    wind = Wind.calm() if wind is None else wind
    gshape, wshape = _check_inputs(gains, config, wind)
    if gshape != () or wshape != ():
        raise ValueError(
            f"rollout: expects scalar gains and one unbatched wind, got gains shape {gshape} "
            f"and wind shape {wshape}; use jaxquad.evaluate for batches"
        )
    dtype = _dtype_of(gains)
    plant = config.plant_physical(phys, dtype)
    _check_plant(plant, ())
    steps, _ = _delay_steps(delay, config, ())
    refs = path_grid(config, dtype)
    loop = loop_config(config)
    return _rollout_jit(gains, loop, wind, config.physical(dtype), plant, steps, refs)
