"""The benchmark peers (benchmarks.peers: NumPy, numba, SciPy) against each other and the
JAX core against them (default scenario: nonholonomic plant, helix, derived I&I)."""

import inspect
import math
import platform
import re

import jax
import numpy as np
import pytest

import jaxquad as jq
from benchmarks import peers
from benchmarks.peers import _common, _vecmath, numba_loop
from jaxquad._paths import helix

PAPER = (5.0, 5.0, 0.5, 30.0, 7.0, 3.0)  # GAIN_ORDER
LAW2_FLYING = (5.0, 5.0, 3.0, 30.0, 7.0, 3.0)  # law 2 with more damping: flies 30 s
DT, T = 0.01, 2.0
N = round(T / DT)
KEYS = peers.COST_KEYS


def ou_wind(mean_speeds, seed, dt=DT, n=N, intensity=0.2, direction=math.pi / 2):
    """(B, n + 1, 3) mean wind plus first-order Gauss-Markov gusts (docs/model.md §3)."""
    rng = np.random.default_rng(seed)
    out = []
    for w in mean_speeds:
        mean = np.array([w * math.cos(direction), w * math.sin(direction), 0.0])
        sigma = np.array([intensity * w, intensity * w, 0.5 * intensity * w])
        a = np.exp(-dt / (np.array([15.0, 15.0, 2.0]) / max(w, 1.0)))
        g = np.empty((n + 1, 3))
        g[0] = sigma * rng.standard_normal(3)
        for k in range(n):
            g[k + 1] = a * g[k] + sigma * np.sqrt(1 - a**2) * rng.standard_normal(3)
        out.append(mean + g)
    return np.stack(out)


def const_wind(vec, n=N):
    return np.broadcast_to(np.asarray(vec, dtype=float), (1, n + 1, 3)).copy()


def fast(gains, grid, dtype=np.float64, **kw):
    """The fast numba peer on a (B, N + 1, 3) grid."""
    return peers.numba_evaluate(gains, peers.time_major(grid, dtype), **kw)


EVALUATE = {"numpy": peers.numpy_evaluate, "numba-scalar": peers.numba_scalar_evaluate}
EVALUATE["numba"] = fast


def test_constants_are_the_core_defaults():
    """The peers hard-code the default scenario; it must be jaxquad's Config()."""
    cfg = jq.Config()
    c = _common
    assert (c.MASS, c.IY, c.IZ, c.GRAV) == (cfg.mass, cfg.iy, cfg.iz, cfg.gravity)
    assert (c.DRAG_X, c.DRAG_Z) == (cfg.drag_x, cfg.drag_z) and cfg.drag_y == cfg.drag_x
    assert (c.OMEGA_F, c.V_MIN, c.COS_FLOOR) == (cfg.filter_bandwidth, cfg.v_min, cfg.cos_floor)
    assert (c.KP_Z, c.KD_Z, c.KP_PSI, c.KD_PSI) == (cfg.kp_z, cfg.kd_z, cfg.kp_psi, cfg.kd_psi)
    assert (c.THRUST_MIN_G, c.THRUST_MAX_G) == (cfg.thrust_min_g, cfg.thrust_max_g)
    assert (c.MAX_POS_ERR, c.MAX_THETA) == (cfg.max_position_error, cfg.max_tilt)
    assert c.PENALTY == cfg.penalty and c.HEADING_PENALTY == math.pi**2
    scenario = (cfg.plant, cfg.wind_coupling, cfg.path, cfg.ii_form, cfg.law2_start, cfg.start)
    assert scenario == ("nonholonomic", "along-heading", "helix", "derived", "reference", "hover")
    assert (cfg.actuators, cfg.control, cfg.altitude_ki) == ("ideal", "continuous", 0.0)
    assert (cfg.mass_scale, cfg.drag_scale, cfg.initial_offset) == (1.0, 1.0, (0.0, 0.0, 0.0))
    d = {k: p.default for k, p in inspect.signature(helix).parameters.items() if k != "t"}
    assert (c.HELIX_R, c.HELIX_W, c.HELIX_Z0, c.HELIX_C) == (
        d["radius"], d["omega"], d["z0"], d["climb"],
    )  # fmt: skip
    assert peers.GAIN_ORDER == jq.Gains._fields


