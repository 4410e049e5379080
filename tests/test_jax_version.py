"""Guard for the installed jax/jaxlib: the CPU miscompilation of jax-ml/jax issue 39103.

jax/jaxlib 0.10.2 compile a vmapped matrix-vector product followed by a reduction,
``jax.vmap(lambda row: jnp.sum((matrix @ row) ** 2))(x)``, into one XLA:CPU YNNPACK
fusion (dot + multiply + reduce) that returns wrong rows past the first 16384 (float64)
or 32768 (float32) for a batch of 3-vectors of up to about 43648 rows; eager dispatch and
0.10.1 are right. pyproject.toml excludes 0.10.2 for this reason; this test fails on a
jax that has the bug, whatever pip resolved. A few 3-vector matvecs: well under a second.
"""

import jax
import jax.numpy as jnp
import jaxlib
import numpy as np
import pytest

# (dtype, batch): the sizes, one row past the first wrong one of each dtype
SIZES = [(np.float64, 16_385), (np.float32, 32_769)]


def _rows(kind, n, dtype):
    if kind == "reproducer":  # the rows (i, 0, 0) and identity matrix
        i = np.arange(n, dtype=dtype)
        return np.stack([i, np.zeros_like(i), np.zeros_like(i)], axis=1), np.eye(3, dtype=dtype)
    rng = np.random.default_rng(39103)
    return rng.normal(size=(n, 3)).astype(dtype), rng.normal(size=(3, 3)).astype(dtype)


@pytest.mark.parametrize("kind", ["reproducer", "random"])
@pytest.mark.parametrize("dtype, n", SIZES, ids=["float64", "float32"])
def test_jit_vmapped_matvec_reduction_is_right(dtype, n, kind):
    x, m = _rows(kind, n, dtype)
    expected = ((x.astype(np.float64) @ m.astype(np.float64).T) ** 2).sum(axis=1)
    with jax.enable_x64(dtype == np.float64):
        matrix = jnp.asarray(m)

        def f(rows):
            return jax.vmap(lambda row: jnp.sum((matrix @ row) ** 2))(rows)

        xs = jnp.asarray(x)
        assert xs.dtype == dtype
        eager, jitted = np.asarray(f(xs)), np.asarray(jax.jit(f)(xs))
    scale = np.abs(expected).max()
    wrong = np.flatnonzero(np.abs(jitted - eager) > 1e-5 * scale)
    assert wrong.size == 0, (
        f"jax {jax.__version__} / jaxlib {jaxlib.__version__}: jit of a vmapped matvec + "
        f"reduction differs from eager on {wrong.size} of {n} rows (first {wrong[0]}) - the "
        "CPU miscompilation of jax-ml/jax issue 39103; install another jax (pyproject.toml "
        "excludes 0.10.2)"
    )
    np.testing.assert_allclose(eager, expected, rtol=1e-5, atol=1e-5 * scale)
