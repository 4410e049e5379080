"""Flight control (paper section IV-C; docs/model.md §7). Unbatched.

Every law here is the controller's: ``phys`` is the nominal vehicle the controller knows
(the Config's constants), never the plant's (docs/model.md §15).

Roll (rigid-body plant only) is held at zero, or tracks the bank command of the side-slip
loop (a coordinated turn, docs/model.md §7), altitude by feedback linearisation, yaw by
a PD law on the filtered heading, and the forward speed through pitch by Immersion &
Invariance: x1 = V - V_d, x2 = theta, x3 = theta_dot, rho = m / u1 (m / (u1 cos phi)
with the side-slip loop, whose forward force is u1 sin(theta) cos(phi)), target
x1_ddot + kQ x1_dot + kV x1 = 0 (eq. 39 with V = kV xi1^2 / 2, Q = kQ) and the
off-manifold coordinate Z = x3 - pi(x1, x2) driven by Z_dot = -lambda Z (eq. 37).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxquad._guidance import wrap
from jaxquad._trig import atan
from jaxquad._vector import unstack


def altitude_thrust(z, z_dot, ref, cos_att, phys, config, zeta=None):
    """u1 = m (g + z_ref_ddot - kd_z (z_dot - z_ref_dot) - kp_z (z - z_ref) - k_i zeta)
    / (cphi ctheta), with cphi ctheta floored at ``cos_floor`` and u1 clipped to
    [min_g, max_g] m g (docs/model.md §7); ``zeta`` = integral of (z - z_ref), with
    k_i = ``altitude_ki`` (docs/model.md §16; None without the integral); ``cos_att`` =
    (cos phi, cos theta, cos psi)."""
    m, g = phys.mass, phys.gravity
    acc = g + ref.a[2] - config.kd_z * (z_dot - ref.v[2]) - config.kp_z * (z - ref.p[2])
    if zeta is not None:
        acc = acc - config.altitude_ki * zeta
    tilt = jnp.maximum(cos_att[0] * cos_att[1], config.cos_floor)
    return jnp.clip(m * acc / tilt, config.thrust_min_g * m * g, config.thrust_max_g * m * g)


def bank_command(speed, u, air_xy, trig, turn_rate, phys, config):
    """phi_c of the side-slip loop (docs/model.md §7), with h = (cos psi, sin psi) and
    l = (-sin psi, cos psi) (the left of the heading):

        v_lat = l . u,  v_lat,air = l . air_xy,
        a_lat = V r + k_ff dy v_lat,air - k_y v_lat,
        phi_c = clip(-atan(a_lat cos(theta) / g), -phi_max, phi_max)

    ``speed`` V = u . h; ``u`` (2,) the velocity the loops act on; ``air_xy`` (2,) the
    air velocity (v - w)_xy, whose side-slip the drag feed-forward cancels; ``turn_rate``
    r (psi_dot or chi_d_dot, ``lateral_rate``); ``trig``: the attitude's
    :func:`~jaxquad._dynamics.attitude_trig`. A left turn (r > 0) banks phi_c < 0."""
    (_, _, s), (_, ct, c) = trig
    v_lat = -s * u[0] + c * u[1]
    v_lat_air = -s * air_xy[0] + c * air_xy[1]
    a_lat = (
        speed * turn_rate
        + config.lateral_drag_ff * phys.drag_y * v_lat_air
        - config.lateral_gain * v_lat
    )
    phi_c = -atan(a_lat * ct / phys.gravity)
    return jnp.clip(phi_c, -config.bank_limit, config.bank_limit)


def roll_torque(att, rates, phys, config, phi_c=None):
    """u2 = -Ix (kp_phi (phi - phi_c) + kd_phi phi_dot) - theta_dot psi_dot (Iy - Iz);
    phi_c = 0 (roll held at zero) when ``phi_c`` is None."""
    p, q, r = unstack(rates)
    phi_err = att[0] if phi_c is None else att[0] - phi_c
    coupling = q * r * (phys.iy - phys.iz)
    return -phys.ix * (config.kp_phi * phi_err + config.kd_phi * p) - coupling


def yaw_torque(att, rates, heading, phys, config):
    """u4 = Iz (chi_d_ddot - kd_psi (psi_dot - chi_d_dot) - kp_psi wrap(psi - chi_d))
    - phi_dot theta_dot (Ix - Iy); ``heading`` = (chi_d, chi_d_dot, chi_d_ddot)."""
    chi_d, chi_d_dot, chi_d_ddot = unstack(heading)
    p, q, r = unstack(rates)
    pd = chi_d_ddot - config.kd_psi * (r - chi_d_dot) - config.kp_psi * wrap(att[2] - chi_d)
    return phys.iz * pd - p * q * (phys.ix - phys.iy)


def ii_pitch_torque(
    speed, att, rates, u1, speed_cmd, jerk, gains, phys, form: str, drag=False, disturbance=None
):
    """u3 of the I&I speed loop; ``speed_cmd`` = (V_d, V_d_dot, V_d_ddot), ``jerk`` = V_d_dddot.

    "derived" (default): the re-derived law, whose linearisation has the designed poles
    roots of (s + lambda)(s^2 + kQ s + kV):
        u3 = Iy [ -lambda rho kV x1 - (kV + lambda kQ) x2 - (kQ + lambda) x3
                  + rho (kV + lambda kQ) V_d_dot + rho (lambda + kQ) V_d_ddot + rho V_d_dddot ]
    "paper": the printed eq. 40 (x1 coefficient without lambda, no V_d_dddot term):
        u3 = Iy [ -rho kV x1 - (kV + lambda kQ) x2 - (kQ + lambda) x3
                  + rho (lambda kQ + kV) V_d_dot + lambda rho V_d_ddot ]
    Both less the coupling phi_dot psi_dot (Iz - Ix) (zero when roll is zero).

    ``drag=True`` (``ii_drag="nominal"``, "derived" form only): the law derived with the
    controller's nominal drag d = d_x in its model, x1_dot = x2 / rho - d V - V_d_dot,
    which removes the steady speed deficit V = V_d / (1 + d (1/lambda + kQ/kV)) of the
    drag-free design (docs/model.md §7). It adds to the bracket

        d [ x3 + (lambda + kQ - d) x2 + rho V (kV + (d - kQ)(d - lambda)) ]

    ``disturbance`` (``ii_drag="observer"``, "derived" form only): delta_hat, the estimate
    of an additive forward acceleration in x1_dot = x2 / rho + delta - V_d_dot
    (:mod:`jaxquad._observer`). Held constant, it enters as the pitch offset rho delta: in
    y = x2 + rho delta the model is the drag-free one, so the law is the derived one with
    x2 replaced by y in its x2 term, adding to the bracket

        -(kV + lambda kQ) rho delta_hat
    """
    lam, kv, kq = gains.lam, gains.k_v, gains.k_q
    rho = phys.mass / u1
    vd, vd_dot, vd_ddot = unstack(speed_cmd)
    p, q, r = unstack(rates)
    x1, x2, x3 = speed - vd, att[1], q
    common = -(kv + lam * kq) * x2 - (kq + lam) * x3 + rho * (kv + lam * kq) * vd_dot
    if form == "derived":
        body = common - lam * rho * kv * x1 + rho * (lam + kq) * vd_ddot + rho * jerk
        if drag:
            d = phys.drag_x
            body = body + d * (x3 + (lam + kq - d) * x2 + rho * speed * (kv + (d - kq) * (d - lam)))
        if disturbance is not None:
            body = body - (kv + lam * kq) * rho * disturbance
    else:
        body = common - rho * kv * x1 + lam * rho * vd_ddot
    return phys.iy * body - p * r * (phys.iz - phys.ix)