@pytest.mark.parametrize(
    "law,gains",
    [(1, PAPER), pytest.param(2, LAW2_FLYING, marks=pytest.mark.slow),
     pytest.param(2, PAPER, marks=pytest.mark.slow)],
)  # fmt: skip
@pytest.mark.slow
def test_peers_agree_with_each_other(law, gains):
    wind = ou_wind([0.0, 1.0, 5.0, 10.0], seed=law)
    wind = np.concatenate([wind, const_wind((0.0, 300.0, 300.0))])  # one diverging flight
    ref = peers.numpy_evaluate(gains, wind, law=law, dt=DT, duration=T)
    assert ref["diverged"].tolist() == [False] * 4 + [True]
    for name in ("numba-scalar", "numba"):
        got = EVALUATE[name](gains, wind, law=law, dt=DT, duration=T)
        np.testing.assert_array_equal(got["diverged"], ref["diverged"])
        for key in KEYS:
            assert got[key].shape == (5,)
            np.testing.assert_allclose(got[key], ref[key], rtol=1e-12, atol=0, err_msg=name)


@pytest.mark.parametrize("law,gains", [(1, PAPER), (2, LAW2_FLYING)])
def test_rk4_converges_to_solve_ivp(law, gains):
    """Constant (smooth) wind: tight DOP853 is the continuous closed loop."""
    dt = 0.0025
    wind = const_wind((1.0, 3.0, 0.2), n=round(T / dt))
    rk4 = peers.numpy_evaluate(gains, wind, law=law, dt=dt, duration=T)["ise"][0]
    ref = peers.scipy_solve_ivp_ise(
        gains, wind[0], law=law, dt=dt, duration=T, method="DOP853", rtol=1e-10, atol=1e-12
    )
    assert 1e-3 < ref < 1.0
    assert rk4 == pytest.approx(ref, rel=1e-6)


@pytest.mark.parametrize("name", ["numpy", "numba-scalar", "numba"])
def test_divergence_is_flagged_and_isolated(name):
    evaluate = EVALUATE[name]
    healthy = ou_wind([0.0, 5.0], seed=7)
    wind = np.concatenate([healthy[:1], const_wind((300.0, 300.0, 0.0)), healthy[1:]])
    batch = evaluate(PAPER, wind, law=1, dt=DT, duration=T)
    assert batch["diverged"].tolist() == [False, True, False]
    assert batch["ise"][1] == batch["ise_planar"][1] == peers.PENALTY == 1e4
    assert batch["ise_heading"][1] == peers.HEADING_PENALTY == math.pi**2
    for i, j in ((0, 0), (2, 1)):
        alone = evaluate(PAPER, healthy[j : j + 1], law=1, dt=DT, duration=T)
        assert not alone["diverged"][0]
        for key in KEYS:
            assert batch[key][i] == pytest.approx(alone[key][0], rel=1e-12)
            assert batch[key][i] < 1.0


def test_paper_law2_diverges_over_full_horizon_but_law1_flies():
    """docs/model.md §5: with the paper's gains law 2 diverges, law 1 flies (calm air)."""
    dt, dur = 0.01, 30.0
    wind = const_wind((0.0, 0.0, 0.0), n=round(dur / dt))
    assert peers.numba_scalar_evaluate(PAPER, wind, law=2, dt=dt, duration=dur)["diverged"][0]
    r1 = peers.numba_scalar_evaluate(PAPER, wind, law=1, dt=dt, duration=dur)
    assert not r1["diverged"][0] and r1["ise"][0] < 0.01


