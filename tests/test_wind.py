"""Turbulence statistics against the spec's Ornstein-Uhlenbeck model (section 3)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq

W = 10.0
CFG = jq.Config(duration=400.0, dt=0.05)  # 8000 grid points per realisation
N_REAL = 24


@pytest.fixture(scope="module")
def gusts():
    winds = jq.wind_batch([W], range(N_REAL), turbulence=0.2)
    grids = jax.vmap(lambda w: jq.wind_grid(w, CFG))(winds)
    mean = np.array([0.0, W, 0.0])  # direction pi/2: along +Y
    return np.asarray(grids) - mean  # (R, N+1, 3)


def test_standard_deviations(gusts):
    """sigma_h = I_h W = 2 m/s on x and y, sigma_v = I_v W = 1 m/s on z. With the
    correlation times below, 24 x 400 s give >= 3000 independent samples per horizontal
    axis: the std's sampling error is about 1.3 %; assert 5 %."""
    std = gusts.reshape(-1, 3).std(axis=0)
    np.testing.assert_allclose(std, [2.0, 2.0, 1.0], rtol=0.05)


@pytest.mark.parametrize("axis, tau", [(0, 15.0 / W), (1, 15.0 / W), (2, 2.0 / W)])
def test_correlation_time(gusts, axis, tau):
    """Autocorrelation at lag tau is exp(-1) for an OU process with correlation time
    tau = L / max(W, 1); at lag 2 tau, exp(-2)."""
    g = gusts[:, :, axis]
    g = g - g.mean()
    for mult in (1, 2):
        lag = int(round(mult * tau / CFG.dt))
        rho = np.mean(g[:, :-lag] * g[:, lag:]) / np.mean(g * g)
        assert rho == pytest.approx(np.exp(-mult), abs=0.04), (axis, mult, rho)


def test_same_key_same_gusts_and_float32_agrees():
    cfg = jq.Config(duration=5.0, dt=0.01)
    a = jq.wind_grid(jq.Wind.create(5.0, seed=3), cfg)
    b = jq.wind_grid(jq.Wind.create(5.0, seed=3), cfg)
    c = jq.wind_grid(jq.Wind.create(5.0, seed=4), cfg)
    np.testing.assert_array_equal(a, b)
    assert np.abs(np.asarray(a - c)).max() > 0.1
    a32 = jq.wind_grid(jq.Wind.create(5.0, seed=3), cfg, jnp.float32)
    np.testing.assert_allclose(a32, a, rtol=1e-5, atol=1e-5)


def test_no_turbulence_is_the_mean_wind():
    cfg = jq.Config(duration=1.0, dt=0.01)
    grid = jq.wind_grid(jq.Wind.create(4.0, direction=0.3, turbulence=0.0), cfg)
    np.testing.assert_allclose(grid, np.tile([4 * np.cos(0.3), 4 * np.sin(0.3), 0.0], (101, 1)))


def test_wind_batch_order():
    w = jq.wind_batch([0.0, 5.0, 10.0], [7, 8])
    assert w.speed.tolist() == [0.0, 0.0, 5.0, 5.0, 10.0, 10.0]
    np.testing.assert_array_equal(w.key[1], jax.random.PRNGKey(8))
