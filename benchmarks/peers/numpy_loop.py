"""The NumPy peer and the SciPy peer: the default loop (see :mod:`benchmarks.peers`) as one
NumPy vector field, integrated by RK4 vectorised over the batch (a Python loop over the
steps, the way a NumPy user writes it), or for one flight by ``scipy.integrate.solve_ivp``.
"""

from __future__ import annotations

import numpy as np

from benchmarks import peers as c

_WF1, _WF2, _WF3 = 3.0 * c.OMEGA_F, 3.0 * c.OMEGA_F**2, c.OMEGA_F**3
_U1_MIN, _U1_MAX = c.THRUST_MIN_G * c.MASS * c.GRAV, c.THRUST_MAX_G * c.MASS * c.GRAV


def wrap(a):
    """a wrapped to [-pi, pi] (the core computes a - 2 pi round(a / 2 pi))."""
    return np.arctan2(np.sin(a), np.cos(a))


def vector_field(t, state, wind, gains, law=1):
    """d state / dt at time t for a state (20,) or (20, B) and a wind (3,) or (3, B)."""
    x, y, z, vr, zd, th, thd, psi, psid, q1, q2, s, sd, sdd, h, hd, hdd = state[:17]
    lambda_v, alpha_v, mu_v, lam, k_v, k_q = gains
    (xr, yr, zr), (vxr, vyr, vzr) = c.helix(t)
    ex, ey, ez = x - xr, y - yr, z - zr
    chid = c.HELIX_W  # chi_ref_ddot = 0 on the helix
    if law == 1:  # V_c = V_ref - (lambda_v I + S) eps
        vcx, vcy = vxr - (lambda_v * ex + chid * ey), vyr - (-chid * ex + lambda_v * ey)
    else:  # V_c = V_ref - M eps - A q, M = mu_v I + 2 S, A = alpha_v I + mu_v S + S^2
        a11, a12 = alpha_v - chid**2, mu_v * chid
        vcx = vxr - (mu_v * ex + 2.0 * chid * ey) - (a11 * q1 + a12 * q2)
        vcy = vyr - (-2.0 * chid * ex + mu_v * ey) - (-a12 * q1 + a11 * q2)
    n2 = vcx * vcx + vcy * vcy
    h_in = h + n2 / (n2 + c.V_MIN**2) * wrap(np.arctan2(vcy, vcx) - h)  # gated heading
    sddd = _WF3 * (np.sqrt(n2) - s) - _WF2 * sd - _WF1 * sdd  # filters omega_f^3/(s+omega_f)^3
    hddd = _WF3 * (h_in - h) - _WF2 * hd - _WF1 * hdd
    u1 = c.MASS * (c.GRAV - c.KD_Z * (zd - vzr) - c.KP_Z * ez) / np.maximum(np.cos(th), c.COS_FLOOR)
    u1 = np.clip(u1, _U1_MIN, _U1_MAX)
    rho = c.MASS / u1
    u3 = c.IY * (-lam * rho * k_v * (vr - s) - (k_v + lam * k_q) * th - (k_q + lam) * thd
                 + rho * (k_v + lam * k_q) * sd + rho * (lam + k_q) * sdd + rho * sddd)  # fmt: skip
    u4 = c.IZ * (hdd - c.KD_PSI * (psid - hd) - c.KP_PSI * wrap(psi - h))
    cp, sp = np.cos(psi), np.sin(psi)
    vr_dot = u1 * np.sin(th) / c.MASS - c.DRAG_X * (vr - (wind[0] * cp + wind[1] * sp))
    zdd = -c.GRAV + u1 * np.cos(th) / c.MASS - c.DRAG_Z * (zd - wind[2])
    planar, e_head = ex * ex + ey * ey, wrap(psi - c.HELIX_W * t)
    return np.stack([vr * cp, vr * sp, zd, vr_dot, zdd, thd, u3 / c.IY, psid, u4 / c.IZ,
                     ex, ey, sd, sdd, sddd, hd, hdd, hddd, planar + ez * ez, planar,
                     e_head * e_head])  # fmt: skip


def healthy(state, t):
    """The divergence test on a (20, ...) state at time t."""
    (xr, yr, zr), _ = c.helix(t)
    err2 = (state[0] - xr) ** 2 + (state[1] - yr) ** 2 + (state[2] - zr) ** 2
    finite = np.all(np.isfinite(state), axis=0)
    return finite & (err2 <= c.MAX_POS_ERR**2) & (np.abs(state[5]) <= c.MAX_THETA)


def evaluate(gains, wind_grid, *, law=1, dt=0.005, duration=30.0) -> dict:
    """RK4 rollout of a batch; ``wind_grid``: (B, N + 1, 3) wind at t_k = k dt."""
    gains, n = c.check_args(gains, law, dt, duration)
    wind = np.ascontiguousarray(np.transpose(np.asarray(wind_grid, np.float64), (1, 2, 0)))
    if wind.shape[:2] != (n + 1, 3):
        raise ValueError(f"wind_grid: expected (B, {n + 1}, 3), got {np.shape(wind_grid)}")
    state = np.repeat(c.initial_state()[:, None], wind.shape[2], axis=1)
    alive, half = np.ones(wind.shape[2], dtype=bool), 0.5 * dt
    with np.errstate(all="ignore"):
        for k in range(n):
            t, w0, w1 = k * dt, wind[k], wind[k + 1]
            wm = 0.5 * (w0 + w1)
            k1 = vector_field(t, state, w0, gains, law)
            k2 = vector_field(t + half, state + half * k1, wm, gains, law)
            k3 = vector_field(t + half, state + half * k2, wm, gains, law)
            k4 = vector_field(t + dt, state + dt * k3, w1, gains, law)
            new = state + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            alive &= healthy(new, (k + 1) * dt)
            state = np.where(alive, new, state)
    return c.results(state[17:20], ~alive, duration)


def solve_ivp_ise(gains, wind_grid_1, *, law=1, dt=0.005, duration=30.0, method="RK45",
                  rtol=1e-6, atol=1e-9) -> float:  # fmt: skip
    """ISE of one flight by ``solve_ivp`` on :func:`vector_field`, the wind ``np.interp`` of
    its (N + 1, 3) grid; the penalty if it diverges at a grid time or the solver fails."""
    from scipy.integrate import solve_ivp

    gains, n = c.check_args(gains, law, dt, duration)
    wind = np.asarray(wind_grid_1, dtype=np.float64).reshape(n + 1, 3)
    t_grid = np.arange(n + 1) * dt

    def rhs(t, state):
        w = np.array([np.interp(t, t_grid, wind[:, i]) for i in range(3)])
        return vector_field(t, state, w, gains, law)

    with np.errstate(all="ignore"):
        sol = solve_ivp(rhs, (0.0, t_grid[-1]), c.initial_state(), method=method, rtol=rtol,
                        atol=atol, t_eval=t_grid)  # fmt: skip
        if not sol.success or sol.y.shape[1] != n + 1 or not np.all(healthy(sol.y, t_grid)):
            return c.PENALTY
    return float(sol.y[17, -1] / duration)
