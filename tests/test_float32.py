"""The default float32 path, in-process: conftest.py turns x64 on for the suite, and this
module turns it off for its own computations, as a user's process runs by default."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq

CFG = jq.Config(duration=2.0, dt=0.01)


@pytest.fixture(scope="module")
def flights():
    """The same flights in float32 (x64 off, default dtypes) and in float64."""
    with jax.enable_x64(False):
        gains = jq.Gains.paper()
        winds = jq.wind_batch([0.0, 5.0], [0, 1])
        c32 = jax.device_get(jq.evaluate(gains, CFG, winds))
        tr32 = jax.device_get(jq.rollout(gains, CFG, jq.Wind.create(5.0, seed=1)))
    c64 = jq.evaluate(jq.Gains.paper(jnp.float64), CFG, jq.wind_batch([0.0, 5.0], [0, 1]))
    return c32, tr32, c64


def test_default_dtype_is_float32(flights):
    c32, tr32, _ = flights
    assert c32.ise.dtype == np.float32 and tr32.position.dtype == np.float32
    assert tr32.ise.dtype == np.float32


def test_float32_agrees_with_float64(flights):
    """Same gusts in both precisions (docs/model.md §22, item 11): the ISE agrees to float32
    accumulation error over 200 steps."""
    c32, tr32, c64 = flights
    np.testing.assert_allclose(c32.ise, np.asarray(c64.ise), rtol=2e-4)
    assert float(tr32.ise) == pytest.approx(float(c32.ise[3]), rel=1e-6)
    assert not np.any(c32.diverged)
