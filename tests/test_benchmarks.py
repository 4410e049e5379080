"""The benchmarks' peers: each flies jaxquad's flights, the ISE within a stated tolerance,
so the timings compare the same work. The JAX peers' tests run only where diffrax is
installed (.venv-peers)."""

import importlib.util
import inspect

import jax
import numpy as np
import pytest

import jaxquad as jq
from benchmarks import _util, peers
from benchmarks.peers import numba_loop, numpy_loop

T = 0.5  # short flights: every compile of a scan costs seconds
needs = {name: pytest.mark.skipif(importlib.util.find_spec(name) is None,
                                  reason=f"{name} not installed (the peers extra)")
         for name in ("diffrax", "crazyflow")}  # fmt: skip


# ------------------------------------------------------------------ (a) the peers' agreement


def test_peer_constants_are_jaxquads_defaults():
    """The NumPy and numba peers spell out Config()'s constants: they must be its values."""
    from jaxquad._paths import helix

    cfg = jq.Config()
    assert (peers.MASS, peers.IY, peers.IZ, peers.GRAV) == (cfg.mass, cfg.iy, cfg.iz, cfg.gravity)
    assert (peers.DRAG_X, peers.DRAG_Z) == (cfg.drag_x, cfg.drag_z) and cfg.drag_y == cfg.drag_x
    assert (peers.OMEGA_F, peers.V_MIN) == (cfg.filter_bandwidth, cfg.v_min)
    assert (peers.KP_Z, peers.KD_Z, peers.KP_PSI, peers.KD_PSI) == (
        cfg.kp_z, cfg.kd_z, cfg.kp_psi, cfg.kd_psi)  # fmt: skip
    assert (peers.COS_FLOOR, peers.THRUST_MIN_G, peers.THRUST_MAX_G) == (
        cfg.cos_floor, cfg.thrust_min_g, cfg.thrust_max_g)  # fmt: skip
    assert (peers.MAX_POS_ERR, peers.MAX_THETA, peers.PENALTY) == (
        cfg.max_position_error, cfg.max_tilt, cfg.penalty)  # fmt: skip
    assert (cfg.plant, cfg.wind_coupling, cfg.path, cfg.ii_form, cfg.law2_start, cfg.start) == (
        "nonholonomic", "along-heading", "helix", "derived", "reference", "hover")  # fmt: skip
    assert (cfg.actuators, cfg.control, cfg.altitude_ki) == ("ideal", "continuous", 0.0)
    d = {k: p.default for k, p in inspect.signature(helix).parameters.items() if k != "t"}
    assert (peers.HELIX_R, peers.HELIX_W, peers.HELIX_Z0, peers.HELIX_C) == (
        d["radius"], d["omega"], d["z0"], d["climb"])  # fmt: skip
    assert peers.GAIN_ORDER == jq.Gains._fields


def _core(law):
    """jaxquad.evaluate (float64) of 8 gusty flights and 2 that diverge (300 m/s mean wind
    along the initial heading), and the (B, N + 1, 3) wind grids it flew."""
    cfg = jq.Config(law=law, duration=T)
    winds = jq.wind_batch([0.0, 1.0, 5.0, 10.0, 300.0], [0, 1], turbulence=0.2, direction=0.0)
    res = jq.evaluate(_util.gains_for(law, np.float64), cfg, winds)
    assert np.asarray(res.diverged).tolist() == [False] * 8 + [True] * 2
    return res, _util.wind_grids(winds, cfg), {"law": law, "dt": cfg.dt, "duration": T}


def _assert_matches(ours, core, rtol):
    np.testing.assert_array_equal(ours["diverged"], np.asarray(core.diverged))
    for key in peers.COST_KEYS:
        want = np.asarray(getattr(core, key), np.float64)
        np.testing.assert_allclose(ours[key], want, rtol=rtol, atol=0, err_msg=key)


