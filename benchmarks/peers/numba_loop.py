"""The fast numba peer: the default loop (see :mod:`benchmarks.peers`) written the way a
numba expert writes a batch of small ODEs, so that LLVM vectorises it across flights.

- ``@njit(parallel=True)`` with ``prange`` over chunks of flights (8 below a batch of 128,
  else 64); each chunk flies the whole horizon on one thread in one scratch array
  allocated once, its state as 20 rows of ``chunk`` numbers (structure of arrays), every
  loop over the chunk's flights innermost and contiguous, so each statement becomes a SIMD
  instruction over 4 (float64) or 8 (float32) flights with 256-bit vectors.
- sin, cos and atan2 are branch-free polynomials defined here (libm calls would stop the
  vectoriser; numba's SVML is not installed): Cody-Waite reduction by pi/2 and fdlibm's
  ``__kernel_sin``/``__kernel_cos`` minimax polynomials, and Cephes' rational ``atan``.
- ``fastmath=False``: LLVM keeps IEEE order, so float64 matches jaxquad's float64 to
  rounding (tests/test_benchmarks.py: 1e-12); the kernel vectorises without it.
- One source for float32 and float64: built per dtype with every constant cast to it; it
  runs in the dtype of the time-major ``(N + 1, 3, B)`` wind it is given (:func:`time_major`).
"""

from __future__ import annotations

import functools
import math
from decimal import Decimal, localcontext

import numba
import numpy as np

from benchmarks import peers as c

CHUNKS = (8, 64)
_R = c.N_STATE
_PI_2 = Decimal("1.57079632679489661923132169163975144209858469968755291048747")
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - float64(pi/2)
_SIN = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_COS = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)
_ATAN_P = (
    -8.750608600031904122785e-1,
    -1.615753718733365076637e1,
    -7.500855792314704667340e1,
    -1.228866684490136173410e2,
    -6.485021904942025371773e1,
)
_ATAN_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
           4.853903996359136964868e2, 1.945506571482613964425e2)  # fmt: skip
_jit = functools.partial(numba.njit, error_model="numpy", fastmath=False)


def time_major(wind_grid, dtype=np.float64) -> np.ndarray:
    """A ``(B, N + 1, 3)`` wind grid as the ``(N + 1, 3, B)`` array of ``dtype`` the kernel
    reads (a copy, made once before timing)."""
    return np.ascontiguousarray(np.transpose(np.asarray(wind_grid), (1, 2, 0)), dtype=dtype)


def _pi_2_parts(F) -> tuple:
    """pi/2 in three parts of dtype F, the first two 12 bits short, so k * part is exact
    for |k| < 2**12 (|x| < 6400 rad)."""
    bits, out, rest = np.finfo(F).nmant + 1 - 12, [], _PI_2
    with localcontext() as ctx:
        ctx.prec = 60
        for _ in range(2):
            m, e = math.frexp(float(rest))
            hi = math.ldexp(math.floor(math.ldexp(m, bits)), e - bits)
            out.append(F(hi))
            rest -= Decimal(hi)
    return (*out, F(float(rest)))


def _make_math(F):
    """``sincos(x) -> (sin x, cos x)`` and ``atan2(y, x)`` on scalars of dtype F."""
    zero, half, one, two, four = F(0), F(0.5), F(1), F(2), F(4)
    p1, p2, p3 = _pi_2_parts(F)
    two_over_pi, big = F(2 / math.pi), F(0.66)
    s1, s2, s3, s4, s5, s6 = (F(v) for v in _SIN)
    c1, c2, c3, c4, c5, c6 = (F(v) for v in _COS)
    a0, a1, a2, a3, a4 = (F(v) for v in _ATAN_P)
    b0, b1, b2, b3, b4 = (F(v) for v in _ATAN_Q)
    pio4, pio2, pi = F(math.pi / 4), F(math.pi / 2), F(math.pi)
    lo4, lo2, lo1 = F(0.5 * _MOREBITS), F(_MOREBITS), F(2 * _MOREBITS)

    @_jit(inline="always")
    def sincos(x):
        k = np.floor(x * two_over_pi + half)
        r = ((x - k * p1) - k * p2) - k * p3  # |r| <= pi/4
        z = r * r
        s = r + r * z * (s1 + z * (s2 + z * (s3 + z * (s4 + z * (s5 + z * s6)))))
        co = one - (half * z - z * z * (c1 + z * (c2 + z * (c3 + z * (c4 + z * (c5 + z * c6))))))
        q = k - four * np.floor(k / four)  # quadrant 0..3
        odd = (q == one) | (q == F(3))
        sn, cs = (co if odd else s), (s if odd else co)
        return (-sn if q >= two else sn), (-cs if (q == one) | (q == two) else cs)

    @_jit(inline="always")
    def atan2(y, x):
        ax, ay = abs(x), abs(y)
        hi, lo = max(ax, ay), min(ax, ay)
        t = lo / (hi if hi > zero else one)
        reduce = t > big
        u = (t - one) / (t + one) if reduce else t
        z = u * u
        num = z * ((((a0 * z + a1) * z + a2) * z + a3) * z + a4)
        a = u + u * (num / (((((z + b0) * z + b1) * z + b2) * z + b3) * z + b4))
        a = (pio4 + (a + lo4)) if reduce else a
        a = ((pio2 - a) + lo2) if ay > ax else a
        a = ((pi - a) + lo1) if x < zero else a
        return -a if y < zero else a

    return sincos, atan2


