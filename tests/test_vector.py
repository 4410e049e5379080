"""jaxquad._vector.unstack (docs/model.md §10): the same values and derivatives as index
reads, and a reverse pass without the pads that index reads transpose to."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._vector import split, unstack


def _field(read):
    """A small nonlinear map of a batch of 9-vectors, reading components with ``read``."""

    def f(v):
        a = read(v)
        return a[0] * jnp.sin(a[5]) + a[3] * a[7] ** 2 - a[8] / (1.0 + a[1] ** 2) + a[2] * a[4]

    return lambda x: jnp.sum(jax.vmap(f)(x))


def _index_reads(v):
    return tuple(v[i] for i in range(v.shape[0]))


X = np.random.default_rng(0).normal(size=(16, 9))


def test_unstack_equals_index_reads_bitwise():
    got = jax.jit(unstack)(jnp.asarray(X[0]))
    assert len(got) == 9 and all(g.shape == () for g in got)
    np.testing.assert_array_equal(np.array(got), X[0])
    assert unstack(jnp.zeros((0,))) == ()
    parts = split(jnp.arange(12.0), (3, 3, 6))
    assert [p.shape for p in parts] == [(3,), (3,), (6,)]
    np.testing.assert_array_equal(np.concatenate(parts), np.arange(12.0))


def test_unstack_gradient_matches_index_reads_and_finite_differences():
    g_split = jax.grad(_field(unstack))(X)
    g_index = jax.grad(_field(_index_reads))(X)
    np.testing.assert_allclose(g_split, g_index, rtol=1e-14, atol=0)
    f, h = _field(unstack), 1e-6
    e = np.zeros_like(X)
    for i, j in [(0, 0), (3, 5), (7, 8), (15, 1)]:
        e[:] = 0
        e[i, j] = h
        fd = (f(X + e) - f(X - e)) / (2 * h)
        np.testing.assert_allclose(g_split[i, j], fd, rtol=1e-7)


def test_unstack_transposes_without_pads():
    """The reverse pass of a function reading 9 components by index pads each cotangent to
    the full vector; through unstack it concatenates them once."""

    def pads(read):
        hlo = jax.jit(jax.grad(_field(read))).lower(X).as_text()
        return hlo.count("stablehlo.pad")

    assert pads(_index_reads) >= 5  # the reads this test exists to avoid
    assert pads(unstack) == 0
