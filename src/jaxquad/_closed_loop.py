"""The closed loop as ONE pure vector field (docs/model.md §1). Unbatched.

State x (flat): vehicle (9 nonholonomic / 12 rigid-body) | rotor thrusts (4, with
``actuators="rotors"``) | q (2, the guidance law's state: law 2's integral, law 1's
fading start) | zeta (1, altitude integral, with ``altitude_ki > 0``) | speed filter (3) |
heading filter (3) | cost accumulators (3). Blocks that an option does not use are absent,
so the default layout is the paper's loop.

:func:`build` resolves a Config's options once into a :class:`Loop` (the plant's and the
guidance law's functions, the roll channel, the speed law, and flags for the rest), as a
simulator builds its step; the functions below read the Loop and test no option.
:func:`field` is the loop at one instant given the reference sample and wind there;
:func:`vector_field` is f(t, x) with the reference and wind evaluated at t, for
linearisation and reference ODE solvers. The RK4 rollout calls :func:`block_field` with
the reference and wind precomputed on its grid; both are the same function.

``nominal`` is the vehicle the controller knows (the Config's constants) and ``plant``
the one flown (docs/model.md §15). With sampled control (docs/model.md §14) the
controller is evaluated once per step by :func:`control_demand` and ``hold`` carries the
held, delayed result into the field: the demand u (ideal actuators) or the rotor
commands T_c (rotors).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad import _observer, _vector
from jaxquad._actuators import mix, motor_lag, rotor_commands
from jaxquad._control import (
    altitude_thrust,
    bank_command,
    ii_pitch_torque,
    roll_torque,
    yaw_torque,
)
from jaxquad._cost import cost_integrands
from jaxquad._dynamics import (
    CACHED_CONFIGS,
    Plant,
    air_velocity_xy,
    plant_model,
    start_vehicle,
)
from jaxquad._filters import filter3, filter3_rest
from jaxquad._guidance import Law, guidance_law, speed_and_heading_input
from jaxquad._paths import path_function, reference
from jaxquad._wind import wind_at


class Loop(NamedTuple):
    """One Config's closed loop with every option resolved (:func:`build`).

    plant, law: the plant's and the guidance law's functions (``plant.rolls``: it has a
    roll channel); banks: the side-slip loop commands it (else roll is held at zero); measured:
    the bank's turn rate is psi_dot (else the heading command's rate); speed_law: the I&I
    pitch law with its form and drag model bound; observes: the speed loop's disturbance
    observer (``ii_drag="observer"``); rotors, sampled, integral, trimmed: four rotors,
    sampled control, the altitude integral, the trimmed start; sizes: the state's block
    sizes.
    """

    plant: Plant
    law: Law
    banks: bool
    measured: bool
    speed_law: Callable
    observes: bool
    rotors: bool
    sampled: bool
    integral: bool
    trimmed: bool
    sizes: tuple


@functools.lru_cache(maxsize=CACHED_CONFIGS)
def build(config) -> Loop:
    """The :class:`Loop` of a Config: where each option is resolved, once per Config (for
    the last :data:`jaxquad._dynamics.CACHED_CONFIGS` Configs)."""
    plant = plant_model(config)
    rotors, integral = config.actuators == "rotors", config.altitude_ki > 0
    observes = config.ii_drag == "observer"
    speed_law = functools.partial(
        ii_pitch_torque, form=config.ii_form, drag=config.ii_drag == "nominal"
    )
    return Loop(
        plant=plant,
        law=guidance_law(config),
        banks=config.lateral != "none",
        measured=config.lateral_rate == "measured",
        speed_law=speed_law,
        observes=observes,
        rotors=rotors,
        sampled=config.control == "sampled",
        integral=integral,
        trimmed=config.start == "trim",
        sizes=(
            plant.size,
            4 if rotors else 0,
            2,
            1 if integral else 0,
            3,
            3,
            1 if observes else 0,
            3,
        ),
    )


class Blocks(NamedTuple):
    """Views of the flat state: vehicle, rotors (4,) or (0,), q (2,), zeta (1,) or (0,),
    speed filter (3,), heading filter (3,), the disturbance observer's xi (1,) or (0,),
    cost accumulators (3,)."""

    vehicle: jax.Array
    rotors: jax.Array
    q: jax.Array
    zeta: jax.Array
    speed: jax.Array
    heading: jax.Array
    observer: jax.Array
    cost: jax.Array


def state_size(config) -> int:
    """The length of the flat state x of a Config's loop.

    Args:
        config: the :class:`jaxquad.Config`.

    Returns:
        The sum of its blocks' sizes: vehicle (9 nonholonomic / 12 rigid-body), rotor
        thrusts (4 with ``actuators="rotors"``), q (2), zeta (1 with ``altitude_ki > 0``),
        speed filter (3), heading filter (3), observer (1 with ``ii_drag="observer"``),
        cost accumulators (3).
    """
    return sum(build(config).sizes)


def split(x, config) -> Blocks:
    """The flat state (or derivative) cut into its blocks; absent blocks are empty."""
    return Blocks(*_vector.split(x, build(config).sizes))


def join(blocks) -> jax.Array:
    """The flat state (or derivative) from its blocks; absent blocks are skipped."""
    return jnp.concatenate([b for b in blocks if b.shape[0] > 0])


class Signals(NamedTuple):
    """Loop signals at one instant (for time series): V_c (2,), ||V_c||, the controller's
    demand u_c (4,) and the thrust and torques that reach the plant (4,)."""

    v_c: jax.Array
    speed_cmd: jax.Array
    u: jax.Array
    applied: jax.Array


class _Commands(NamedTuple):
    """Guidance and command filters at one instant."""

    eps: jax.Array
    v_c: jax.Array
    speed_in: jax.Array
    speed_dot: jax.Array
    jerk: jax.Array
    heading_dot: jax.Array


def _commands(b, kin, ref, gains, delta0, loop, config) -> _Commands:
    eps = kin.p[:2] - ref.p[:2]
    v_c = loop.law.velocity(eps, b.q, ref, gains, delta0)
    speed_in, heading_in = speed_and_heading_input(v_c, b.heading[0], config.v_min)
    speed_dot, jerk = filter3(b.speed, speed_in, config.filter_bandwidth)
    heading_dot, _ = filter3(b.heading, heading_in, config.filter_bandwidth)
    return _Commands(eps, v_c, speed_in, speed_dot, jerk, heading_dot)


def _roll(b, kin, w, nominal, loop, config):
    """u2: roll held at zero, or tracking the side-slip loop's bank (docs/model.md §7)."""
    if not loop.banks:
        return roll_torque(kin.att, kin.rates, nominal, config)
    u = loop.plant.loop_velocity(kin, w)
    air = air_velocity_xy(kin.vel, w)
    r = kin.rates[2] if loop.measured else b.heading[1]
    phi_c = bank_command(kin.speed, u, air, kin.trig, r, nominal, config)
    return roll_torque(kin.att, kin.rates, nominal, config, phi_c)


