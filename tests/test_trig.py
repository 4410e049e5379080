"""The branch-free trig of jaxquad._trig (docs/model.md §24) against NumPy, in ulps.

Float32 results are compared with NumPy's float64 value of the same float32 argument (the
correctly rounded answer to within 1e-16), float64 results with NumPy's float64 libm.
"""

import math
import pathlib
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad import _trig as T

DTYPES = (np.float32, np.float64)
BOUND = {np.float32: 2.0, np.float64: 4.0}  # ulp, the targets
LIMIT = T.REDUCTION_LIMIT

sincos = jax.jit(T.sincos)
atan2 = jax.jit(T.atan2)
atan = jax.jit(T.atan)


def ulps(got, ref, dtype):
    """|got - ref| in units of the spacing of ``dtype`` at ref (subnormal spacing at 0)."""
    ref = np.asarray(ref, np.float64)
    spacing = np.spacing(np.abs(ref).astype(dtype)).astype(np.float64)
    return np.abs(np.asarray(got, np.float64) - ref) / spacing


def reference(fn, *args):
    return fn(*(np.asarray(a, np.float64) for a in args))


def check_sincos(x, dtype):
    x = np.asarray(x, dtype)
    s, c = sincos(x)
    assert s.dtype == dtype and c.dtype == dtype
    us, uc = ulps(s, reference(np.sin, x), dtype), ulps(c, reference(np.cos, x), dtype)
    assert us.max() <= BOUND[dtype], (us.max(), x[np.argmax(us)])
    assert uc.max() <= BOUND[dtype], (uc.max(), x[np.argmax(uc)])


@pytest.mark.parametrize("dtype", DTYPES)
def test_sin_cos_dense_grids(dtype):
    check_sincos(np.linspace(-LIMIT, LIMIT, 1_000_001), dtype)
    check_sincos(np.linspace(-2 * np.pi, 2 * np.pi, 1_000_001), dtype)
    check_sincos(np.geomspace(1e-30, 1.0, 20_001) * np.array([[1.0], [-1.0]]), dtype)


@pytest.mark.parametrize("dtype", DTYPES)
def test_sin_cos_at_multiples_of_half_pi(dtype):
    """Where the reduction cancels most: the floats nearest k pi/2 and their neighbours,
    for every k the reduction covers, and either side of the quadrant boundaries
    (k + 1/2) pi/2."""
    k = np.arange(-4095, 4096, dtype=np.float64)
    near = np.concatenate([(k * np.pi / 2).astype(dtype), ((k + 0.5) * np.pi / 2).astype(dtype)])
    up, down = np.nextafter(near, dtype(np.inf)), np.nextafter(near, dtype(-np.inf))
    x = np.concatenate([near, up, down, np.nextafter(up, dtype(np.inf))])
    x = x[np.abs(x) <= LIMIT]
    check_sincos(x, dtype)


@pytest.mark.parametrize("dtype", DTYPES)
def test_signed_zeros_and_beyond_the_reduction(dtype):
    s, c = sincos(np.array([0.0, -0.0], dtype))
    assert np.array_equal(np.signbit(s), [False, True]) and np.all(np.asarray(c) == 1)
    # beyond REDUCTION_LIMIT: bounded and finite, the absolute error at the dtype's epsilon
    x = np.linspace(LIMIT, 1e6, 200_001).astype(dtype)
    s, c = sincos(x)
    eps = np.finfo(dtype).eps
    assert np.all(np.abs(s) <= 1) and np.all(np.abs(c) <= 1)
    assert np.abs(np.asarray(s, np.float64) - reference(np.sin, x)).max() <= eps
    assert np.abs(np.asarray(c, np.float64) - reference(np.cos, x)).max() <= eps
    assert np.all(np.isnan(np.asarray(sincos(np.array([np.nan, np.inf], dtype))[0])))


