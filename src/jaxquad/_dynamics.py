"""Vehicle dynamics: the two plants of docs/model.md §2, and their start (§4, §12).
Unbatched.

* nonholonomic (default): the paper's control-oriented model, eqs. 22-26, with the
  planar velocity along the heading and linear drag; state (9,) =
  (x, y, z, V, z_dot, theta, theta_dot, psi, psi_dot). With
  ``wind_coupling="along-heading"`` V is the ground speed V_r and the wind acts through
  the drag along the heading; with ``"air-relative"`` V is the airspeed V_a and the
  vehicle drifts with the wind (fixed-wing wind triangle).
* rigid-body: the 6-DOF model, eqs. 20-21 (no rotor gyroscopic term), with
  a_aero = -R D R^T (v - w); state (12,) = (p, v, (phi, theta, psi), their rates). The
  loops act on u = v_xy, or on the air velocity u = (v - w)_xy with
  ``wind_coupling="air-relative"`` (docs/model.md §2b); the forward speed is V = u . h.

``u = (u1, u2, u3, u4)``: thrust [N] and torques [N m]; ``w``: wind (3,) [m/s].
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad._trig import atan, atan2, cos, sin, sincos
from jaxquad._vector import computed_once, split, unstack


class Kinematics(NamedTuple):
    """What guidance, control and the cost read from a vehicle state (all unbatched).

    p (3,) [m]; vel (3,) inertial velocity [m/s]; att (3,) = (phi, theta, psi);
    rates (3,) Euler-angle rates [rad/s]; speed: the controller's forward speed [m/s];
    trig: (sin, cos) of att, each a tuple (phi, theta, psi) of scalars, computed once per
    state for everything that reads the attitude (docs/model.md §10).
    """

    p: jax.Array
    vel: jax.Array
    att: jax.Array
    rates: jax.Array
    speed: jax.Array
    trig: tuple


def vehicle_size(config) -> int:
    return 9 if config.plant == "nonholonomic" else 12


def _rigid_blocks(v) -> tuple:
    """The rigid body's state (12,) as (p, v, (phi, theta, psi), their rates), 3 each."""
    return split(v, (3, 3, 3, 3))


def attitude_trig(phi, th, psi) -> tuple:
    """((sin phi, sin theta, sin psi), (cos phi, cos theta, cos psi))."""
    sc = [sincos(a) for a in (phi, th, psi)]
    return tuple(a for a, _ in sc), tuple(b for _, b in sc)


def kinematics(v, w, config, once=None) -> Kinematics:
    """Read a vehicle state (9,) or (12,); ``once``: the run-time one of
    :func:`jaxquad._vector.computed_once` (the attitude's trig is then computed once for
    all its readers), or None."""
    if config.plant == "nonholonomic":
        x, y, z, speed, z_dot, th, th_dot, psi, psi_dot = unstack(v)
        zero = jnp.zeros_like(th)
        trig = computed_once(attitude_trig(zero, th, psi), once)
        (_, _, sp), (_, _, cp) = trig
        vel = jnp.stack([speed * cp, speed * sp, z_dot])
        if config.wind_coupling == "air-relative":
            vel = vel + jnp.stack([w[0], w[1], jnp.zeros_like(w[0])])
        return Kinematics(
            jnp.stack([x, y, z]), vel, jnp.stack([zero, th, psi]),
            jnp.stack([zero, th_dot, psi_dot]), speed, trig,
        )  # fmt: skip
    p, vel, att, rates = _rigid_blocks(v)
    trig = computed_once(attitude_trig(*unstack(att)), once)
    (_, _, sp), (_, _, cp) = trig
    u = _rigid_loop_velocity(vel, w, config)
    return Kinematics(p, vel, att, rates, u[0] * cp + u[1] * sp, trig)


def air_velocity_xy(vel, w):
    """(v - w)_xy (2,): the planar air velocity of an inertial velocity ``vel``."""
    return jnp.stack([vel[0] - w[0], vel[1] - w[1]])


