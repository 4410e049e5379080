"""sin, cos, sincos, atan2 and atan as branch-free ``jnp`` arithmetic (docs/model.md §24).
Elementwise: any shape, float32 or float64 (the dtype of the argument picks the constants).

XLA:CPU lowers ``jnp.sin``, ``jnp.cos`` and ``jnp.arctan2`` to scalar libm calls, one
element at a time, which stops the fused kernels of the rollout step from vectorising.
These versions use only +, *, /, floor, compares and selects, so every kernel that holds
them stays SIMD:

- **sin, cos**: Cody-Waite reduction r = x - k pi/2, k = round(2 x / pi), with pi/2 split
  in parts (three in float64, four in float32) all but the last 12 bits shorter than the
  dtype, so that k * part is exact for integer |k| < 2**12, i.e. for |x| <= ``REDUCTION_
  LIMIT`` = 4095 pi/2 (about 6432 rad); in float32 the rounding of the last subtraction
  is carried as a tail (sin(r + tail) = sin r + tail cos r). Then minimax polynomials on
  [-pi/4, pi/4] (fdlibm's ``__kernel_sin``/``__kernel_cos`` in float64, Cephes'
  ``sinf``/``cosf`` in float32) and the quadrant k mod 4 chosen by selects. Beyond the
  limit the products k * part round: the results stay within [-1, 1] and finite, but
  their error grows with |x| (tests/test_trig.py measures it). The model's angles stay far
  inside the limit.
- **atan2**: t = min(|x|, |y|) / max(|x|, |y|) in [0, 1], above 0.66 reduced to
  (t - 1) / (t + 1), then Cephes' ``atan`` rational function (in both dtypes); the octant
  restored with pi/4, pi/2 and pi, each as the dtype's nearest value plus the rest. The
  signs follow IEEE/NumPy, signed zeros included: atan2(+-0, +0) = +-0,
  atan2(+-0, -0) = +-pi. Finite arguments only (infinities give NaN); a result below
  the smallest normal number flushes to zero, as all XLA:CPU arithmetic does.
- **atan(x)** is atan2(x, 1).

Derivatives come from ``jax.custom_jvp`` rules built on the same functions: d sin = cos dx,
d cos = -sin dx, d atan2(y, x) = (x dy - y dx) / (x^2 + y^2) (0 at the origin, where
atan2 has no derivative). Accuracy against NumPy, measured by tests/test_trig.py: within
2 ulp in float32 and 4 ulp in float64 over |x| <= ``REDUCTION_LIMIT`` for sin/cos and over
all finite quadrants for atan2.
"""

from __future__ import annotations

import math
from decimal import Decimal, getcontext

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["REDUCTION_LIMIT", "atan", "atan2", "cos", "sin", "sincos"]

REDUCTION_LIMIT = 4095 * math.pi / 2  # |x| up to which k pi/2 is subtracted exactly

_PI_2 = Decimal("1.57079632679489661923132169163975144209858469968755291048747")
_SIN64 = (  # fdlibm __kernel_sin S1..S6
    -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
    2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10,
)  # fmt: skip
_COS64 = (  # fdlibm __kernel_cos C1..C6
    4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
    -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11,
)  # fmt: skip
_SIN32 = (-1.6666654611e-1, 8.3321608736e-3, -1.9515295891e-4)  # Cephes sinf
_COS32 = (4.166664568298827e-2, -1.388731625493765e-3, 2.443315711809948e-5)  # Cephes cosf
_ATAN_P = (  # Cephes atan P0..P4 (numerator, highest power first)
    -8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
    -1.228866684490136173410e2, -6.485021904942025371773e1,
)  # fmt: skip
_ATAN_Q = (  # Cephes atan Q0..Q4 (monic denominator, highest power first)
    2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
    4.853903996359136964868e2, 1.945506571482613964425e2,
)  # fmt: skip
_PI = Decimal("3.14159265358979323846264338327950288419716939937510582097494")


def _split(value: Decimal, dtype, parts: int = 3, spare_bits: int = 12) -> tuple[float, ...]:
    """``value`` as ``parts`` numbers of ``dtype`` summing to it far beyond the dtype's
    precision; all but the last have ``spare_bits`` fewer significant bits than the dtype,
    so k * part is exact for integers |k| < 2**spare_bits (Cody-Waite)."""
    getcontext().prec = 60
    bits = np.finfo(dtype).nmant + 1 - spare_bits
    out, rest = [], value
    for _ in range(parts - 1):
        m, e = math.frexp(float(rest))
        hi = math.ldexp(math.floor(math.ldexp(m, bits)), e - bits)
        out.append(hi)
        rest -= Decimal(hi)
    out.append(float(np.asarray(float(rest), dtype)))
    return tuple(out)