@pytest.mark.parametrize("dtype", DTYPES)
def test_atan2_four_quadrants_and_magnitudes(dtype):
    rng = np.random.default_rng(7)
    n = 1_000_000
    scale = rng.choice([1e-10, 1e-3, 1.0, 1e3, 1e10], size=(2, n))  # ratios stay normal
    y, x = (rng.standard_normal((2, n)) * scale).astype(dtype)
    got = atan2(y, x)
    assert got.dtype == dtype
    u = ulps(got, reference(np.arctan2, y, x), dtype)
    assert u.max() <= BOUND[dtype], (u.max(), y[np.argmax(u)], x[np.argmax(u)])
    # the octant boundaries |y| = |x| and the reduction threshold t = 0.66, each quadrant
    t = np.concatenate([np.linspace(0.6, 0.7, 100_001), np.linspace(0.99, 1.0, 10_001)])
    for sy, sx in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        yy, xx = (sy * t).astype(dtype), np.full_like(t, sx).astype(dtype)
        for a, b in ((yy, xx), (xx, yy)):
            assert ulps(atan2(a, b), reference(np.arctan2, a, b), dtype).max() <= BOUND[dtype]


@pytest.mark.parametrize("dtype", DTYPES)
def test_atan2_zeros_and_axes_as_numpy(dtype):
    v = np.array([0.0, -0.0, 1.0, -1.0, 3e-30], dtype)
    y, x = (a.ravel() for a in np.meshgrid(v, v))
    got, want = np.asarray(atan2(y, x)), np.arctan2(y, x)
    assert np.array_equal(np.signbit(got), np.signbit(want))
    assert ulps(got, want, dtype).max() <= BOUND[dtype]
    assert float(atan2(dtype(0), dtype(0))) == 0.0


@pytest.mark.parametrize("dtype", DTYPES)
def test_atan(dtype):
    x = np.concatenate([np.linspace(-50, 50, 400_001), np.geomspace(1e-30, 1e30, 20_001)])
    x = x.astype(dtype)
    assert ulps(atan(x), reference(np.arctan, x), dtype).max() <= BOUND[dtype]


def central_difference(f, x, h=1e-6):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_derivatives_against_finite_differences():
    rng = np.random.default_rng(3)
    x = rng.uniform(-20, 20, 64)
    for f in (T.sin, T.cos, T.atan):
        d = jax.vmap(jax.grad(f))(x)
        np.testing.assert_allclose(d, central_difference(f, x), rtol=1e-7, atol=1e-8)
    y, z = rng.standard_normal((2, 64))
    dy, dx = jax.vmap(jax.grad(T.atan2, argnums=(0, 1)))(y, z)
    np.testing.assert_allclose(dy, central_difference(lambda a: T.atan2(a, z), y), rtol=1e-6)
    np.testing.assert_allclose(dx, central_difference(lambda a: T.atan2(y, a), z), rtol=1e-6)
    # second derivatives, as the reference paths take them (jvp of jvp): d2 sin = -sin
    d2 = jax.vmap(jax.grad(jax.grad(T.sin)))(x)
    np.testing.assert_allclose(d2, -np.sin(x), atol=1e-15)


def test_derivatives_use_the_same_functions():
    """d sin = cos and d cos = -sin exactly (the rule calls sincos), d atan2 exact, and a
    finite zero derivative at atan2's origin."""
    x = jnp.linspace(-7.0, 7.0, 1001)
    s, c = T.sincos(x)
    assert np.array_equal(jax.vmap(jax.grad(T.sin))(x), c)
    assert np.array_equal(jax.vmap(jax.grad(T.cos))(x), -s)
    y, z = 0.3, -1.7
    dy, dx = jax.grad(T.atan2, argnums=(0, 1))(y, z)
    assert dy == pytest.approx(z / (y * y + z * z), rel=1e-15)
    assert dx == pytest.approx(-y / (y * y + z * z), rel=1e-15)
    assert jax.grad(T.atan2, argnums=(0, 1))(0.0, 0.0) == (0.0, 0.0)


def test_the_model_calls_no_libm_trig():
    """Every model module takes its trig from _trig: no jnp.sin/cos/arctan left in the
    package's modules (numpy's, on constants outside traced code, are allowed)."""
    src = pathlib.Path(T.__file__).parent
    pattern = re.compile(r"\bjnp\.(sin|cos|tan|arctan2?|sincos)\(")
    offenders = [
        f"{p.name}:{i}"
        for p in sorted(src.rglob("*.py"))
        if p.name != "_trig.py"
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert not offenders, offenders
    assert math.isclose(LIMIT, 4095 * math.pi / 2)
