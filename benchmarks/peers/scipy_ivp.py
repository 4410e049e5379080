"""The SciPy peer: one flight of the NumPy peer's vector field integrated by
``scipy.integrate.solve_ivp`` (an adaptive solver instead of fixed-step RK4)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from benchmarks.peers._common import PENALTY, check_args, initial_state
from benchmarks.peers.numpy_loop import healthy, vector_field

__all__ = ["scipy_solve_ivp_ise"]


def scipy_solve_ivp_ise(
    gains, wind_grid_1, *, law=1, dt=0.005, duration=30.0, method="RK45", rtol=1e-6, atol=1e-9
) -> float:
    """ISE of one flight integrated by ``solve_ivp`` on the NumPy peer's vector field.

    The wind is ``np.interp`` of the ``(N + 1, 3)`` grid on t_k = k dt (the piecewise-linear
    wind the RK4 peers see); ``dt`` only defines that grid and the times where the
    divergence test is applied. Returns the penalty 1e4 if the flight diverges there or the
    solver fails."""
    gains, wind, n = check_args(gains, wind_grid_1, law, dt, duration)
    if wind.shape[0] != 1:
        raise ValueError(f"wind_grid_1: one flight expected, got a batch of {wind.shape[0]}")
    wind = wind[0]
    t_grid = np.arange(n + 1) * dt

    def rhs(t, state):
        w = np.array([np.interp(t, t_grid, wind[:, i]) for i in range(3)])
        return vector_field(t, state, w, gains, law)

    with np.errstate(all="ignore"):
        sol = solve_ivp(
            rhs, (0.0, t_grid[-1]), initial_state(), method=method, rtol=rtol, atol=atol,
            t_eval=t_grid,
        )  # fmt: skip
        if not sol.success or sol.y.shape[1] != n + 1 or not np.all(healthy(sol.y, t_grid)):
            return PENALTY
    return float(sol.y[17, -1] / duration)
