"""The rigid-body plant: the 6-DOF model, eqs. 20-21 without the rotor gyroscopic term,
with a_aero = -R D R^T (v - w) (docs/model.md §2b). Unbatched.

State (12,) = (p, v, (phi, theta, psi), their rates). The loops act on u = v_xy, or on the
air velocity u = (v - w)_xy with the air-relative coupling (``air=True``); the forward
speed is V = u . h. The trim (docs/model.md §12) depends on the side-slip loop: roll at
zero, or rolled into the cross wind with the heading of the ground (``"ground"``) or of
the air velocity (``"air"``, crabbed). :func:`model` binds both once;
:func:`jaxquad._dynamics.plant_model` chooses this module or the nonholonomic one.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp

from jaxquad._trig import atan, atan2, cos, sin
from jaxquad._vector import computed_once, split, unstack
from jaxquad._vehicle import Kinematics, Plant, air_velocity_xy, attitude_trig

SIZE = 12


def blocks(v) -> tuple:
    """The state (12,) as (p, v, (phi, theta, psi), their rates), 3 each."""
    return split(v, (3, 3, 3, 3))


def loop_velocity(kin: Kinematics, w, *, air: bool):
    """u (2,): the ground velocity v_xy, or (v - w)_xy with the air-relative coupling."""
    return air_velocity_xy(kin.vel, w) if air else kin.vel[:2]


def kinematics(v, w, once=None, *, air: bool) -> Kinematics:
    """Read a state (12,); ``once``: see :func:`jaxquad._vector.computed_once`."""
    p, vel, att, rates = blocks(v)
    trig = computed_once(attitude_trig(*unstack(att)), once)
    (_, _, sp), (_, _, cp) = trig
    u = air_velocity_xy(vel, w) if air else vel[:2]
    return Kinematics(p, vel, att, rates, u[0] * cp + u[1] * sp, trig)


def rotation_rows(trig):
    """The entries of R = Rz(psi) Ry(theta) Rx(phi) (ZYX Euler) as rows of scalars, from
    the attitude's :func:`~jaxquad._vehicle.attitude_trig`."""
    (sf, st, sp), (cf, ct, cp) = trig
    return (
        (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
        (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
        (-st, ct * sf, ct * cf),
    )


def rotation(att):
    """Body-to-inertial rotation R = Rz(psi) Ry(theta) Rx(phi) (ZYX Euler), (3, 3)."""
    return jnp.array(rotation_rows(attitude_trig(*unstack(att))))


def derivative(v, u, w, phys, trig=None, once=None):
    """d/dt of the state under inputs u (4,) and wind w (3,) (eqs. 20-21); ``trig``: the
    state's attitude trig if already computed; ``once``: the body-frame drag is then
    computed once, not per derivative component (:func:`jaxquad._vector.computed_once`)."""
    u1, u2, u3, u4 = unstack(u)
    m = phys.mass
    _, vel, att, rates = blocks(v)
    r = rotation_rows(attitude_trig(*unstack(att)) if trig is None else trig)
    rel = unstack(vel - w)
    # a_aero = -R D R^T (v - w), its products written out (a 3x3 dot is a separate kernel
    # per call on XLA:CPU; these fuse with the rest of the step)
    body = [(r[0][i] * rel[0] + r[1][i] * rel[1]) + r[2][i] * rel[2] for i in range(3)]
    db = computed_once([phys.drag_x * body[0], phys.drag_y * body[1], phys.drag_z * body[2]], once)
    a_aero = [-((r[j][0] * db[0] + r[j][1] * db[1]) + r[j][2] * db[2]) for j in range(3)]
    thrust = [u1 * r[j][2] / m + a_aero[j] for j in range(3)]
    acc = jnp.stack([thrust[0], thrust[1], thrust[2] - phys.gravity])  # eq. 20
    phi_d, th_d, psi_d = unstack(rates)
    ix, iy, iz = phys.ix, phys.iy, phys.iz
    ang = jnp.stack(
        [
            th_d * psi_d * (iy - iz) / ix + u2 / ix,
            phi_d * psi_d * (iz - ix) / iy + u3 / iy,
            phi_d * th_d * (ix - iy) / iz + u4 / iz,
        ]
    )  # eq. 21 with J_r Omega_r = 0
    return jnp.concatenate([vel, acc, rates, ang])


def hover(p0, psi0):
    """At rest at p0 with heading psi0, level (docs/model.md §4)."""
    z = jnp.zeros_like(psi0)
    return jnp.concatenate([p0, jnp.zeros(5, p0.dtype), jnp.stack([psi0, z, z, z])])


def trim(p0, ref0, w0, phys, *, lateral: str):
    """Flying the reference velocity (docs/model.md §12): (state, u1).

    Roll at zero (``lateral="none"``): heading chi_ref(0), tan(theta0) = dx V_air / g with
    V_air the forward component of v - w, u1 = m g / cos(theta0). With the side-slip loop:
    heading chi_ref(0) ("ground") or that of V_ref,xy(0) - w_xy(0) ("air", crabbed: no air
    side-slip); with the air velocity's heading-frame components a_f, a_l, tan(theta0) =
    dx a_f / g, tan(phi0) = -dy cos(theta0) a_l / g (rolled into the cross wind) and
    u1 = m g / (cos theta0 cos phi0). Rates zero."""
    z = jnp.zeros_like(ref0.chi)
    if lateral == "none":
        psi = ref0.chi
        v_air = (ref0.v[0] - w0[0]) * cos(psi) + (ref0.v[1] - w0[1]) * sin(psi)
        theta0 = atan(phys.drag_x * v_air / phys.gravity)
        u1 = phys.mass * phys.gravity / cos(theta0)
        return jnp.concatenate([p0, ref0.v, jnp.stack([z, theta0, psi, z, z, z])]), u1
    a = ref0.v[:2] - w0[:2]
    psi = atan2(a[1], a[0]) if lateral == "air" else ref0.chi
    c, s = cos(psi), sin(psi)
    a_f, a_l = a[0] * c + a[1] * s, -a[0] * s + a[1] * c
    theta0 = atan(phys.drag_x * a_f / phys.gravity)
    phi0 = atan(-phys.drag_y * cos(theta0) * a_l / phys.gravity)
    u1 = phys.mass * phys.gravity / (cos(theta0) * cos(phi0))
    return jnp.concatenate([p0, ref0.v, jnp.stack([phi0, theta0, psi, z, z, z])]), u1


def model(config) -> Plant:
    """The plant's functions with the Config's wind coupling and side-slip loop bound."""
    air = config.wind_coupling == "air-relative"
    return Plant(
        SIZE,
        functools.partial(kinematics, air=air),
        functools.partial(loop_velocity, air=air),
        derivative,
        hover,
        functools.partial(trim, lateral=config.lateral),
        rolls=True,
    )
