"""sin, cos and atan2 as branch-free arithmetic, so that LLVM can vectorise a loop over flights.

numba lowers ``math.sin`` and friends to scalar libm calls, which stop LLVM's loop
vectoriser (numba's vector math library, SVML, is not installed here). These replacements
use only +, *, /, floor, compares and selects:

- sin and cos: Cody-Waite reduction by pi/2 (pi/2 split into three parts, the first two
  short enough that k * part is exact for |k| < 2**12, i.e. |x| < 6400 rad), then the
  minimax polynomials of fdlibm's ``__kernel_sin`` / ``__kernel_cos`` on [-pi/4, pi/4],
  the quadrant chosen by selects; about 1 ulp in float64;
- atan2: the argument reduced to t = min(|x|, |y|) / max(|x|, |y|) in [0, 1] and, above
  0.66, to (t - 1) / (t + 1), then the rational approximation of Cephes' ``atan``
  (relative error about 2e-16), the octant restored with pi/2 and pi split in two parts.

:func:`make_math` builds them for one dtype: every constant is cast to it, so a float32
kernel computes in float32 throughout (same code, float32 or float64).
"""

from __future__ import annotations

import math
from decimal import Decimal

import numba
import numpy as np

from jaxquad._trig import _ATAN_P, _ATAN_Q, _PI_2, _split
from jaxquad._trig import _COS64 as _COS
from jaxquad._trig import _SIN64 as _SIN

__all__ = ["make_math", "split_constant"]

# the constants and the Cody-Waite split are jaxquad's own (src/jaxquad/_trig.py): the same
# fdlibm/Cephes recipe, here compiled by numba
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - float64(pi/2)


def split_constant(value: Decimal, dtype, parts: int = 3, spare_bits: int = 12) -> tuple:
    """``value`` as ``parts`` numbers of ``dtype`` (jaxquad._trig's Cody-Waite split): k *
    part is exact for integers |k| < 2**spare_bits for all but the last part."""
    return tuple(dtype(v) for v in _split(value, dtype, parts, spare_bits))


def _horner(coefficients, F):
    """Constants of a polynomial, highest power first, in dtype F."""
    return tuple(F(c) for c in coefficients)


def make_math(dtype):
    """``(sincos, atan2)`` compiled for scalars of ``dtype`` (np.float32 or np.float64).

    ``sincos(x) -> (sin x, cos x)`` for |x| < 6400 rad; ``atan2(y, x)`` in [-pi, pi]
    (0 at the origin)."""
    F = np.dtype(dtype).type
    zero, half, one, two, four = F(0), F(0.5), F(1), F(2), F(4)
    p1, p2, p3 = split_constant(_PI_2, F)
    two_over_pi = F(2 / math.pi)
    s1, s2, s3, s4, s5, s6 = _horner(_SIN, F)
    c1, c2, c3, c4, c5, c6 = _horner(_COS, F)
    a0, a1, a2, a3, a4 = _horner(_ATAN_P, F)
    b0, b1, b2, b3, b4 = _horner(_ATAN_Q, F)
    big = F(0.66)
    pio4, pio2, pi = F(math.pi / 4), F(math.pi / 2), F(math.pi)
    lo4, lo2, lo1 = F(0.5 * _MOREBITS), F(_MOREBITS), F(2 * _MOREBITS)
    jit = numba.njit(inline="always", error_model="numpy", fastmath=False)

    @jit
    def sincos(x):
        k = np.floor(x * two_over_pi + half)
        r = ((x - k * p1) - k * p2) - k * p3  # |r| <= pi/4
        z = r * r
        s = r + r * z * (s1 + z * (s2 + z * (s3 + z * (s4 + z * (s5 + z * s6)))))
        c = one - (half * z - z * z * (c1 + z * (c2 + z * (c3 + z * (c4 + z * (c5 + z * c6))))))
        q = k - four * np.floor(k / four)  # quadrant 0..3
        odd = (q == one) | (q == F(3))
        sn = c if odd else s
        cs = s if odd else c
        sn = -sn if q >= two else sn
        cs = -cs if (q == one) | (q == two) else cs
        return sn, cs

    @jit
    def atan2(y, x):
        ax, ay = abs(x), abs(y)
        hi, lo = max(ax, ay), min(ax, ay)
        t = lo / (hi if hi > zero else one)  # in [0, 1]
        reduce = t > big
        u = (t - one) / (t + one) if reduce else t
        z = u * u
        num = z * ((((a0 * z + a1) * z + a2) * z + a3) * z + a4)
        den = ((((z + b0) * z + b1) * z + b2) * z + b3) * z + b4
        a = u + u * (num / den)
        a = (pio4 + (a + lo4)) if reduce else a
        a = ((pio2 - a) + lo2) if ay > ax else a
        a = ((pi - a) + lo1) if x < zero else a
        return -a if y < zero else a

    return sincos, atan2
