"""The peers: jaxquad's default closed loop written again by other tools, and what they share.

- :mod:`.numba_loop`: the fast numba peer (SIMD across flights, float32 or float64);
- :mod:`.numpy_loop`: RK4 vectorised over the batch with NumPy, and one flight by SciPy's
  ``solve_ivp`` on the same vector field;
- :mod:`.diffrax_loop`, :mod:`.crazyflow_loop`: the JAX peers (optional, the ``peers``
  extra; not imported here).

The NumPy and numba peers re-implement ``jaxquad.Config()`` only, with every constant
spelled out below (tests/test_benchmarks.py checks them against ``Config()``): the
nonholonomic plant with linear drag and along-heading wind (docs/model.md §2a), the helix
(§4, chi_ref = w t), law 1 (paper eq. 8) or law 2 (eqs. 15-19, Delta0 = 0), the third-order
command filters (§6), altitude, yaw and derived I&I pitch (§7), the three ISE accumulators
(eq. 42), classical RK4 on t_k = k dt with the wind linear between grid points (§3, §10),
and divergence (§8): a non-finite state, ||p - p_ref|| > 50 m or |theta| > 1.4 rad freezes
the flight, whose ISE and planar ISE become 1e4 m^2 and heading ISE pi^2. State (20), the
core's order: x, y, z, V_r, z_dot, theta, theta_dot, psi, psi_dot, q1, q2, s, s_dot,
s_ddot, h, h_dot, h_ddot, c_full, c_planar, c_heading. Each ``evaluate`` returns
``{"ise", "ise_planar", "ise_heading"}`` (B,) float64 and ``"diverged"`` (B,) bool.
"""

from __future__ import annotations

import math

import numpy as np

GAIN_ORDER = ("lambda_v", "alpha_v", "mu_v", "lam", "k_v", "k_q")  # = jaxquad.Gains._fields
COST_KEYS = ("ise", "ise_planar", "ise_heading")
N_STATE = 20
PENALTY, HEADING_PENALTY = 1e4, math.pi**2  # costs of a diverged flight
MASS, IY, IZ, GRAV = 0.429, 0.0029, 0.0048, 9.81  # paper Table I
DRAG_X, DRAG_Z = 0.35, 0.10  # along the heading, vertical [1/s]
OMEGA_F, V_MIN = 20.0, 0.05
KP_Z, KD_Z, KP_PSI, KD_PSI = 16.0, 8.0, 64.0, 16.0
COS_FLOOR, THRUST_MIN_G, THRUST_MAX_G = 0.2, 0.1, 3.0
HELIX_R, HELIX_W, HELIX_Z0, HELIX_C = 2.0, 0.5, 1.0, 0.05
MAX_POS_ERR, MAX_THETA = 50.0, 1.4


def helix(t):
    """p_ref(t) and V_ref(t) of the default helix, each a 3-tuple."""
    wt = HELIX_W * t
    sw, cw = np.sin(wt), np.cos(wt)
    p = (HELIX_R * sw, HELIX_R * (1.0 - cw), HELIX_Z0 + HELIX_C * t)
    return p, (HELIX_R * HELIX_W * cw, HELIX_R * HELIX_W * sw, HELIX_C + 0.0 * t)


def initial_state() -> np.ndarray:
    """Hover at p_ref(0), psi = 0, filters at rest: (20,)."""
    x0 = np.zeros(N_STATE)
    x0[2], x0[11] = HELIX_Z0, HELIX_R * HELIX_W  # ||V_c(0)|| = ||V_ref_xy(0)||
    return x0


def check_args(gains, law, dt, duration) -> tuple[np.ndarray, int]:
    """(six gains as float64, N = duration / dt) after checking the law and horizon."""
    gains = np.asarray(gains, dtype=np.float64).reshape(-1)
    if gains.shape != (6,):
        raise ValueError(f"gains: expected 6 values in order {GAIN_ORDER}, got {gains.size}")
    if law not in (1, 2):
        raise ValueError(f"law: must be 1 or 2, got {law!r}")
    n = round(duration / dt)
    if n < 1 or abs(n * dt - duration) > 1e-9 * duration:
        raise ValueError(f"duration / dt must be a positive integer, got {duration} / {dt}")
    return gains, n


def results(costs, diverged, duration) -> dict:
    """ISE = c(T) / T (paper eq. 42), or the penalties where diverged; ``costs`` (3, B)."""
    diverged = np.asarray(diverged, dtype=bool)
    out = {key: np.where(diverged, pen, np.asarray(c, dtype=np.float64) / duration)
           for key, c, pen in zip(COST_KEYS, costs, (PENALTY, PENALTY, HEADING_PENALTY),
                                  strict=True)}  # fmt: skip
    out["diverged"] = diverged
    return out