def _forward_thrust(u1, kin, loop):
    """The thrust whose tilt drives the forward speed: u1 sin(theta) cos(phi) is the
    forward force, so rho = m / (u1 cos phi) under the side-slip loop, m / u1 without."""
    return u1 * kin.trig[1][0] if loop.banks else u1


def _estimate(b, kin, config):
    """The disturbance observer's delta_hat (docs/model.md §7)."""
    return _observer.estimate(b.observer[0], kin.speed, config.observer_bandwidth)


def _demand(b, kin, ref, w, jerk, gains, nominal, loop, config):
    """The controller's u_c = (u1, u2, u3, u4) (docs/model.md §7, §16)."""
    zeta = b.zeta[0] if loop.integral else None
    u1 = altitude_thrust(kin.p[2], kin.vel[2], ref, kin.trig[1], nominal, config, zeta)
    u2 = _roll(b, kin, w, nominal, loop, config) if loop.plant.rolls else 0 * u1
    u1_fwd = _forward_thrust(u1, kin, loop)
    extra = {"disturbance": _estimate(b, kin, config)} if loop.observes else {}
    u3 = loop.speed_law(
        kin.speed, kin.att, kin.rates, u1_fwd, b.speed, jerk, gains, nominal, **extra
    )
    u4 = yaw_torque(kin.att, kin.rates, b.heading, nominal, config)
    return jnp.stack([u1, u2, u3, u4])