def _make_field(F, law: int):
    """The vector field of one flight on scalars (the NumPy peer's equations): 17 state
    entries, the wind ``w``, the reference sample ``r`` (x, y, z, vx, vy, vz, chi, chi_dot)
    and the gains ``g`` in; the 20 derivatives out."""
    sincos, atan2 = _make_math(F)
    two, two_pi, inv_two_pi, half = F(2), F(2 * np.pi), F(1 / (2 * np.pi)), F(0.5)
    m, iy, iz, grav = F(c.MASS), F(c.IY), F(c.IZ), F(c.GRAV)
    drag_x, drag_z, v_min2 = F(c.DRAG_X), F(c.DRAG_Z), F(c.V_MIN**2)
    w3, w2, w1 = F(c.OMEGA_F**3), F(3 * c.OMEGA_F**2), F(3 * c.OMEGA_F)
    kp_z, kd_z, kp_psi, kd_psi = F(c.KP_Z), F(c.KD_Z), F(c.KP_PSI), F(c.KD_PSI)
    cos_floor = F(c.COS_FLOOR)
    u1_min, u1_max = F(c.THRUST_MIN_G) * m * grav, F(c.THRUST_MAX_G) * m * grav

    @_jit(inline="always")
    def wrap(a):
        return a - two_pi * np.floor(a * inv_two_pi + half)

    @_jit(inline="always")
    def field(x, y, z, vr, zd, th, thd, psi, psid, q1, q2, s, sd, sdd, h, hd, hdd, w, r, g):
        lam, kv, kq, chid = g[3], g[4], g[5], r[7]
        ex, ey, ez = x - r[0], y - r[1], z - r[2]
        if law == 1:
            vcx, vcy = r[3] - g[0] * ex - chid * ey, r[4] - g[0] * ey + chid * ex
        else:
            a11, a12 = g[1] - chid * chid, g[2] * chid
            vcx = r[3] - ((g[2] * ex + two * (chid * ey)) + (a11 * q1 + a12 * q2))
            vcy = r[4] - ((g[2] * ey - two * (chid * ex)) + (a11 * q2 - a12 * q1))
        n2 = vcx * vcx + vcy * vcy
        h_in = h + n2 / (n2 + v_min2) * wrap(atan2(vcy, vcx) - h)
        sddd = w3 * (np.sqrt(n2) - s) - w2 * sd - w1 * sdd
        hddd = w3 * (h_in - h) - w2 * hd - w1 * hdd
        sth, cth = sincos(th)
        acc = grav - kd_z * (zd - r[5]) - kp_z * ez
        u1 = min(max(m * acc / max(cth, cos_floor), u1_min), u1_max)
        rho = m / u1
        body = (-(kv + lam * kq) * th - (kq + lam) * thd + rho * (kv + lam * kq) * sd
                - lam * rho * kv * (vr - s) + rho * (lam + kq) * sdd + rho * sddd)  # fmt: skip
        pd = hdd - kd_psi * (psid - hd) - kp_psi * wrap(psi - h)
        sp, cp = sincos(psi)
        vr_dot = u1 * sth / m - drag_x * (vr - (w[0] * cp + w[1] * sp))
        zdd = -grav + u1 * cth / m - drag_z * (zd - w[2])
        planar, e_head = ex * ex + ey * ey, wrap(psi - r[6])
        return (vr * cp, vr * sp, zd, vr_dot, zdd, thd, iy * body / iy, psid, iz * pd / iz,
                ex, ey, sd, sdd, sddd, hd, hdd, hddd, planar + ez * ez, planar,
                e_head * e_head)  # fmt: skip

    return field


