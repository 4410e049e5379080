"""Tests of the benchmark peers in jaxquad._peers (NumPy, Numba, SciPy) and of the
JAX core against them (default scenario: nonholonomic plant, helix, derived I&I)."""

import math
import sys

import numpy as np
import pytest

from jaxquad import _peers

PAPER = (5.0, 5.0, 0.5, 30.0, 7.0, 3.0)  # GAIN_ORDER
LAW2_FLYING = (5.0, 5.0, 3.0, 30.0, 7.0, 3.0)  # law 2 with more damping: flies 30 s
DT, T = 0.01, 2.0
N = round(T / DT)


def ou_wind(mean_speeds, seed, dt=DT, n=N, intensity=0.2, direction=math.pi / 2):
    """(B, n + 1, 3) mean wind plus first-order Gauss-Markov gusts (spec section 3)."""
    rng = np.random.default_rng(seed)
    out = []
    for w in mean_speeds:
        mean = np.array([w * math.cos(direction), w * math.sin(direction), 0.0])
        sigma = np.array([intensity * w, intensity * w, 0.5 * intensity * w])
        tau = np.array([15.0, 15.0, 2.0]) / max(w, 1.0)
        a = np.exp(-dt / tau)
        g = np.empty((n + 1, 3))
        g[0] = sigma * rng.standard_normal(3)
        for k in range(n):
            g[k + 1] = a * g[k] + sigma * np.sqrt(1 - a**2) * rng.standard_normal(3)
        out.append(mean + g)
    return np.stack(out)


def const_wind(vec, n=N):
    return np.broadcast_to(np.asarray(vec, dtype=float), (1, n + 1, 3)).copy()


@pytest.mark.parametrize("law,gains", [(1, PAPER), (2, LAW2_FLYING), (2, PAPER)])
def test_numpy_and_numba_agree(law, gains):
    pytest.importorskip("numba")
    wind = ou_wind([0.0, 1.0, 5.0, 10.0], seed=law)
    wind = np.concatenate([wind, const_wind((0.0, 300.0, 300.0))])  # one diverging flight
    a = _peers.numpy_evaluate(gains, wind, law=law, dt=DT, duration=T)
    b = _peers.numba_evaluate(gains, wind, law=law, dt=DT, duration=T)
    np.testing.assert_array_equal(a["diverged"], b["diverged"])
    assert a["diverged"].tolist() == [False] * 4 + [True]
    for key in ("ise", "ise_planar", "ise_heading"):
        assert a[key].shape == (5,)
        np.testing.assert_allclose(b[key], a[key], rtol=1e-9, atol=0)


@pytest.mark.parametrize("law,gains", [(1, PAPER), (2, LAW2_FLYING)])
def test_rk4_converges_to_solve_ivp(law, gains):
    """Constant (smooth) wind: tight DOP853 is the continuous closed loop."""
    dt = 0.0025
    wind = const_wind((1.0, 3.0, 0.2), n=round(T / dt))
    rk4 = _peers.numpy_evaluate(gains, wind, law=law, dt=dt, duration=T)["ise"][0]
    ref = _peers.scipy_solve_ivp_ise(
        gains, wind[0], law=law, dt=dt, duration=T, method="DOP853", rtol=1e-10, atol=1e-12
    )
    assert 1e-3 < ref < 1.0
    assert rk4 == pytest.approx(ref, rel=1e-6)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_divergence_is_flagged_and_isolated(backend):
    if backend == "numba":
        pytest.importorskip("numba")
    evaluate = getattr(_peers, f"{backend}_evaluate")
    healthy = ou_wind([0.0, 5.0], seed=7)
    wind = np.concatenate([healthy[:1], const_wind((300.0, 300.0, 0.0)), healthy[1:]])
    batch = evaluate(PAPER, wind, law=1, dt=DT, duration=T)
    assert batch["diverged"].tolist() == [False, True, False]
    for key in ("ise", "ise_planar", "ise_heading"):
        assert batch[key][1] == _peers.PENALTY
        assert np.all(np.isfinite(batch[key]))
    for i, j in ((0, 0), (2, 1)):
        alone = evaluate(PAPER, healthy[j : j + 1], law=1, dt=DT, duration=T)
        assert not alone["diverged"][0]
        for key in ("ise", "ise_planar", "ise_heading"):
            assert batch[key][i] == pytest.approx(alone[key][0], rel=1e-12)
            assert batch[key][i] < 1.0


