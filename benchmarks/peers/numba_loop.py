"""The fast numba peer: jaxquad's default closed loop (see :mod:`benchmarks.peers._common`)
written so that LLVM vectorises it across flights.

- Structure of arrays: a chunk of ``chunk`` flights keeps its state as 20 rows of ``chunk``
  numbers (row r of flight j at ``r * chunk + j`` of one flat scratch array, with the
  stage input, the stage derivative, the RK4 sum and the wind as further rows), and every
  loop runs over the chunk's flights innermost and contiguously, at fixed offsets in that
  one array, so LLVM sees no aliasing and each statement becomes a SIMD instruction over
  several flights (4 in float64, 8 in float32 with 256-bit vectors).
- ``prange`` over the chunks; each chunk flies the whole horizon on one thread in its
  scratch array, allocated once: nothing is allocated inside the time loop.
- sin, cos and atan2 are the branch-free versions of :mod:`benchmarks.peers._vecmath`
  (libm calls would stop the vectoriser); ``fastmath`` is off, so LLVM keeps IEEE order.
- One source for float32 and float64: the kernel is built per dtype with every constant
  cast to it, and runs in the dtype of the wind it is given.
- The default loop exactly: gusty wind on the grid (time-major ``(N + 1, 3, B)``), RK4
  with the core's stage order and sums (docs/model.md §10), the divergence test and
  freeze of docs/model.md §8 after every step, the penalties of ``_common.results``.

The reference (helix) is tabulated once per call on the half-step grid t = j dt / 2, as the
core does; a step reads three of its rows.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from benchmarks.peers import _common as c
from benchmarks.peers._vecmath import make_math

__all__ = ["CHUNKS", "numba_evaluate", "reference_table", "time_major"]

CHUNKS = (8, 64)  # flights per chunk: 8 for batches under 128, else 64
_R = c.N_STATE


def time_major(wind_grid, dtype=np.float64) -> np.ndarray:
    """The peers' ``(B, N + 1, 3)`` wind grid as the ``(N + 1, 3, B)`` array of ``dtype``
    that :func:`numba_evaluate` reads (a copy; done once, before any timing)."""
    grid = np.asarray(wind_grid)
    if grid.ndim == 2:
        grid = grid[None]
    return np.ascontiguousarray(np.transpose(grid, (1, 2, 0)), dtype=dtype)


def reference_table(n: int, dt: float, dtype) -> np.ndarray:
    """(2N + 1, 8) helix samples at t = j dt / 2 in ``dtype``: x, y, z, vx, vy, vz, chi,
    chi_dot (docs/model.md §4; chi_ddot = z_ddot = 0 on the helix)."""
    t = np.arange(2 * n + 1, dtype=dtype) * dtype(dt / 2)
    (x, y, z), (vx, vy, vz) = c.helix(t)
    chi = dtype(c.HELIX_W) * t
    chid = np.full_like(t, c.HELIX_W)
    return np.ascontiguousarray(np.stack([x, y, z, vx, vy, vz, chi, chid], axis=1), dtype)


def _make_guidance(F, law: int):
    """``wrap`` (docs/model.md §5) and ``command``, the law's V_c (paper eq. 8, or eqs.
    15-19 with Delta0 = 0), on scalars of dtype F."""
    two, two_pi, inv_two_pi, half = F(2), F(2 * np.pi), F(1 / (2 * np.pi)), F(0.5)
    jit = numba.njit(inline="always", error_model="numpy", fastmath=False)

    @jit
    def wrap(a):  # a - 2 pi round(a / 2 pi)
        return a - two_pi * np.floor(a * inv_two_pi + half)

    @jit
    def command(ex, ey, q1, q2, r, g):
        vxr, vyr, chid = r[3], r[4], r[7]
        if law == 1:  # V_ref - (lambda_v I + S) eps
            return vxr - g[0] * ex - chid * ey, vyr - g[0] * ey + chid * ex
        a11, a12 = g[1] - chid * chid, g[2] * chid  # V_ref - M eps - A q, chi_ref_ddot = 0
        vcx = vxr - ((g[2] * ex + two * (chid * ey)) + (a11 * q1 + a12 * q2))
        vcy = vyr - ((g[2] * ey - two * (chid * ex)) + (a11 * q2 - a12 * q1))
        return vcx, vcy

    return wrap, command


def _make_field(F, law: int):
    """The vector field of one flight on scalars: 17 state entries and the wind (3) in, the
    20 derivatives out (docs/model.md §2a, §5-8; the NumPy peer's equations). ``r``: the
    reference sample (x, y, z, vx, vy, vz, chi, chi_dot), ``g``: the gains."""
    sincos, atan2 = make_math(F)
    wrap, command = _make_guidance(F, law)
    m, iy, iz, grav = F(c.MASS), F(c.IY), F(c.IZ), F(c.GRAV)
    drag_x, drag_z, v_min2 = F(c.DRAG_X), F(c.DRAG_Z), F(c.V_MIN**2)
    w3, w2, w1 = F(c.OMEGA_F**3), F(3 * c.OMEGA_F**2), F(3 * c.OMEGA_F)
    kp_z, kd_z, kp_psi, kd_psi = F(c.KP_Z), F(c.KD_Z), F(c.KP_PSI), F(c.KD_PSI)
    cos_floor = F(c.COS_FLOOR)
    u1_min, u1_max = F(c.THRUST_MIN_G) * m * grav, F(c.THRUST_MAX_G) * m * grav

    @numba.njit(inline="always", error_model="numpy", fastmath=False)
    def field(x, y, z, vr, zd, th, thd, psi, psid, q1, q2, s, sd, sdd, h, hd, hdd, w, r, g):
        lam, kv, kq = g[3], g[4], g[5]
        ex, ey, ez = x - r[0], y - r[1], z - r[2]
        vcx, vcy = command(ex, ey, q1, q2, r, g)
        n2 = vcx * vcx + vcy * vcy
        h_in = h + n2 / (n2 + v_min2) * wrap(atan2(vcy, vcx) - h)  # gated heading input
        sddd = w3 * (np.sqrt(n2) - s) - w2 * sd - w1 * sdd  # filters, docs/model.md §6
        hddd = w3 * (h_in - h) - w2 * hd - w1 * hdd
        sth, cth = sincos(th)
        acc = grav - kd_z * (zd - r[5]) - kp_z * ez  # altitude, docs/model.md §7
        u1 = min(max(m * acc / max(cth, cos_floor), u1_min), u1_max)
        rho = m / u1
        body = (  # I&I pitch in the derived form (docs/model.md §7): u3 = Iy body
            -(kv + lam * kq) * th - (kq + lam) * thd + rho * (kv + lam * kq) * sd
            - lam * rho * kv * (vr - s) + rho * (lam + kq) * sdd + rho * sddd
        )  # fmt: skip
        pd = hdd - kd_psi * (psid - hd) - kp_psi * wrap(psi - h)  # yaw: u4 = Iz pd
        sp, cp = sincos(psi)
        vr_dot = u1 * sth / m - drag_x * (vr - (w[0] * cp + w[1] * sp))  # paper eqs. 22-26
        zdd = -grav + u1 * cth / m - drag_z * (zd - w[2])
        planar, e_head = ex * ex + ey * ey, wrap(psi - r[6])  # paper eq. 42 integrands
        return (
            vr * cp, vr * sp, zd, vr_dot, zdd, thd, iy * body / iy, psid, iz * pd / iz,
            ex, ey, sd, sdd, sddd, hd, hdd, hddd, planar + ez * ez, planar, e_head * e_head,
        )  # fmt: skip

    return field


# Rows of a chunk's scratch array (each row ``chunk`` numbers, one per flight).
_S, _Y, _K, _A = 0, _R, 2 * _R, 3 * _R  # state, stage input, stage derivative, RK4 sum
_W = 4 * _R  # 9 rows: w_k, (w_k + w_k+1) / 2, w_k+1
_WS = _W + 9  # 3 rows: the wind of the current stage
_ROWS = _WS + 3


def _make_stage(F, law: int, chunk: int):
    """``stage(Z, r, g)``: rows K = f(rows Y) in the stage wind WS, flight by flight of the
    chunk (the loop LLVM vectorises); ``copy_rows(Z, dst, src, rows)``."""
    field, C = _make_field(F, law), chunk
    jit = numba.njit(error_model="numpy", fastmath=False)

    @jit
    def stage(Z, r, g):
        for j in range(C):
            o, q = _Y * C + j, _WS * C + j
            d = field(
                Z[o], Z[o + C], Z[o + 2 * C], Z[o + 3 * C], Z[o + 4 * C], Z[o + 5 * C],
                Z[o + 6 * C], Z[o + 7 * C], Z[o + 8 * C], Z[o + 9 * C], Z[o + 10 * C],
                Z[o + 11 * C], Z[o + 12 * C], Z[o + 13 * C], Z[o + 14 * C], Z[o + 15 * C],
                Z[o + 16 * C], (Z[q], Z[q + C], Z[q + 2 * C]), r, g,
            )  # fmt: skip
            o = _K * C + j
            Z[o], Z[o + C], Z[o + 2 * C], Z[o + 3 * C], Z[o + 4 * C] = d[:5]
            Z[o + 5 * C], Z[o + 6 * C], Z[o + 7 * C], Z[o + 8 * C], Z[o + 9 * C] = d[5:10]
            Z[o + 10 * C], Z[o + 11 * C], Z[o + 12 * C], Z[o + 13 * C] = d[10:14]
            Z[o + 14 * C], Z[o + 15 * C], Z[o + 16 * C], Z[o + 17 * C] = d[14:18]
            Z[o + 18 * C], Z[o + 19 * C] = d[18:]

    @jit
    def copy_rows(Z, dst, src, rows):
        for i in range(rows * C):
            Z[dst * C + i] = Z[src * C + i]

    return stage, copy_rows


def _make_health(F, chunk: int):
    """``health(Z, alive, r)``: the divergence test of docs/model.md §8 on rows Y at the
    step's end (reference sample r); a healthy flight takes Y as its state S, a flight that
    fails it is dead (``alive`` 0) and keeps its last healthy state for good."""
    C, zero, one = chunk, F(0), F(1)
    inf, max_err2, max_theta = F(np.inf), F(c.MAX_POS_ERR**2), F(c.MAX_THETA)

    @numba.njit(error_model="numpy", fastmath=False)
    def health(Z, alive, r):
        for j in range(C):
            o = _Y * C + j
            e2 = (Z[o] - r[0]) ** 2 + (Z[o + C] - r[1]) ** 2 + (Z[o + 2 * C] - r[2]) ** 2
            ok = (alive[j] > zero) & (e2 <= max_err2) & (abs(Z[o + 5 * C]) <= max_theta)
            for i in range(_R):
                ok = ok & (abs(Z[o + i * C]) < inf)  # NaN fails too
            alive[j] = one if ok else zero
        for i in range(_R):
            for j in range(C):
                if alive[j] > zero:
                    Z[(_S + i) * C + j] = Z[(_Y + i) * C + j]

    return health


def _make_sums(F, chunk: int):
    """The RK4 sums between stages on rows S, Y, K, A (docs/model.md §10, the core's
    order): ``start(Z, a)``: A = K, Y = S + a K; ``add(Z, a)``: A = A + 2 K, Y = S + a K;
    ``finish(Z, a)``: Y = S + a (A + K), the step's new state."""
    S, Y, K, A, n, two = _S * chunk, _Y * chunk, _K * chunk, _A * chunk, _R * chunk, F(2)
    jit = numba.njit(error_model="numpy", fastmath=False)

    @jit
    def start(Z, a):
        for i in range(n):
            Z[A + i] = Z[K + i]
            Z[Y + i] = Z[S + i] + a * Z[K + i]

    @jit
    def add(Z, a):
        for i in range(n):
            Z[A + i] = Z[A + i] + two * Z[K + i]
            Z[Y + i] = Z[S + i] + a * Z[K + i]

    @jit
    def finish(Z, a):
        for i in range(n):
            Z[Y + i] = Z[S + i] + a * (Z[A + i] + Z[K + i])

    return start, add, finish


def _make_step(F, law: int, chunk: int):
    """``step(Z, alive, r0, rh, r1, g, h)``: one RK4 step of a chunk (docs/model.md §10),
    then :func:`_make_health`'s test. ``r0, rh, r1``: the reference at t_k, t_k + dt/2,
    t_k+1; ``h`` = (dt/2, dt, dt/6). Every loop runs over the chunk's flights innermost, on
    the one array Z at fixed offsets, so LLVM sees no aliasing and vectorises them all."""
    stage, copy_rows = _make_stage(F, law, chunk)
    start, add, finish = _make_sums(F, chunk)
    health = _make_health(F, chunk)

    @numba.njit(error_model="numpy", fastmath=False)
    def step(Z, alive, r0, rh, r1, g, h):
        copy_rows(Z, _Y, _S, _R)
        copy_rows(Z, _WS, _W, 3)  # w_k
        stage(Z, r0, g)  # k1
        start(Z, h[0])
        copy_rows(Z, _WS, _W + 3, 3)  # (w_k + w_k+1) / 2
        stage(Z, rh, g)  # k2
        add(Z, h[0])
        stage(Z, rh, g)  # k3
        add(Z, h[1])
        copy_rows(Z, _WS, _W + 6, 3)  # w_k+1
        stage(Z, r1, g)  # k4
        finish(Z, h[2])
        health(Z, alive, r1)

    return step


@functools.cache
def _kernel(dtype_name: str, law: int, chunk: int):
    """The parallel rollout for one dtype, law and chunk size (compiled on first use)."""
    F = np.dtype(dtype_name).type
    step = _make_step(F, law, chunk)
    C, half = chunk, F(0.5)

    @numba.njit
    def sample(R, i):
        return (R[i, 0], R[i, 1], R[i, 2], R[i, 3], R[i, 4], R[i, 5], R[i, 6], R[i, 7])

    @numba.njit
    def load_wind(Z, wind, k, j0):  # rows W: w_k, (w_k + w_k+1) / 2, w_k+1
        last = wind.shape[2] - 1
        for d in range(3):
            for j in range(C):
                a, b = wind[k, d, min(j0 + j, last)], wind[k + 1, d, min(j0 + j, last)]
                Z[(_W + d) * C + j], Z[(_W + 6 + d) * C + j] = a, b
                Z[(_W + 3 + d) * C + j] = half * (a + b)

    @numba.njit(parallel=True, error_model="numpy", fastmath=False)
    def rollout(wind, R, g, h, x0, out):
        n, batch = wind.shape[0] - 1, wind.shape[2]
        for ci in numba.prange((batch + C - 1) // C):
            j0, Z = ci * C, np.empty(_ROWS * C, F)  # the chunk's scratch, reused every step
            for i in range(_R):
                Z[(_S + i) * C : (_S + i + 1) * C] = x0[i]
            alive = np.ones(C, F)  # 1 while the flight is healthy, else 0
            for k in range(n):
                load_wind(Z, wind, k, j0)
                step(Z, alive, sample(R, 2 * k), sample(R, 2 * k + 1), sample(R, 2 * k + 2), g, h)
            for j in range(min(C, batch - j0)):
                for i in range(3):
                    out[i, j0 + j] = Z[(_S + 17 + i) * C + j]
                out[3, j0 + j] = alive[j] == 0

    return rollout


def numba_evaluate(gains, wind, *, law=1, dt=0.005, duration=30.0, chunk=None) -> dict:
    """RK4 rollout of a batch of flights by the fast numba kernel, in the dtype of ``wind``.

    Args:
        gains: ``(6,)`` in ``GAIN_ORDER`` (a ``jaxquad.Gains`` also works).
        wind: ``(N + 1, 3, B)`` float32 or float64, time-major (see :func:`time_major`).
        law: 1 or 2. dt, duration: step and horizon [s].
        chunk: flights per SIMD chunk, one of :data:`CHUNKS` (default: the small one for
            B < 128).

    Returns:
        ``{"ise", "ise_planar", "ise_heading"}`` each ``(B,)`` float64 and ``"diverged"``
        ``(B,)`` bool. The first call per dtype, law and chunk compiles (seconds).
    """
    gains, n = c.check_gains(gains), c.check_horizon(law, dt, duration)
    if not isinstance(wind, np.ndarray) or wind.dtype not in (np.float32, np.float64):
        raise ValueError("wind: expected a float32 or float64 NumPy array (see time_major)")
    if wind.ndim != 3 or wind.shape[:2] != (n + 1, 3) or not wind.flags.c_contiguous:
        raise ValueError(f"wind: expected a C-contiguous ({n + 1}, 3, B) array, got {wind.shape}")
    batch = wind.shape[2]
    chunk = chunk or (CHUNKS[0] if batch < 128 else CHUNKS[1])
    if chunk not in CHUNKS:
        raise ValueError(f"chunk: one of {CHUNKS}, got {chunk}")
    F = wind.dtype.type
    rollout = _kernel(wind.dtype.name, int(law), chunk)
    out = np.empty((4, batch))
    steps = (F(dt / 2), F(dt), F(dt / 6))
    table = reference_table(n, dt, F)
    rollout(wind, table, tuple(F(v) for v in gains), steps, c.initial_state().astype(F), out)
    return c.results(out[:3], out[3] > 0, duration)
