"""The closed loop as ONE pure vector field (spec section 1). Unbatched.

State x (flat): vehicle (9 nonholonomic / 12 rigid-body) | q (2, law-2 integral of eps)
| speed filter (3) | heading filter (3) | cost accumulators (3).

:func:`field` is the loop at one instant given the reference sample and wind there;
:func:`vector_field` is f(t, x) with the reference and wind evaluated at t, for
linearisation and reference ODE solvers. The RK4 rollout calls :func:`field` with the
reference and wind precomputed on its grid; both are the same function.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad._control import altitude_thrust, ii_pitch_torque, roll_torque, yaw_torque
from jaxquad._cost import cost_integrands
from jaxquad._dynamics import initial_vehicle, kinematics, vehicle_derivative, vehicle_size
from jaxquad._filters import filter3, filter3_rest
from jaxquad._guidance import commanded_velocity, law2_delta0, speed_and_heading_input
from jaxquad._paths import path_function, reference
from jaxquad._wind import wind_at


class Blocks(NamedTuple):
    """Views of the flat state: vehicle, q (2,), speed filter (3,), heading filter (3,),
    cost accumulators (3,)."""

    vehicle: jax.Array
    q: jax.Array
    speed: jax.Array
    heading: jax.Array
    cost: jax.Array


def state_size(config) -> int:
    return vehicle_size(config) + 11


def split(x, config) -> Blocks:
    n = vehicle_size(config)
    return Blocks(x[:n], x[n : n + 2], x[n + 2 : n + 5], x[n + 5 : n + 8], x[n + 8 : n + 11])


class Signals(NamedTuple):
    """Loop signals at one instant (for time series): V_c (2,), ||V_c||, thrust and
    torques u (4,)."""

    v_c: jax.Array
    speed_cmd: jax.Array
    u: jax.Array


def field(x, ref, w, gains, phys, delta0, config):
    """dx/dt and the loop signals at one instant.

    ``ref``: RefSample at t; ``w``: wind (3,) at t; ``delta0``: law 2's Delta(t0) (2,).
    """
    b = split(x, config)
    kin = kinematics(b.vehicle, w, config)
    eps = kin.p[:2] - ref.p[:2]
    v_c = commanded_velocity(eps, b.q, ref, gains, delta0, config.law, config.law2_a_form)
    speed_in, heading_in = speed_and_heading_input(v_c, b.heading[0], config.v_min)
    speed_dot, jerk = filter3(b.speed, speed_in, config.filter_bandwidth)
    heading_dot, _ = filter3(b.heading, heading_in, config.filter_bandwidth)

    z_dot = kin.vel[2]
    u1 = altitude_thrust(kin.p[2], z_dot, ref, kin.att, phys, config)
    u2 = roll_torque(kin.att, kin.rates, phys, config) if config.plant == "rigid-body" else 0 * u1
    u3 = ii_pitch_torque(
        kin.speed, kin.att, kin.rates, u1, b.speed, jerk, gains, phys, config.ii_form
    )
    u4 = yaw_torque(kin.att, kin.rates, b.heading, phys, config)
    u = jnp.stack([u1, u2, u3, u4])

    dx = jnp.concatenate(
        [
            vehicle_derivative(b.vehicle, u, w, phys, config),
            eps if config.law == 2 else jnp.zeros_like(eps),
            speed_dot,
            heading_dot,
            cost_integrands(kin.p, kin.att[2], ref),
        ]
    )
    return dx, Signals(v_c, speed_in, u)


def initial_state(ref0, w0, gains, config, dtype):
    """x(0) and Delta0 (spec section 4): hover at p_ref(0) + offset, heading chi_ref(0),
    integrators zero, each filter at rest at its input's initial value."""
    p0 = ref0.p + jnp.asarray(config.initial_offset, dtype)
    psi0 = ref0.chi
    vehicle = initial_vehicle(p0, psi0, config)
    kin = kinematics(vehicle, w0, config)
    eps0 = kin.p[:2] - ref0.p[:2]
    zeros2 = jnp.zeros(2, dtype)
    delta0 = (
        law2_delta0(eps0, kin.vel[:2], ref0, gains, config.law2_start)
        if config.law == 2
        else zeros2
    )
    v_c0 = commanded_velocity(eps0, zeros2, ref0, gains, delta0, config.law)
    speed0, _ = speed_and_heading_input(v_c0, psi0, config.v_min)
    x0 = jnp.concatenate(
        [vehicle, zeros2, filter3_rest(speed0), filter3_rest(psi0), jnp.zeros(3, dtype)]
    )
    return x0, delta0


def vector_field(t, x, gains, config, wind_grid, delta0, phys=None):
    """f(t, x): the loop with the reference at t and the wind grid linearly interpolated
    at t (``wind_grid``: (N+1, 3) on the config's time grid). Returns dx/dt."""
    phys = config.physical(x.dtype) if phys is None else phys
    ref = reference(path_function(config), jnp.asarray(t, x.dtype))
    w = wind_at(jnp.asarray(t, x.dtype), wind_grid, config.dt)
    return field(x, ref, w, gains, phys, delta0, config)[0]