def _rigid_loop_velocity(vel, w, config):
    """u (2,): the rigid body's ground velocity v_xy, or (v - w)_xy with the air-relative
    coupling (docs/model.md §2b)."""
    if config.wind_coupling == "air-relative":
        return air_velocity_xy(vel, w)
    return vel[:2]


def initial_vehicle(p0, psi0, config):
    """Hover at p0 with heading psi0, zero velocity, angles and rates (docs/model.md §4)."""
    z = jnp.zeros_like(psi0)
    if config.plant == "nonholonomic":
        return jnp.stack([p0[0], p0[1], p0[2], z, z, z, z, psi0, z])
    return jnp.concatenate([p0, jnp.zeros(5, p0.dtype), jnp.stack([psi0, z, z, z])])


def loop_velocity(kin: Kinematics, w, config):
    """The planar velocity the speed and heading loops act on (2,): under the
    air-relative coupling the air velocity (V_a h on the nonholonomic plant, (v - w)_xy
    on the rigid body), the ground velocity otherwise (docs/model.md §2b)."""
    if config.wind_coupling != "air-relative":
        return kin.vel[:2]
    if config.plant == "rigid-body":
        return _rigid_loop_velocity(kin.vel, w, config)
    (_, _, s), (_, _, c) = kin.trig
    return kin.speed * jnp.stack([c, s])


def start_vehicle(p0, ref0, w0, plant, config):
    """The vehicle at t = 0 and the thrust that holds it: (state, u1_0).

    "hover" (docs/model.md §4): at rest at p0, heading chi_ref(0), thrust m g.
    "trim" (docs/model.md §12): flying the reference velocity, pitch trimmed against
    the drag, tan(theta0) = dx V_air / g, thrust m g / cos(theta0); the plant's constants.
    The rigid body with a side-slip loop: :func:`_trim_rigid_lateral`.
    """
    if config.start == "hover":
        return initial_vehicle(p0, ref0.chi, config), plant.mass * plant.gravity
    if config.plant == "rigid-body" and config.lateral != "none":
        return _trim_rigid_lateral(p0, ref0, w0, plant, config)
    z = jnp.zeros_like(ref0.chi)
    v_xy = ref0.v[:2]
    if config.plant == "rigid-body":
        psi = ref0.chi
        v_air = (ref0.v[0] - w0[0]) * cos(psi) + (ref0.v[1] - w0[1]) * sin(psi)
    elif config.wind_coupling == "air-relative":  # V_a h = V_ref,xy(0) - w_xy(0)
        air = v_xy - w0[:2]
        psi = atan2(air[1], air[0])
        speed = v_air = jnp.sqrt(air @ air)
    else:
        psi = ref0.chi
        speed = jnp.sqrt(v_xy @ v_xy)
        v_air = speed - (w0[0] * cos(psi) + w0[1] * sin(psi))
    theta0 = atan(plant.drag_x * v_air / plant.gravity)
    u1 = plant.mass * plant.gravity / cos(theta0)
    if config.plant == "rigid-body":
        state = jnp.concatenate([p0, ref0.v, jnp.stack([z, theta0, psi, z, z, z])])
    else:
        state = jnp.stack([p0[0], p0[1], p0[2], speed, ref0.v[2], theta0, z, psi, z])
    return state, u1


