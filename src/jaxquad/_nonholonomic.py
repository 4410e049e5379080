"""The nonholonomic plant: the paper's control-oriented model, eqs. 22-26 (docs/model.md
§2a), with the planar velocity along the heading and linear drag. Unbatched.

State (9,) = (x, y, z, V, z_dot, theta, theta_dot, psi, psi_dot). With the along-heading
wind coupling (``air=False``) V is the ground speed V_r and the wind acts through the drag
along the heading; with the air-relative coupling (``air=True``) V is the airspeed V_a and
the vehicle drifts with the wind (the fixed-wing wind triangle). :func:`model` binds the
coupling once; :func:`jaxquad._dynamics.plant_model` chooses this module or the rigid body's.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp

from jaxquad._trig import atan, atan2, cos, sin
from jaxquad._vector import computed_once, unstack
from jaxquad._vehicle import Kinematics, Plant, attitude_trig

SIZE = 9


def kinematics(v, w, once=None, *, air: bool) -> Kinematics:
    """Read a state (9,); ``once``: see :func:`jaxquad._vector.computed_once`."""
    x, y, z, speed, z_dot, th, th_dot, psi, psi_dot = unstack(v)
    zero = jnp.zeros_like(th)
    trig = computed_once(attitude_trig(zero, th, psi), once)
    (_, _, sp), (_, _, cp) = trig
    vel = jnp.stack([speed * cp, speed * sp, z_dot])
    if air:
        vel = vel + jnp.stack([w[0], w[1], jnp.zeros_like(w[0])])
    return Kinematics(
        jnp.stack([x, y, z]), vel, jnp.stack([zero, th, psi]),
        jnp.stack([zero, th_dot, psi_dot]), speed, trig,
    )  # fmt: skip


def loop_velocity(kin: Kinematics, w, *, air: bool):
    """The planar velocity the loops act on: the ground velocity, or the air velocity
    V_a h with the air-relative coupling."""
    if not air:
        return kin.vel[:2]
    (_, _, s), (_, _, c) = kin.trig
    return kin.speed * jnp.stack([c, s])


def derivative(v, u, w, phys, trig=None, once=None, *, air: bool):
    """d/dt of the state under inputs u (4,) and wind w (3,) (eqs. 23, 25-26); ``trig``:
    the state's attitude trig if already computed."""
    u1, _, u3, u4 = unstack(u)
    m = phys.mass
    _, _, _, speed, z_dot, th, th_dot, psi, psi_dot = unstack(v)
    if trig is None:
        trig = attitude_trig(jnp.zeros_like(th), th, psi)
    (_, st, s), (_, ct, c) = trig
    if air:
        x_dot, y_dot = speed * c + w[0], speed * s + w[1]
        speed_dot = u1 * st / m - phys.drag_x * speed
    else:  # eq. 26 with drag on the air-relative speed along the heading
        x_dot, y_dot = speed * c, speed * s
        speed_dot = u1 * st / m - phys.drag_x * (speed - (w[0] * c + w[1] * s))
    z_ddot = -phys.gravity + u1 * ct / m - phys.drag_z * (z_dot - w[2])
    return jnp.stack(
        [x_dot, y_dot, z_dot, speed_dot, z_ddot, th_dot, u3 / phys.iy, psi_dot, u4 / phys.iz]
    )


def hover(p0, psi0):
    """At rest at p0 with heading psi0 (docs/model.md §4)."""
    z = jnp.zeros_like(psi0)
    return jnp.stack([p0[0], p0[1], p0[2], z, z, z, z, psi0, z])


def trim(p0, ref0, w0, phys, *, air: bool):
    """Flying the reference velocity (docs/model.md §12): (state, u1). The pitch trims
    against the drag, tan(theta0) = dx V_air / g, thrust m g / cos(theta0); with the
    air-relative coupling the heading is that of V_ref,xy(0) - w_xy(0)."""
    z = jnp.zeros_like(ref0.chi)
    v_xy = ref0.v[:2]
    if air:  # V_a h = V_ref,xy(0) - w_xy(0)
        a = v_xy - w0[:2]
        psi = atan2(a[1], a[0])
        speed = v_air = jnp.sqrt(a @ a)
    else:
        psi = ref0.chi
        speed = jnp.sqrt(v_xy @ v_xy)
        v_air = speed - (w0[0] * cos(psi) + w0[1] * sin(psi))
    theta0 = atan(phys.drag_x * v_air / phys.gravity)
    u1 = phys.mass * phys.gravity / cos(theta0)
    return jnp.stack([p0[0], p0[1], p0[2], speed, ref0.v[2], theta0, z, psi, z]), u1


def model(config) -> Plant:
    """The plant's functions with the Config's wind coupling bound."""
    air = config.wind_coupling == "air-relative"
    return Plant(
        SIZE,
        functools.partial(kinematics, air=air),
        functools.partial(loop_velocity, air=air),
        functools.partial(derivative, air=air),
        hover,
        functools.partial(trim, air=air),
        rolls=False,
    )