# Rows of a chunk's scratch array Z (each ``chunk`` numbers): state S, stage input Y,
# stage derivative K, RK4 sum A, winds W (w_k, (w_k + w_k+1) / 2, w_k+1), stage wind WS.
_S, _Y, _K, _A, _W = 0, _R, 2 * _R, 3 * _R, 4 * _R
_WS = _W + 9
_ROWS = _WS + 3


def _make_step(F, law: int, C: int):
    """``step(Z, alive, r0, rh, r1, g, h)``: one RK4 step of a chunk (the core's stage order
    and sums), then the divergence test; ``r0, rh, r1``: the reference at t_k, t_k + dt/2,
    t_k+1; ``h`` = (dt/2, dt, dt/6). Every loop runs over the chunk's flights innermost on
    the one array Z at fixed offsets, so LLVM sees no aliasing and vectorises them."""
    field = _make_field(F, law)
    two, zero, one, inf = F(2), F(0), F(1), F(np.inf)
    max_err2, max_theta = F(c.MAX_POS_ERR**2), F(c.MAX_THETA)
    S, Y, K, A, n = _S * C, _Y * C, _K * C, _A * C, _R * C

    @_jit
    def stage(Z, r, g):  # K = f(Y) in the stage wind WS, flight by flight
        for j in range(C):
            o, q = Y + j, _WS * C + j
            d = field(
                Z[o], Z[o + C], Z[o + 2 * C], Z[o + 3 * C], Z[o + 4 * C], Z[o + 5 * C],
                Z[o + 6 * C], Z[o + 7 * C], Z[o + 8 * C], Z[o + 9 * C], Z[o + 10 * C],
                Z[o + 11 * C], Z[o + 12 * C], Z[o + 13 * C], Z[o + 14 * C], Z[o + 15 * C],
                Z[o + 16 * C], (Z[q], Z[q + C], Z[q + 2 * C]), r, g,
            )  # fmt: skip
            o = K + j
            Z[o], Z[o + C], Z[o + 2 * C], Z[o + 3 * C], Z[o + 4 * C] = d[:5]
            Z[o + 5 * C], Z[o + 6 * C], Z[o + 7 * C], Z[o + 8 * C], Z[o + 9 * C] = d[5:10]
            Z[o + 10 * C], Z[o + 11 * C], Z[o + 12 * C], Z[o + 13 * C] = d[10:14]
            Z[o + 14 * C], Z[o + 15 * C], Z[o + 16 * C], Z[o + 17 * C] = d[14:18]
            Z[o + 18 * C], Z[o + 19 * C] = d[18:]

    @_jit
    def copy_rows(Z, dst, src, rows):
        for i in range(rows * C):
            Z[dst * C + i] = Z[src * C + i]

    @_jit
    def start(Z, a):  # A = K, Y = S + a K
        for i in range(n):
            Z[A + i] = Z[K + i]
            Z[Y + i] = Z[S + i] + a * Z[K + i]

    @_jit
    def add(Z, a):  # A = A + 2 K, Y = S + a K
        for i in range(n):
            Z[A + i] = Z[A + i] + two * Z[K + i]
            Z[Y + i] = Z[S + i] + a * Z[K + i]

    @_jit
    def finish(Z, a):  # Y = S + a (A + K): the step's new state
        for i in range(n):
            Z[Y + i] = Z[S + i] + a * (Z[A + i] + Z[K + i])

    @_jit
    def health(Z, alive, r):  # a healthy flight takes Y as its state; a diverged one stops
        for j in range(C):
            o = Y + j
            e2 = (Z[o] - r[0]) ** 2 + (Z[o + C] - r[1]) ** 2 + (Z[o + 2 * C] - r[2]) ** 2
            ok = (alive[j] > zero) & (e2 <= max_err2) & (abs(Z[o + 5 * C]) <= max_theta)
            for i in range(_R):
                ok = ok & (abs(Z[o + i * C]) < inf)  # NaN fails too
            alive[j] = one if ok else zero
        for i in range(_R):
            for j in range(C):
                if alive[j] > zero:
                    Z[S + i * C + j] = Z[Y + i * C + j]

    @_jit
    def step(Z, alive, r0, rh, r1, g, h):
        copy_rows(Z, _Y, _S, _R)
        copy_rows(Z, _WS, _W, 3)
        stage(Z, r0, g)
        start(Z, h[0])
        copy_rows(Z, _WS, _W + 3, 3)
        stage(Z, rh, g)
        add(Z, h[0])
        stage(Z, rh, g)
        add(Z, h[1])
        copy_rows(Z, _WS, _W + 6, 3)
        stage(Z, r1, g)
        finish(Z, h[2])
        health(Z, alive, r1)

    return step