def _trim_rigid_lateral(p0, ref0, w0, plant, config):
    """Trim of the rigid body with the side-slip loop (docs/model.md §12): ground velocity
    V_ref(0); heading chi_ref(0) ("ground") or that of V_ref,xy(0) - w_xy(0) ("air",
    crabbed: no air side-slip); with the air velocity's heading-frame components a_f, a_l,
    tan(theta0) = dx a_f / g, tan(phi0) = -dy cos(theta0) a_l / g (rolled into the cross
    wind) and u1 = m g / (cos theta0 cos phi0). Rates zero."""
    z = jnp.zeros_like(ref0.chi)
    air = ref0.v[:2] - w0[:2]
    psi = atan2(air[1], air[0]) if config.lateral == "air" else ref0.chi
    c, s = cos(psi), sin(psi)
    a_f, a_l = air[0] * c + air[1] * s, -air[0] * s + air[1] * c
    theta0 = atan(plant.drag_x * a_f / plant.gravity)
    phi0 = atan(-plant.drag_y * cos(theta0) * a_l / plant.gravity)
    u1 = plant.mass * plant.gravity / (cos(theta0) * cos(phi0))
    state = jnp.concatenate([p0, ref0.v, jnp.stack([phi0, theta0, psi, z, z, z])])
    return state, u1


def trim_residual(p0, ref0, w0, plant, config):
    """The acceleration [m/s^2] of the trimmed rigid body (3,), in the heading frame
    (forward, left, up): what the trim leaves unbalanced (docs/model.md §12). The trim
    balances the drag as if it acted per heading-frame axis; the body-axis drag
    R D R^T with dx != dz does not, so a pitched (or rolled) trim keeps a residual."""
    state, u1 = start_vehicle(p0, ref0, w0, plant, config)
    acc = vehicle_derivative(state, jnp.stack([u1, 0 * u1, 0 * u1, 0 * u1]), w0, plant, config)
    c, s = cos(state[8]), sin(state[8])
    a = acc[3:6]
    return jnp.stack([a[0] * c + a[1] * s, -a[0] * s + a[1] * c, a[2]])


def _rotation_rows(trig):
    """The entries of R = Rz(psi) Ry(theta) Rx(phi) (ZYX Euler) as rows of scalars, from
    the attitude's :func:`attitude_trig`."""
    (sf, st, sp), (cf, ct, cp) = trig
    return (
        (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
        (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
        (-st, ct * sf, ct * cf),
    )


def rotation(att):
    """Body-to-inertial rotation R = Rz(psi) Ry(theta) Rx(phi) (ZYX Euler), (3, 3)."""
    return jnp.array(_rotation_rows(attitude_trig(*unstack(att))))


def vehicle_derivative(v, u, w, phys, config, trig=None, once=None):
    """d/dt of the vehicle state under inputs u (4,) and wind w (3,); ``phys`` is the
    plant's constants (docs/model.md §15); ``trig``: :func:`attitude_trig` of the state's
    attitude, if already computed (the closed loop passes its :class:`Kinematics`');
    ``once``: the run-time one of :func:`jaxquad._vector.computed_once` (the rigid body's
    body-frame drag is then computed once, not per derivative component), or None."""
    u1, u2, u3, u4 = unstack(u)
    m = phys.mass
    if config.plant == "nonholonomic":
        _, _, _, speed, z_dot, th, th_dot, psi, psi_dot = unstack(v)
        if trig is None:
            trig = attitude_trig(jnp.zeros_like(th), th, psi)
        (_, st, s), (_, ct, c) = trig
        if config.wind_coupling == "air-relative":
            x_dot, y_dot = speed * c + w[0], speed * s + w[1]
            speed_dot = u1 * st / m - phys.drag_x * speed
        else:  # eq. 26 with drag on the air-relative speed along the heading
            x_dot, y_dot = speed * c, speed * s
            speed_dot = u1 * st / m - phys.drag_x * (speed - (w[0] * c + w[1] * s))
        z_ddot = -phys.gravity + u1 * ct / m - phys.drag_z * (z_dot - w[2])
        return jnp.stack(
            [x_dot, y_dot, z_dot, speed_dot, z_ddot, th_dot, u3 / phys.iy, psi_dot, u4 / phys.iz]
        )  # eqs. 23, 25-26
    _, vel, att, rates = _rigid_blocks(v)
    r = _rotation_rows(attitude_trig(*unstack(att)) if trig is None else trig)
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