def test_argument_checks():
    good = np.zeros((1, N + 1, 3))
    with pytest.raises(ValueError, match="wind_grid"):
        peers.numpy_evaluate(PAPER, np.zeros((2, N, 3)), dt=DT, duration=T)
    with pytest.raises(ValueError, match="gains"):
        peers.numpy_evaluate(PAPER[:5], good, dt=DT, duration=T)
    with pytest.raises(ValueError, match="law"):
        peers.numpy_evaluate(PAPER, good, law=3, dt=DT, duration=T)
    with pytest.raises(ValueError, match="integer"):
        peers.numpy_evaluate(PAPER, good, dt=0.007, duration=T)
    tm = peers.time_major(good)
    assert tm.shape == (N + 1, 3, 1) and tm.flags.c_contiguous
    with pytest.raises(ValueError, match="float32 or float64"):
        peers.numba_evaluate(PAPER, tm.astype(np.float16), dt=DT, duration=T)
    with pytest.raises(ValueError, match=r"\(201, 3, B\)"):
        peers.numba_evaluate(PAPER, good, dt=DT, duration=T)  # the peers' layout, not time-major
    with pytest.raises(ValueError, match="chunk"):
        peers.numba_evaluate(PAPER, tm, dt=DT, duration=T, chunk=5)


def test_vector_field_scalar_and_batched_agree():
    rng = np.random.default_rng(0)
    states = peers.initial_state(4) + 0.1 * rng.standard_normal((peers.N_STATE, 4))
    winds = rng.standard_normal((3, 4))
    for law in (1, 2):
        batched = peers.vector_field(0.3, states, winds, PAPER, law)
        for b in range(4):
            single = peers.vector_field(0.3, states[:, b], winds[:, b], PAPER, law)
            np.testing.assert_allclose(batched[:, b], single, rtol=1e-14, atol=1e-14)


# ---------------------------------------------------------------- the fast peer's pieces


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_branch_free_math_is_accurate_to_about_an_ulp(dtype):
    import numba

    sincos, atan2 = _vecmath.make_math(dtype)

    @numba.njit
    def run(x, y, s, c, a):
        for i in range(x.size):
            s[i], c[i] = sincos(x[i])
            a[i] = atan2(y[i], x[i])

    rng = np.random.default_rng(1)
    quarter = np.arange(-60, 61) * (np.pi / 4)  # octant and quadrant boundaries
    x = np.concatenate([rng.uniform(-40, 40, 20000), quarter, [0.0, -0.0]]).astype(dtype)
    y = np.concatenate([rng.standard_normal(20000), np.sin(quarter), [0.0, 1.0]]).astype(dtype)
    s, c, a = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    run(x, y, s, c, a)
    xd, yd = x.astype(np.float64), y.astype(np.float64)
    ulp = np.finfo(dtype).eps
    for got, ref in ((s, np.sin(xd)), (c, np.cos(xd)), (a, np.arctan2(yd, xd))):
        err = np.abs(got - ref) / np.maximum(np.abs(ref), 0.25)  # absolute near zeros
        assert err.max() < 3 * ulp
    assert a[-2] == 0.0 and a[-1] == dtype(np.pi / 2)  # atan2(0, 0) = 0, atan2(1, -0)
    assert s.dtype == c.dtype == a.dtype == dtype