@pytest.mark.parametrize("law", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_numpy_and_numba_peers_fly_jaxquads_flights(law):
    """float64: the NumPy and fast numba peers give jaxquad's three ISE to 1e-12 relative
    and its divergence flags (two flights diverge); the float32 numba peer is within 1e-4
    but not float64 in disguise (above 1e-9)."""
    core, grids, kw = _core(law)
    g = _util.LAW2_GAINS if law == 2 else _util.PAPER_GAINS
    _assert_matches(numpy_loop.evaluate(g, grids, **kw), core, 1e-12)
    _assert_matches(numba_loop.evaluate(g, numba_loop.time_major(grids), **kw), core, 1e-12)
    f32 = numba_loop.evaluate(g, numba_loop.time_major(grids, np.float32), **kw)
    rel = np.abs(f32["ise"][:8] / np.asarray(core.ise)[:8] - 1)
    assert 1e-9 < rel.max() < 1e-4 and f32["diverged"].tolist() == [False] * 8 + [True] * 2


def test_scipy_peer_converges_to_the_rk4_loop():
    """solve_ivp (DOP853, rtol 1e-10) on the peers' field in a constant (smooth) wind: the
    continuous loop, which RK4 at dt = 2.5 ms matches to 1e-6 relative."""
    dt, n = 0.0025, round(2.0 / 0.0025)
    wind = np.broadcast_to(np.asarray([1.0, 3.0, 0.2]), (1, n + 1, 3)).copy()
    kw = {"law": 1, "dt": dt, "duration": 2.0}
    rk4 = numpy_loop.evaluate(_util.PAPER_GAINS, wind, **kw)["ise"][0]
    ref = numpy_loop.solve_ivp_ise(_util.PAPER_GAINS, wind[0], method="DOP853", rtol=1e-10,
                                   atol=1e-12, **kw)  # fmt: skip
    assert 1e-3 < ref < 1.0 and rk4 == pytest.approx(ref, rel=1e-6)


@needs["diffrax"]
@pytest.mark.parametrize("law", [1, 2])
def test_diffrax_rk4_reproduces_jaxquads_trajectory(law):
    """diffrax's RK4 on jaxquad's own field: jaxquad's positions to 1e-11 m and ISE to 1e-12
    relative in float64; another gust seed differs by more than 1e-6 (the test discriminates)."""
    from benchmarks.peers import diffrax_loop

    cfg, g = jq.Config(law=law, duration=2.0), _util.gains_for(2, np.float64)
    ts = jax.numpy.arange(cfg.n_steps + 1, dtype=float) * cfg.dt
    tr = jq.rollout(g, cfg, jq.Wind.create(5.0, turbulence=0.2, seed=3))
    solve = jax.jit(lambda w: diffrax_loop.solve_one(g, cfg, w, ts=ts))
    ise, sol = solve(jq.Wind.create(5.0, turbulence=0.2, seed=3))
    assert int(sol.stats["num_accepted_steps"]) == cfg.n_steps and not bool(tr.diverged)
    np.testing.assert_allclose(np.asarray(sol.ys[:, :3]), tr.position, rtol=0, atol=1e-11)
    assert abs(float(ise) / float(tr.ise) - 1) < 1e-12
    other, _ = solve(jq.Wind.create(5.0, turbulence=0.2, seed=4))
    assert abs(float(other) / float(tr.ise) - 1) > 1e-6


@needs["diffrax"]
def test_diffrax_batch_matches_evaluate_and_tsit5_is_close():
    """The timed batch function: RK4 gives evaluate's ISE to 1e-11; adaptive Tsit5 (rtol
    1e-8) the continuous loop, within 1e-6 of RK4 at 5 ms."""
    from benchmarks.peers import diffrax_loop

    cfg, g, winds = jq.Config(duration=1.0), _util.gains_for(1, np.float64), _util.bench_winds(4)
    ref = np.asarray(jq.evaluate(g, cfg, winds).ise)
    ise, steps = diffrax_loop.make_evaluate(cfg, "rk4")(g, winds)
    np.testing.assert_allclose(np.asarray(ise), ref, rtol=1e-11)
    assert np.all(np.asarray(steps) == cfg.n_steps)
    ise5, _ = diffrax_loop.make_evaluate(cfg, "tsit5", 1e-8, 1e-11)(g, winds)
    np.testing.assert_allclose(np.asarray(ise5), ref, rtol=1e-6)