def control_demand(b, ref, w, gains, nominal, delta0, config, once=None):
    """u_c (4,) at the state's :class:`Blocks` ``b``: what a sampled controller computes at
    a step's start (``once``: see :func:`block_field`)."""
    loop = build(config)
    kin = loop.plant.kinematics(b.vehicle, w, once)
    cmd = _commands(b, kin, ref, gains, delta0, loop, config)
    return _demand(b, kin, ref, w, cmd.jerk, gains, nominal, loop, config)


def actuator_input(u, config):
    """What the actuators receive from a demand u: u itself (ideal) or the rotor
    commands T_c (rotors, docs/model.md §13)."""
    return rotor_commands(u, config) if build(config).rotors else u


def field(x, ref, w, gains, nominal, plant, delta0, config, hold=None):
    """dx/dt (flat) and the loop signals at one instant: :func:`block_field` on the flat
    state.

    ``ref``: RefSample at t; ``w``: wind (3,) at t; ``delta0``: law 2's Delta(t0) (2,);
    ``hold``: the held actuator input under sampled control (see :func:`actuator_input`),
    ignored under continuous control. Under sampled control the demand is not
    evaluated here: ``Signals.u`` is zeros (the rollout records the sampled demand).
    """
    db, sig = block_field(split(x, config), ref, w, gains, nominal, plant, delta0, config, hold)
    return join(db), sig


def block_field(b, ref, w, gains, nominal, plant, delta0, config, hold=None, once=None):
    """:func:`field` on the state's :class:`Blocks`, returning the derivative's Blocks:
    what the RK4 scan integrates, so no flat state is split or joined in its loop.
    ``once``: a run-time one (:func:`jaxquad._vector.run_time_one`): the values that many
    kernels read (the attitude's trig, the rigid body's body-frame drag) are then computed
    once per state, the same values in a program that XLA fuses otherwise, so a flight's
    last bits may move (:func:`jaxquad._vector.computed_once`, docs/model.md §10)."""
    loop = build(config)
    kin = loop.plant.kinematics(b.vehicle, w, once)
    cmd = _commands(b, kin, ref, gains, delta0, loop, config)
    if loop.sampled:
        if hold is None:
            raise ValueError("field: control='sampled' needs the held actuator input 'hold'")
        demand, act = jnp.zeros(4, b.vehicle.dtype), hold
    else:
        demand = _demand(b, kin, ref, w, cmd.jerk, gains, nominal, loop, config)
        act = actuator_input(demand, config)
    if loop.rotors:
        u, rotor_dot = mix(b.rotors, config), motor_lag(b.rotors, act, config)
    else:
        u, rotor_dot = act, b.rotors
    zeta_dot = (kin.p[2:3] - ref.p[2:3]) if loop.integral else b.zeta
    if loop.observes:  # a_f from the thrust applied: at rest the one the law commanded
        a_f = _observer.forward_acceleration(
            kin.att[1], _forward_thrust(u[0], kin, loop), nominal.mass
        )
        xi_dot = _observer.rate(b.observer, kin.speed, a_f, config.observer_bandwidth)
    else:
        xi_dot = b.observer
    db = Blocks(
        loop.plant.derivative(b.vehicle, u, w, plant, kin.trig, once),
        rotor_dot,
        loop.law.rate(cmd.eps, b.q, ref, gains),
        zeta_dot,
        cmd.speed_dot,
        cmd.heading_dot,
        xi_dot,
        cost_integrands(kin.p, kin.att[2], ref),
    )
    return db, Signals(cmd.v_c, cmd.speed_in, demand, u)