# pi/4, pi/2 and pi as (the dtype's nearest value, the rest), for the octants of atan2
_PI_PARTS = {
    np.dtype(t): tuple(_split(_PI / d, t, 2, 0) for d in (4, 2, 1))
    for t in (np.float32, np.float64)
}
# float32 takes four parts: with three, the rounding of k * p3 (about |x| 2**-36) is many ulp
# of a result near a multiple of pi/2
_PI_2_PARTS = {
    np.dtype(np.float32): _split(_PI_2, np.float32, 4),
    np.dtype(np.float64): _split(_PI_2, np.float64),
}


def _horner(z, coefficients):
    """c0 + z (c1 + z (c2 + ...)): ``coefficients`` lowest power first."""
    acc = coefficients[-1]
    for c in coefficients[-2::-1]:
        acc = c + z * acc
    return acc


def _is64(x) -> bool:
    return jnp.result_type(x) == jnp.float64


def _sincos(x):
    """(sin x, cos x) by the module docstring's recipe."""
    k = jnp.floor(x * (2 / math.pi) + 0.5)
    *parts, last = _PI_2_PARTS[np.dtype(jnp.result_type(x))]
    for part in parts:
        x = x - k * part  # exact (Cody-Waite)
    r = x - k * last  # |r| <= pi/4 (+ a rounding)
    z = r * r
    if _is64(x):
        s = r + r * z * _horner(z, _SIN64)
        c = 1.0 - (0.5 * z - z * z * _horner(z, _COS64))
    else:  # r + tail is x - k pi/2 to about 2**-48: sin(r + tail) = sin r + tail cos r
        tail = (x - r) - k * last
        s = r + (r * z * _horner(z, _SIN32) + tail)
        c = (1.0 - 0.5 * z) + (z * z * _horner(z, _COS32) - r * tail)
    s = jnp.where(r == 0, r, s)  # sin(-0) = -0 (the sum above gives +0)
    q = k - 4.0 * jnp.floor(k * 0.25)  # the quadrant, 0..3
    odd = (q == 1.0) | (q == 3.0)
    sn = jnp.where(odd, c, s)
    cs = jnp.where(odd, s, c)
    return jnp.where(q >= 2.0, -sn, sn), jnp.where((q == 1.0) | (q == 2.0), -cs, cs)


@jax.custom_jvp
def sincos(x):
    """(sin x, cos x) of a float array, sharing the reduction (module docstring)."""
    x = jnp.asarray(x, jnp.result_type(x, float))
    return _sincos(x)


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -(s * dx))


def sin(x):
    """sin x (module docstring)."""
    return sincos(x)[0]


def cos(x):
    """cos x (module docstring)."""
    return sincos(x)[1]


def _atan_octant(lo, hi, pi_4):
    """atan(lo / hi) for 0 <= lo <= hi, hi > 0: above t = 0.66 as pi/4 + atan((lo - hi) /
    (lo + hi)), formed from lo and hi directly (no rounded lo / hi in between), so that
    the rational function's argument stays within |u| <= 0.66 and the sum with pi/4
    cancels little (float32's shorter ``atanf`` polynomial, valid to tan(pi/8) only,
    forces a threshold there whose cancellation exceeds the 2-ulp target)."""
    t = lo / hi
    reduce = t > 0.66
    u = jnp.where(reduce, (lo - hi) / (lo + hi), t)
    z = u * u
    a = u + u * (z * _horner(z, _ATAN_P[::-1]) / _horner(z, (*_ATAN_Q[::-1], 1.0)))
    return jnp.where(reduce, pi_4[0] + (a + pi_4[1]), a)


@jax.custom_jvp
def atan2(y, x):
    """atan2(y, x) in [-pi, pi] of float arrays (module docstring); atan2(0, 0) = 0."""
    dtype = jnp.result_type(y, x, float)
    y, x = jnp.asarray(y, dtype), jnp.asarray(x, dtype)
    pi_4, pi_2, pi = (_PI_PARTS[np.dtype(dtype)][i] for i in range(3))
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    a = _atan_octant(lo, jnp.where(hi > 0, hi, 1.0), pi_4)
    a = jnp.where(ay > ax, (pi_2[0] - a) + pi_2[1], a)
    a = jnp.where(jnp.signbit(x), (pi[0] - a) + pi[1], a)
    return jnp.where(jnp.signbit(y), -a, a)


@atan2.defjvp
def _atan2_jvp(primals, tangents):
    (y, x), (dy, dx) = primals, tangents
    r2 = x * x + y * y
    ok = r2 > 0
    d = (x * dy - y * dx) / jnp.where(ok, r2, 1.0)
    return atan2(y, x), jnp.where(ok, d, 0.0)


def atan(x):
    """atan x in [-pi/2, pi/2] (module docstring), as atan2(x, 1)."""
    x = jnp.asarray(x, jnp.result_type(x, float))
    return atan2(x, jnp.ones_like(x))