@functools.cache
def _kernel(dtype_name: str, law: int, C: int):
    """The parallel rollout for one dtype, law and chunk size (compiled on first use)."""
    F = np.dtype(dtype_name).type
    step, half = _make_step(F, law, C), F(0.5)

    @numba.njit
    def sample(R, i):
        return (R[i, 0], R[i, 1], R[i, 2], R[i, 3], R[i, 4], R[i, 5], R[i, 6], R[i, 7])

    @numba.njit(parallel=True, error_model="numpy", fastmath=False)
    def rollout(wind, R, g, h, x0, out):
        n, batch = wind.shape[0] - 1, wind.shape[2]
        for ci in numba.prange((batch + C - 1) // C):
            j0, Z = ci * C, np.empty(_ROWS * C, F)
            for i in range(_R):
                Z[(_S + i) * C : (_S + i + 1) * C] = x0[i]
            alive = np.ones(C, F)
            for k in range(n):
                for d in range(3):  # rows W; a partial chunk repeats the last flight
                    for j in range(C):
                        f = min(j0 + j, batch - 1)
                        a, b = wind[k, d, f], wind[k + 1, d, f]
                        Z[(_W + d) * C + j], Z[(_W + 6 + d) * C + j] = a, b
                        Z[(_W + 3 + d) * C + j] = half * (a + b)
                step(Z, alive, sample(R, 2 * k), sample(R, 2 * k + 1), sample(R, 2 * k + 2), g, h)
            for j in range(min(C, batch - j0)):
                for i in range(3):
                    out[i, j0 + j] = Z[(_S + 17 + i) * C + j]
                out[3, j0 + j] = alive[j] == 0

    return rollout


def evaluate(gains, wind, *, law=1, dt=0.005, duration=30.0, chunk=None) -> dict:
    """RK4 rollout of a batch in the dtype of ``wind``, a C-contiguous ``(N + 1, 3, B)``
    float32 or float64 array (:func:`time_major`). The first call per dtype, law and chunk
    compiles (seconds)."""
    gains, n = c.check_args(gains, law, dt, duration)
    if not isinstance(wind, np.ndarray) or wind.dtype not in (np.float32, np.float64):
        raise ValueError("wind: expected a float32 or float64 NumPy array (see time_major)")
    if wind.ndim != 3 or wind.shape[:2] != (n + 1, 3) or not wind.flags.c_contiguous:
        raise ValueError(f"wind: expected a C-contiguous ({n + 1}, 3, B) array, got {wind.shape}")
    chunk = chunk or CHUNKS[wind.shape[2] >= 128]
    if chunk not in CHUNKS:
        raise ValueError(f"chunk: one of {CHUNKS}, got {chunk}")
    F = wind.dtype.type
    t = np.arange(2 * n + 1, dtype=F) * F(dt / 2)  # the helix on the half-step grid
    (x, y, z), (vx, vy, vz) = c.helix(t)
    table = np.stack([x, y, z, vx, vy, vz, F(c.HELIX_W) * t, np.full_like(t, c.HELIX_W)], 1)
    out = np.empty((4, wind.shape[2]))
    _kernel(wind.dtype.name, int(law), chunk)(
        wind, np.ascontiguousarray(table, F), tuple(F(v) for v in gains),
        (F(dt / 2), F(dt), F(dt / 6)), c.initial_state().astype(F), out,
    )  # fmt: skip
    return c.results(out[:3], out[3] > 0, duration)
