"""The naive scalar numba peer: the NumPy peer's vector field rewritten for one flight in
scalar code, RK4 per flight, ``prange`` over the flights.

This is the first port a numba user writes: one flight per loop iteration, a state vector
per flight (allocated per flight), ``math`` functions from libm. LLVM cannot vectorise it
across flights; :mod:`benchmarks.peers.numba_loop` is the fast numba peer. Kept, labelled
"naive scalar numba", to show what the layout costs.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

from benchmarks.peers import _common as c

__all__ = ["numba_scalar_evaluate"]

_WF1, _WF2, _WF3 = 3.0 * c.OMEGA_F, 3.0 * c.OMEGA_F**2, c.OMEGA_F**3
_U1_MIN, _U1_MAX = c.THRUST_MIN_G * c.MASS * c.GRAV, c.THRUST_MAX_G * c.MASS * c.GRAV
_jit = numba.njit(cache=False, fastmath=False)


@_jit
def _wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


@_jit
def _field(t, X, wx, wy, wz, g, law, out):
    """The vector field of :func:`benchmarks.peers.numpy_loop.vector_field` for one flight,
    written into ``out``."""
    wt = c.HELIX_W * t
    ex = X[0] - c.HELIX_R * math.sin(wt)
    ey = X[1] - c.HELIX_R * (1.0 - math.cos(wt))
    ez = X[2] - (c.HELIX_Z0 + c.HELIX_C * t)
    vxr, vyr, chid = (
        c.HELIX_R * c.HELIX_W * math.cos(wt),
        c.HELIX_R * c.HELIX_W * math.sin(wt),
        c.HELIX_W,
    )
    if law == 1:
        vcx = vxr - (g[0] * ex + chid * ey)
        vcy = vyr - (-chid * ex + g[0] * ey)
    else:
        a11, a12 = g[1] - chid**2, g[2] * chid
        vcx = vxr - (g[2] * ex + 2.0 * chid * ey) - (a11 * X[9] + a12 * X[10])
        vcy = vyr - (-2.0 * chid * ex + g[2] * ey) - (-a12 * X[9] + a11 * X[10])
    n2 = vcx * vcx + vcy * vcy
    h_in = X[14] + n2 / (n2 + c.V_MIN**2) * _wrap(math.atan2(vcy, vcx) - X[14])
    sddd = _WF3 * (math.sqrt(n2) - X[11]) - _WF2 * X[12] - _WF1 * X[13]
    u1 = (
        c.MASS
        * (c.GRAV - c.KD_Z * (X[4] - c.HELIX_C) - c.KP_Z * ez)
        / max(math.cos(X[5]), c.COS_FLOOR)
    )
    u1 = min(max(u1, _U1_MIN), _U1_MAX)
    rho, lam, kv, kq = c.MASS / u1, g[3], g[4], g[5]
    u3 = c.IY * (
        -lam * rho * kv * (X[3] - X[11]) - (kv + lam * kq) * X[5] - (kq + lam) * X[6]
        + rho * (kv + lam * kq) * X[12] + rho * (lam + kq) * X[13] + rho * sddd
    )  # fmt: skip
    u4 = c.IZ * (X[16] - c.KD_PSI * (X[8] - X[15]) - c.KP_PSI * _wrap(X[7] - X[14]))
    cp, sp = math.cos(X[7]), math.sin(X[7])
    out[0], out[1], out[2] = X[3] * cp, X[3] * sp, X[4]
    out[3] = u1 * math.sin(X[5]) / c.MASS - c.DRAG_X * (X[3] - (wx * cp + wy * sp))
    out[4] = -c.GRAV + u1 * math.cos(X[5]) / c.MASS - c.DRAG_Z * (X[4] - wz)
    out[5], out[6], out[7], out[8] = X[6], u3 / c.IY, X[8], u4 / c.IZ
    out[9], out[10] = ex, ey
    out[11], out[12], out[13] = X[12], X[13], sddd
    out[14], out[15] = X[15], X[16]
    out[16] = _WF3 * (h_in - X[14]) - _WF2 * X[15] - _WF1 * X[16]
    e_head = _wrap(X[7] - c.HELIX_W * t)
    out[17], out[18], out[19] = ex * ex + ey * ey + ez * ez, ex * ex + ey * ey, e_head**2


@_jit
def _axpy(out, x, a, y):  # out = x + a * y
    for i in range(c.N_STATE):
        out[i] = x[i] + a * y[i]


@_jit
def _healthy(Y, t):
    """The divergence test of docs/model.md §8 on one state at time t."""
    finite = True
    for i in range(c.N_STATE):
        finite = finite and math.isfinite(Y[i])
    wt = c.HELIX_W * t
    err2 = (
        (Y[0] - c.HELIX_R * math.sin(wt)) ** 2
        + (Y[1] - c.HELIX_R * (1.0 - math.cos(wt))) ** 2
        + (Y[2] - (c.HELIX_Z0 + c.HELIX_C * t)) ** 2
    )
    return finite and err2 <= c.MAX_POS_ERR**2 and abs(Y[5]) <= c.MAX_THETA


@functools.cache
def _rollout():
    """The kernel, compiled on first use."""

    @numba.njit(parallel=True, cache=False, fastmath=False)
    def rollout(g, wind, law, dt, n, x0, costs, diverged):
        for b in numba.prange(wind.shape[0]):
            X, Y = x0.copy(), np.empty(c.N_STATE)
            k1, k2 = np.empty(c.N_STATE), np.empty(c.N_STATE)
            k3, k4 = np.empty(c.N_STATE), np.empty(c.N_STATE)
            div, half = False, 0.5 * dt
            for k in range(n):
                t = k * dt
                w0x, w0y, w0z = wind[b, k, 0], wind[b, k, 1], wind[b, k, 2]
                w1x, w1y, w1z = wind[b, k + 1, 0], wind[b, k + 1, 1], wind[b, k + 1, 2]
                wmx, wmy, wmz = 0.5 * (w0x + w1x), 0.5 * (w0y + w1y), 0.5 * (w0z + w1z)
                _field(t, X, w0x, w0y, w0z, g, law, k1)
                _axpy(Y, X, half, k1)
                _field(t + half, Y, wmx, wmy, wmz, g, law, k2)
                _axpy(Y, X, half, k2)
                _field(t + half, Y, wmx, wmy, wmz, g, law, k3)
                _axpy(Y, X, dt, k3)
                _field(t + dt, Y, w1x, w1y, w1z, g, law, k4)
                for i in range(c.N_STATE):
                    Y[i] = X[i] + (dt / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                if not _healthy(Y, (k + 1) * dt):
                    div = True  # frozen at the last healthy state: stop stepping it
                    break
                X[:] = Y
            costs[0, b], costs[1, b], costs[2, b] = X[17], X[18], X[19]
            diverged[b] = div

    return rollout


def numba_scalar_evaluate(gains, wind_grid, *, law=1, dt=0.005, duration=30.0) -> dict:
    """Same results as ``numpy_evaluate``, from the naive scalar numba kernel (float64).

    The first call in a process compiles the kernel (a few seconds)."""
    gains, wind, n = c.check_args(gains, wind_grid, law, dt, duration)
    wind = np.ascontiguousarray(wind)
    costs = np.empty((3, wind.shape[0]))
    diverged = np.empty(wind.shape[0], dtype=np.bool_)
    _rollout()(gains, wind, int(law), float(dt), int(n), c.initial_state(), costs, diverged)
    return c.results(costs, diverged, duration)
