"""What every peer shares: the default scenario's constants, the helix, the gains' order, the
start state, the argument checks and the final costs with the divergence penalties.

The peers re-implement jaxquad's DEFAULT closed loop only (``jaxquad.Config()``), the way a
user porting the paper would write it, with every constant spelled out here (a test checks
them against ``Config()``):

- plant ``"nonholonomic"`` (paper eqs. 22-26 with linear drag, docs/model.md §2a), wind
  coupling ``"along-heading"``;
- path ``"helix"`` (docs/model.md §4) with analytic derivatives: chi_ref = w t,
  chi_ref_dot = w, chi_ref_ddot = 0, z_ref_ddot = 0;
- guidance law 1 (paper eq. 8) or law 2 (paper eqs. 15-19, docs/model.md §5) with
  ``law2_start = "reference"`` (Delta0 = 0);
- the third-order command filters (docs/model.md §6);
- altitude and yaw feedback and the I&I pitch law in its ``"derived"`` form (docs/model.md
  §7);
- the three ISE of paper eq. 42 (docs/model.md §8) as accumulators in the state;
- classical RK4 on t_k = k dt with the wind given on that grid, linear in time between
  (stages see w_k, (w_k + w_k+1) / 2 twice, w_k+1; docs/model.md §3, §10);
- divergence (docs/model.md §8): a non-finite state, ||p - p_ref|| > 50 m or |theta| > 1.4
  rad freezes the flight; its ISE and planar ISE are the penalty 1e4 m^2, its heading ISE
  pi^2 rad^2, and ``diverged`` is true.

State (20), in the JAX core's order: ``[x, y, z, V_r, z_dot, theta, theta_dot, psi,
psi_dot, q1, q2, s, s_dot, s_ddot, h, h_dot, h_ddot, c_full, c_planar, c_heading]``.
"""

from __future__ import annotations

import math

import numpy as np

GAIN_ORDER = ("lambda_v", "alpha_v", "mu_v", "lam", "k_v", "k_q")  # = jaxquad.Gains._fields
COST_KEYS = ("ise", "ise_planar", "ise_heading")
N_STATE = 20
PENALTY = 1e4  # ISE and planar ISE of a diverged flight [m^2] (Config.penalty)
HEADING_PENALTY = math.pi**2  # heading ISE of a diverged flight [rad^2]

# Vehicle (paper Table I), drag (docs/model.md §2), fixed loops (docs/model.md §5-7).
MASS, IY, IZ, GRAV = 0.429, 0.0029, 0.0048, 9.81
DRAG_X, DRAG_Z = 0.35, 0.10  # along the heading, vertical [1/s]
OMEGA_F, V_MIN = 20.0, 0.05
KP_Z, KD_Z, KP_PSI, KD_PSI = 16.0, 8.0, 64.0, 16.0
COS_FLOOR, THRUST_MIN_G, THRUST_MAX_G = 0.2, 0.1, 3.0
# Helix (docs/model.md §4).
HELIX_R, HELIX_W, HELIX_Z0, HELIX_C = 2.0, 0.5, 1.0, 0.05
# Divergence (docs/model.md §8).
MAX_POS_ERR, MAX_THETA = 50.0, 1.4


def helix(t):
    """p_ref(t) and V_ref(t) of the default helix (docs/model.md §4), each a 3-tuple."""
    wt = HELIX_W * t
    sw, cw = np.sin(wt), np.cos(wt)
    p = (HELIX_R * sw, HELIX_R * (1.0 - cw), HELIX_Z0 + HELIX_C * t)
    v = (HELIX_R * HELIX_W * cw, HELIX_R * HELIX_W * sw, HELIX_C + 0.0 * t)
    return p, v


def initial_state(batch=None):
    """Hover at p_ref(0), psi = chi_ref(0) = 0, filters at rest (docs/model.md §4).

    Returns shape ``(20,)`` or, with ``batch`` an int, ``(20, batch)``."""
    x0 = np.zeros(N_STATE)
    x0[2] = HELIX_Z0
    x0[11] = HELIX_R * HELIX_W  # ||V_c(0)|| = ||V_ref_xy(0)|| since eps(0) = 0
    if batch is None:
        return x0
    return np.repeat(x0[:, None], batch, axis=1)


def check_gains(gains) -> np.ndarray:
    """Six gains in :data:`GAIN_ORDER` as float64 (a ``jaxquad.Gains`` also works)."""
    gains = np.asarray(gains, dtype=np.float64).reshape(-1)
    if gains.shape != (6,):
        raise ValueError(f"gains: expected 6 values in order {GAIN_ORDER}, got {gains.size}")
    return gains


def check_horizon(law, dt, duration) -> int:
    """N = duration / dt steps, after checking the law and that N is a whole number."""
    if law not in (1, 2):
        raise ValueError(f"law: must be 1 or 2, got {law!r}")
    if not (dt > 0 and duration > 0):
        raise ValueError(f"dt and duration must be > 0, got dt={dt}, duration={duration}")
    n = round(duration / dt)
    if n < 1 or abs(n * dt - duration) > 1e-9 * duration:
        raise ValueError(f"duration / dt must be an integer, got {duration} / {dt}")
    return n


def check_args(gains, wind_grid, law, dt, duration):
    """(gains (6,), wind (B, N + 1, 3) float64, N) of a peer call; a single ``(N + 1, 3)``
    grid is taken as B = 1."""
    gains, n = check_gains(gains), check_horizon(law, dt, duration)
    wind = np.asarray(wind_grid, dtype=np.float64)
    if wind.ndim == 2:
        wind = wind[None]
    if wind.ndim != 3 or wind.shape[1:] != (n + 1, 3):
        raise ValueError(f"wind_grid: expected shape (B, {n + 1}, 3), got {np.shape(wind_grid)}")
    return gains, wind, n


def results(costs, diverged, duration) -> dict:
    """ISE = c(T) / T (paper eq. 42), or the penalties where diverged (docs/model.md §8).

    ``costs``: the three accumulators, shape (3, B); returns ``{"ise", "ise_planar",
    "ise_heading"}`` (B,) float64 and ``"diverged"`` (B,) bool."""
    diverged = np.asarray(diverged, dtype=bool)
    penalties = (PENALTY, PENALTY, HEADING_PENALTY)
    out = {
        key: np.where(diverged, pen, np.asarray(c, dtype=np.float64) / duration)
        for key, c, pen in zip(COST_KEYS, costs, penalties, strict=True)
    }
    out["diverged"] = diverged
    return out