def test_cody_waite_parts_sum_to_half_pi_and_scale_exactly():
    from fractions import Fraction

    for dtype in (np.float32, np.float64):
        parts = _vecmath.split_constant(_vecmath._PI_2, dtype)
        total = sum(Fraction(float(p)) for p in parts)
        assert abs(float(total - Fraction(str(_vecmath._PI_2)))) < np.finfo(dtype).eps ** 2
        for p in parts[:2]:  # k * part exact for |k| < 2**12
            assert Fraction(float(p * dtype(4095))) == 4095 * Fraction(float(p))


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86 assembly")
def test_fast_kernel_is_vectorised_across_flights():
    """The field loop compiles to packed (SIMD) square roots and divisions, not scalar ones."""
    fast(PAPER, np.zeros((8, 3, 3)), law=1, dt=DT, duration=2 * DT)
    asm = "\n".join(numba_loop._kernel("float64", 1, 8).inspect_asm().values())
    assert re.search(r"vsqrtpd\s+%[yz]mm", asm) and re.search(r"vdivpd\s+%[yz]mm", asm)
    assert not re.search(r"vsqrtsd", asm)


@pytest.mark.slow
def test_fast_peer_float32_runs_in_float32():
    """The same kernel in float32: close to float64, but not float64 in disguise."""
    wind = ou_wind([1.0, 5.0, 10.0], seed=3)
    a = fast(PAPER, wind, np.float32, law=1, dt=DT, duration=T)
    b = fast(PAPER, wind, np.float64, law=1, dt=DT, duration=T)
    r = np.abs(a["ise"] - b["ise"]) / b["ise"]
    assert 1e-9 < r.max() < 1e-4


@pytest.mark.slow
def test_fast_peer_chunks_give_the_same_flights():
    """A partial chunk (padding) and either chunk size fly each flight the same."""
    wind = ou_wind([0.0, 1.0, 5.0, 10.0, 3.0, 2.0, 7.0, 4.0, 6.0, 8.0], seed=5)
    a = fast(PAPER, wind, law=1, dt=DT, duration=T, chunk=8)
    b = fast(PAPER, wind, law=1, dt=DT, duration=T, chunk=64)
    for key in KEYS:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-14, atol=0)


# ---------------------------------------------------------------- vs the JAX core


def core_and_grids(law, gains):
    """jaxquad.evaluate (float64) of 8 gusty flights and one that diverges (300 m/s mean
    wind along the initial heading), and the wind grids the core flew."""
    cfg = jq.Config(law=law, duration=T, dt=DT)
    winds = jq.wind_batch([0.0, 1.0, 5.0, 10.0, 300.0], [0, 1], turbulence=0.2, direction=0.0)
    grids = np.asarray(jax.vmap(lambda w: jq.wind_grid(w, cfg))(winds))
    assert grids.shape == (10, N + 1, 3) and grids.dtype == np.float64
    res = jq.evaluate(jq.Gains(*(float(v) for v in gains)), cfg, winds)
    assert np.asarray(res.diverged).tolist() == [False] * 8 + [True] * 2
    return res, grids


def assert_matches_core(ours, core, rtol):
    np.testing.assert_array_equal(np.asarray(core.diverged), ours["diverged"])
    for key in KEYS:
        got = np.asarray(getattr(core, key), dtype=np.float64)
        np.testing.assert_allclose(ours[key], got, rtol=rtol, atol=0, err_msg=key)
    assert np.all(ours["ise"][-2:] == 1e4) and np.all(ours["ise_heading"][-2:] == math.pi**2)


@pytest.mark.parametrize(
    "law,gains",
    [(1, PAPER), (2, LAW2_FLYING), pytest.param(2, PAPER, marks=pytest.mark.slow)],
)
def test_jax_core_matches_numpy_peer(law, gains):
    core, grids = core_and_grids(law, gains)
    assert_matches_core(peers.numpy_evaluate(gains, grids, law=law, dt=DT, duration=T), core, 1e-12)


@pytest.mark.parametrize(
    "law,gains", [(1, PAPER), pytest.param(2, LAW2_FLYING, marks=pytest.mark.slow)]
)
def test_fast_numba_peer_matches_core_to_1e_12(law, gains):
    """The fast peer (float64) flies the core's loop: turbulence on, one diverging flight."""
    core, grids = core_and_grids(law, gains)
    assert_matches_core(fast(gains, grids, law=law, dt=DT, duration=T), core, 1e-12)
