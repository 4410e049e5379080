"""The NumPy peer: jaxquad's default closed loop (see :mod:`benchmarks.peers._common`) as
one NumPy vector field, integrated by RK4 vectorised over the batch with a Python loop over
the steps.

:func:`vector_field` works on one state ``(20,)`` (the SciPy peer integrates it) and on a
batch ``(20, B)``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.peers import _common as c

__all__ = ["healthy", "numpy_evaluate", "vector_field", "wrap"]

_WF1, _WF2, _WF3 = 3.0 * c.OMEGA_F, 3.0 * c.OMEGA_F**2, c.OMEGA_F**3
_U1_MIN, _U1_MAX = c.THRUST_MIN_G * c.MASS * c.GRAV, c.THRUST_MAX_G * c.MASS * c.GRAV


def wrap(a):
    """The model's wrap to [-pi, pi], atan2(sin a, cos a) (docs/model.md §5; the core
    computes the same function as a - 2 pi round(a / 2 pi))."""
    return np.arctan2(np.sin(a), np.cos(a))


def _velocity_command(ex, ey, q1, q2, vxr, vyr, gains, law):
    """V_c (docs/model.md §5): law 1 = paper eq. 8, law 2 = paper eqs. 15-19 (Delta0 = 0)."""
    lambda_v, alpha_v, mu_v = gains[:3]
    chid, chidd = c.HELIX_W, 0.0
    if law == 1:  # V_c = V_ref - (lambda_v I + S) eps
        return vxr - (lambda_v * ex + chid * ey), vyr - (-chid * ex + lambda_v * ey)
    # V_c = V_ref - M eps - A q, M = mu_v I + 2 S, A = alpha_v I + mu_v S + S^2 + S_dot
    a11, a12 = alpha_v - chid**2, mu_v * chid + chidd
    vcx = vxr - (mu_v * ex + 2.0 * chid * ey) - (a11 * q1 + a12 * q2)
    vcy = vyr - (-2.0 * chid * ex + mu_v * ey) - (-a12 * q1 + a11 * q2)
    return vcx, vcy


def vector_field(t, state, wind, gains, law=1):
    """The closed-loop vector field f(t, state) (docs/model.md §2a, §5-8).

    Args:
        t: time [s] (a float).
        state: shape ``(20,)`` or ``(20, B)``, in the peers' state order.
        wind: shape ``(3,)`` or ``(3, B)``, w(t) in the inertial frame [m/s].
        gains: six numbers in ``GAIN_ORDER``.
        law: 1 (paper eq. 8) or 2 (paper eqs. 15-19, Delta0 = 0).

    Returns:
        d state / dt with the shape of ``state``.
    """
    x, y, z, vr, zd, th, thd, psi, psid, q1, q2, s, sd, sdd, h, hd, hdd = state[:17]
    wx, wy, wz = wind
    lam, k_v, k_q = gains[3:]
    (xr, yr, zr), (vxr, vyr, vzr) = c.helix(t)
    ex, ey, ez = x - xr, y - yr, z - zr
    vcx, vcy = _velocity_command(ex, ey, q1, q2, vxr, vyr, gains, law)
    n2 = vcx * vcx + vcy * vcy
    sigma = n2 / (n2 + c.V_MIN**2)
    h_in = h + sigma * wrap(np.arctan2(vcy, vcx) - h)  # heading held below v_min
    # command filters (docs/model.md §6): omega_f^3 / (s + omega_f)^3
    sddd = _WF3 * (np.sqrt(n2) - s) - _WF2 * sd - _WF1 * sdd
    hddd = _WF3 * (h_in - h) - _WF2 * hd - _WF1 * hdd
    # flight control (docs/model.md §7): altitude by feedback linearisation (z_ref_ddot = 0)
    u1 = c.MASS * (c.GRAV - c.KD_Z * (zd - vzr) - c.KP_Z * ez) / np.maximum(np.cos(th), c.COS_FLOOR)
    u1 = np.clip(u1, _U1_MIN, _U1_MAX)
    rho = c.MASS / u1
    # pitch: I&I in the derived form; x1 = V_r - V_d, x2, x3 = theta, its rate
    u3 = c.IY * (
        -lam * rho * k_v * (vr - s)
        - (k_v + lam * k_q) * th
        - (k_q + lam) * thd
        + rho * (k_v + lam * k_q) * sd
        + rho * (lam + k_q) * sdd
        + rho * sddd
    )
    u4 = c.IZ * (hdd - c.KD_PSI * (psid - hd) - c.KP_PSI * wrap(psi - h))  # yaw tracks chi_d = h
    # nonholonomic plant with drag (paper eqs. 22-26), along-heading wind
    cp, sp = np.cos(psi), np.sin(psi)
    vr_dot = u1 * np.sin(th) / c.MASS - c.DRAG_X * (vr - (wx * cp + wy * sp))
    zdd = -c.GRAV + u1 * np.cos(th) / c.MASS - c.DRAG_Z * (zd - wz)
    # cost integrands (paper eq. 42 and its planar and heading companions)
    e_planar = ex * ex + ey * ey
    e_head = wrap(psi - c.HELIX_W * t)
    return np.stack(
        [
            vr * cp, vr * sp, zd, vr_dot, zdd, thd, u3 / c.IY, psid, u4 / c.IZ,
            ex, ey,  # q_dot = eps (used by law 2 only)
            sd, sdd, sddd, hd, hdd, hddd,
            e_planar + ez * ez, e_planar, e_head * e_head,
        ]
    )  # fmt: skip


def healthy(state, t):
    """The divergence test of docs/model.md §8 on a (20, ...) state at time t."""
    (xr, yr, zr), _ = c.helix(t)
    err2 = (state[0] - xr) ** 2 + (state[1] - yr) ** 2 + (state[2] - zr) ** 2
    finite = np.all(np.isfinite(state), axis=0)
    return finite & (err2 <= c.MAX_POS_ERR**2) & (np.abs(state[5]) <= c.MAX_THETA)


def numpy_evaluate(gains, wind_grid, *, law=1, dt=0.005, duration=30.0) -> dict:
    """RK4 rollout of a batch of flights, vectorised over the batch with NumPy.

    Args:
        gains: ``(6,)`` in ``GAIN_ORDER`` (a ``jaxquad.Gains`` also works).
        wind_grid: ``(B, N + 1, 3)`` wind at t_k = k dt, N = duration / dt
            (a single ``(N + 1, 3)`` grid is taken as B = 1).
        law: 1 or 2. dt, duration: step and horizon [s].

    Returns:
        ``{"ise", "ise_planar", "ise_heading"}`` each ``(B,)`` float64 and
        ``"diverged"`` ``(B,)`` bool.
    """
    gains, wind, n = c.check_args(gains, wind_grid, law, dt, duration)
    wind = np.ascontiguousarray(np.transpose(wind, (1, 2, 0)))  # (N + 1, 3, B)
    state = c.initial_state(wind.shape[2])
    alive = np.ones(wind.shape[2], dtype=bool)
    half = 0.5 * dt
    with np.errstate(all="ignore"):
        for k in range(n):
            t = k * dt
            w0, w1 = wind[k], wind[k + 1]
            wm = 0.5 * (w0 + w1)
            k1 = vector_field(t, state, w0, gains, law)
            k2 = vector_field(t + half, state + half * k1, wm, gains, law)
            k3 = vector_field(t + half, state + half * k2, wm, gains, law)
            k4 = vector_field(t + dt, state + dt * k3, w1, gains, law)
            new = state + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            alive &= healthy(new, (k + 1) * dt)
            state = np.where(alive, new, state)
    return c.results(state[17:20], ~alive, duration)