def test_paper_law2_diverges_over_full_horizon_but_law1_flies():
    """Spec section 5: with the paper's gains law 2 diverges, law 1 flies (calm air)."""
    dt, dur = 0.01, 30.0
    wind = const_wind((0.0, 0.0, 0.0), n=round(dur / dt))
    if _peers.numba_available():
        ev = _peers.numba_evaluate
    else:
        ev = _peers.numpy_evaluate
    assert ev(PAPER, wind, law=2, dt=dt, duration=dur)["diverged"][0]
    r1 = ev(PAPER, wind, law=1, dt=dt, duration=dur)
    assert not r1["diverged"][0] and r1["ise"][0] < 0.01


def test_argument_checks():
    with pytest.raises(ValueError, match="wind_grid"):
        _peers.numpy_evaluate(PAPER, np.zeros((2, N, 3)), dt=DT, duration=T)
    with pytest.raises(ValueError, match="gains"):
        _peers.numpy_evaluate(PAPER[:5], np.zeros((1, N + 1, 3)), dt=DT, duration=T)
    with pytest.raises(ValueError, match="law"):
        _peers.numpy_evaluate(PAPER, np.zeros((1, N + 1, 3)), law=3, dt=DT, duration=T)
    with pytest.raises(ValueError, match="integer"):
        _peers.numpy_evaluate(PAPER, np.zeros((1, N + 1, 3)), dt=0.007, duration=T)
    assert isinstance(_peers.numba_available(), bool)


def test_numba_missing_raises_import_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)  # makes `import numba` fail
    monkeypatch.setattr(_peers, "_numba_kernel", _peers._numba_kernel.__wrapped__)
    assert not _peers.numba_available()
    with pytest.raises(ImportError, match="numba"):
        _peers.numba_evaluate(PAPER, np.zeros((1, N + 1, 3)), dt=DT, duration=T)


def test_vector_field_scalar_and_batched_agree():
    rng = np.random.default_rng(0)
    states = _peers.initial_state(4) + 0.1 * rng.standard_normal((_peers.N_STATE, 4))
    winds = rng.standard_normal((3, 4))
    for law in (1, 2):
        batched = _peers.vector_field(0.3, states, winds, PAPER, law)
        for b in range(4):
            single = _peers.vector_field(0.3, states[:, b], winds[:, b], PAPER, law)
            np.testing.assert_allclose(batched[:, b], single, rtol=1e-14, atol=1e-14)


# ---------------------------------------------------------------- vs the JAX core


@pytest.fixture
def x64():
    import jax

    old = jax.config.read("jax_enable_x64")
    jax.config.update("jax_enable_x64", True)
    yield jax
    jax.config.update("jax_enable_x64", old)


@pytest.mark.parametrize("law,gains", [(1, PAPER), (2, LAW2_FLYING), (2, PAPER)])
def test_jax_core_matches_numpy_peer(x64, law, gains):
    jax = x64
    try:
        import jaxquad
        from jaxquad import Config, Gains, evaluate, wind_batch, wind_grid  # noqa: F401
    except (ImportError, AttributeError) as exc:
        pytest.skip(f"JAX core not available yet: {exc}")

    cfg = jaxquad.Config(law=law, duration=T, dt=DT)
    winds = jaxquad.wind_batch([0.0, 1.0, 5.0, 10.0], [0, 1], turbulence=0.2)
    grids = np.asarray(jax.vmap(lambda w: jaxquad.wind_grid(w, cfg))(winds))
    assert grids.shape == (8, N + 1, 3) and grids.dtype == np.float64
    jax_gains = jaxquad.Gains(*(float(v) for v in gains))
    result = jaxquad.evaluate(jax_gains, cfg, winds)
    ours = _peers.numpy_evaluate(gains, grids, law=law, dt=DT, duration=T)
    if hasattr(result, "diverged"):
        np.testing.assert_array_equal(np.asarray(result.diverged), ours["diverged"])
    for key in ("ise", "ise_planar", "ise_heading"):
        if key == "ise" or hasattr(result, key):
            got = np.asarray(getattr(result, key), dtype=np.float64)
            np.testing.assert_allclose(got, ours[key], rtol=1e-6, err_msg=key)