def initial_state(ref0, w0, gains, config, dtype, phys=None):
    """x(0) and Delta0 (docs/model.md §4, §12), unbatched.

    Hover or trim at p_ref(0) + offset, integrators zero, rotors at their share of the
    thrust that holds the plant, each filter at rest at its input's initial value.

    Args:
        ref0: the reference at t = 0, a :class:`jaxquad.RefSample`.
        w0: the wind at t = 0 (3,) [m/s].
        gains: scalar :class:`jaxquad.Gains`.
        config: the :class:`jaxquad.Config`.
        dtype: the state's dtype.
        phys: the plant's constants before ``mass_scale``/``drag_scale`` (default
            nominal).

    Returns:
        (x0, delta0): the flat state (:func:`state_size`,) and law 2's Delta0 (2,) [m/s]
        (zeros under law 1 and under ``law2_start="reference"``).
    """
    return start_state(ref0, w0, gains, config, dtype, config.plant_physical(phys, dtype))


def start_state(ref0, w0, gains, config, dtype, plant):
    """:func:`initial_state` for the final plant constants ``plant`` (scales applied)."""
    loop = build(config)
    p0 = ref0.p + jnp.asarray(config.initial_offset, dtype)
    vehicle, u1_0 = start_vehicle(p0, ref0, w0, plant, config, loop.trimmed)
    kin = loop.plant.kinematics(vehicle, w0)
    psi0 = kin.att[2]
    eps0 = kin.p[:2] - ref0.p[:2]
    q0, delta0 = loop.law.start(eps0, loop.plant.loop_velocity(kin, w0), ref0, gains)
    v_c0 = loop.law.velocity(eps0, q0, ref0, gains, delta0)
    speed0, heading0 = speed_and_heading_input(v_c0, psi0, config.v_min)
    rotors = jnp.full((4 if loop.rotors else 0,), u1_0 / 4, dtype)
    zeta = jnp.zeros((1 if loop.integral else 0,), dtype)
    h0 = heading0 if loop.trimmed else psi0
    if loop.observes:  # at rest at the start's thrust: delta_hat(0) = -a_f(0)
        a_f0 = _observer.forward_acceleration(
            kin.att[1], _forward_thrust(u1_0, kin, loop), config.mass
        )
        xi0 = _observer.start(a_f0, kin.speed, config.observer_bandwidth)[None].astype(dtype)
    else:
        xi0 = jnp.zeros((0,), dtype)
    blocks = (vehicle, rotors, q0, zeta, filter3_rest(speed0), filter3_rest(h0), xi0)
    return join([*blocks, jnp.zeros(3, dtype)]), delta0


def vector_field(t, x, gains, config, wind_grid, delta0, phys=None, hold=None):
    """f(t, x): the closed loop as one vector field, for linearisation and ODE solvers.

    The reference is evaluated at t and the wind grid linearly interpolated there
    (unbatched).

    Args:
        t: the time [s], a scalar.
        x: the flat state (:func:`state_size`,); its dtype is the computation's.
        gains: scalar :class:`jaxquad.Gains`.
        config: the :class:`jaxquad.Config`.
        wind_grid: the wind (N+1, 3) [m/s] on the config's time grid (e.g.
            :func:`jaxquad.wind_grid`).
        delta0: law 2's Delta0 (2,), from :func:`initial_state`.
        phys: the plant's constants before ``mass_scale``/``drag_scale`` (default
            nominal).
        hold: the held actuator input (sampled control): the demand u (4,) with ideal
            actuators or the rotor commands T_c (4,) with rotors; None for continuous
            control.

    Returns:
        dx/dt, shaped like ``x``.

    Raises:
        ValueError: under ``control="sampled"`` without ``hold``.
    """
    nominal = config.physical(x.dtype)
    plant = config.plant_physical(phys, x.dtype)
    ref = reference(path_function(config), jnp.asarray(t, x.dtype))
    w = wind_at(jnp.asarray(t, x.dtype), wind_grid, config.dt)
    return field(x, ref, w, gains, nominal, plant, delta0, config, hold)[0]
