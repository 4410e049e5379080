"""The benchmarks (``python -m benchmarks``): (a) each peer flies jaxquad's flights, the ISE
within a stated tolerance, so the timings compare the same work; (b) the entry point's
arguments, and each subcommand's smallest run. Timings are never asserted. The JAX peers'
tests run only where diffrax / crazyflow are installed (.venv-peers)."""

import importlib.util
import inspect
import json
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxquad as jq
from benchmarks import _util, peers
from benchmarks.__main__ import main
from benchmarks.peers import numba_loop, numpy_loop

ROOT = Path(__file__).resolve().parents[1]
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


@pytest.mark.slow
@needs["crazyflow"]
def test_crazyflow_peer_tracks_the_helix(tmp_path):
    """crazyflow's cascade (its own process: SCIPY_ARRAY_API before SciPy) ends within 0.5 m
    of p_ref(T) after 4 s in the benchmark's winds (calm air: about 0.09 m)."""
    out = tmp_path / "jp.json"
    cmd = [
        sys.executable,
        "-m",
        "benchmarks",
        "jax-peers",
        "--peers",
        "crazyflow",
        "--batch",
        "8",
        "--duration",
        "4",
        "--rounds",
        "1",
        "--best-of",
        "1",
        "--no-hlo",
        "--out",
        str(out),
    ]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, timeout=900)  # fmt: skip
    check = json.loads(out.read_text())["checks"]["crazyflow"]
    assert check["distance_to_p_ref_T_max_m"] < 0.5


# ------------------------------------------------------------ (b) the entry point's arguments


@pytest.mark.parametrize(
    "argv",
    [[], ["bench"], ["throughput", "--batch", "0"], ["throughput", "--duration", "0.007"],
     ["throughput", "--peers", "matlab"], ["throughput", "--dtypes", "float16"],
     ["throughput", "--loops", "nope"], ["throughput", "--rounds", "x"],
     ["jax-peers", "--batch", "3", "--devices", "2"], ["jax-peers", "--dtype", "float16"],
     ["profile", "--scenario", "moon"], ["profile", "--law", "3"], ["profile", "--job", "x"],
     ["profile", "--steps", "0"], ["digest", "--save", "x.txt"], ["digest", "--compare", "no.npz"],
     ["digest", "--rtol", "1e-6"], ["gpu", "--batches", "1,0"], ["gpu", "--wheels", "/nope"],
     ["throughput", "--no-such-flag"], ["tracking", "--law", "3"],
     ["tracking", "--set", "nope=1"], ["tracking", "--seeds", "x"]],
)  # fmt: skip
def test_bad_arguments_are_one_line_and_exit_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("python -m benchmarks: "), err


@pytest.mark.parametrize("sub", ["throughput", "jax-peers", "profile", "digest", "gpu"])
def test_help_of_each_subcommand(sub, capsys):
    with pytest.raises(SystemExit) as e:
        main([sub, "--help"])
    assert e.value.code == 0 and f"python -m benchmarks {sub}" in capsys.readouterr().out


def test_entry_point_runs_from_a_checkout():
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 0 and all(s in proc.stdout for s in ("throughput", "digest", "gpu"))


# batch 10 of 0.5 s flights: the shapes _core compiled (jit reuses its float64 loop)
TINY = ["--batch", "10", "--duration", str(T), "--rounds", "2", "--best-of", "1", "--devices", "1"]


def test_throughput_smallest_run(tmp_path, capsys):
    out = tmp_path / "bench.json"
    argv = ["throughput", *TINY, "--loops", "default", "--dtypes", "float64", "--peers",
            "numba,numpy", "--grad", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "jaxquad default / numba float64" in text and "default float64 grad" in text
    data = json.loads(out.read_text())
    assert data["command"] == ["python -m benchmarks", *argv] and data["machine"]["cores"] >= 1
    assert {(r["impl"], r["dtype"]) for r in data["rows"]} == {
        ("jaxquad default", "float64"), ("numba", "float64"), ("numpy", "float64")}  # fmt: skip
    assert all(len(r["per_round"]) == 2 and r["diverged"] == 0 for r in data["rows"])
    assert max(data["agreement"].values()) < 1e-12  # the same flights, to rounding
    (q,) = [q for q in data["ratios"] if q["of"] == "jaxquad default / numba"]
    assert q["median"] == pytest.approx(np.median(q["per_round"]))
    (g,) = data["grad"]
    assert g["grad_over_forward"] > 0 and g["xla_temp_bytes"] >= 0


def test_digest_saves_and_compares(tmp_path, capsys):
    npz = tmp_path / "a.npz"
    small = ["digest", "--batch", "10", "--duration", str(T), "--cases", "paper-law1",
             "--dtypes", "float64"]  # fmt: skip
    assert main([*small, "--save", str(npz)]) == 0
    assert "float64.paper-law1               ISE sha256" in capsys.readouterr().out
    assert main([*small, "--compare", str(npz), "--rtol", "1e-12"]) == 0
    assert "paper-law1               bitwise equal" in capsys.readouterr().out
    with np.load(npz) as f:
        arrays = {k: f[k] for k in f.files}
    arrays["float64.paper-law1"] = arrays["float64.paper-law1"] * (1 + 1e-6)
    np.savez(npz, **arrays)
    assert main([*small, "--compare", str(npz), "--rtol", "1e-9"]) == 1
    out = capsys.readouterr().out
    assert "max relative difference 1.000e-06 (10 of 10 values differ)" in out and "OVER" in out
    assert main([*small[:2], "3", *small[3:], "--compare", str(npz)]) == 2  # another batch


def test_profile_smallest_run():
    """Its own process: the profiler's trace flag must be set before JAX starts."""
    cmd = [sys.executable, "-m", "benchmarks", "profile", "--batch", "4", "--steps", "128",
           "--top", "3"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "kernels per step" in proc.stdout and "(once per step)" in proc.stdout
    assert "us per step in kernels" in proc.stdout


@pytest.mark.slow
def test_profile_of_the_flight_jobs_objective():
    cmd = [sys.executable, "-m", "benchmarks", "profile", "--job", "flight", "--steps", "32",
           "--no-trace", "--grad"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "population objective" in proc.stdout and "value_and_grad(single)" in proc.stdout


def test_jax_peers_says_when_no_peer_is_installed(monkeypatch, capsys):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    assert main(["jax-peers", *TINY]) == 1
    assert "no JAX peer installed here, nothing timed" in capsys.readouterr().err


@needs["diffrax"]
def test_jax_peers_smallest_run(tmp_path, capsys):
    out = tmp_path / "jp.json"
    assert main(["jax-peers", *TINY, "--peers", "diffrax", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert [r["impl"] for r in data["rows"]] == [
        "jaxquad default", "jaxquad flight-rigid-body", "diffrax rk4"]  # fmt: skip
    assert data["checks"]["diffrax rk4"]["ise_rel_max"] < 1e-4  # float32, two integrators
    assert "jaxquad default / diffrax rk4" in capsys.readouterr().out


def test_gpu_says_when_there_is_no_gpu(capsys):
    if jax.default_backend() == "gpu":
        pytest.skip("a GPU is here")
    assert main(["gpu", "--batches", "4"]) == 1
    assert capsys.readouterr().err.startswith("gpu: JAX sees no GPU")


def test_gpu_smallest_run_on_the_cpu(tmp_path, capsys):
    argv = ["gpu", "--allow-cpu", "--batches", "10", "--duration", str(T), "--rounds", "1",
            "--best-of", "1", "--loops", "default", "--dtypes", "float64", "--no-grad",
            "--out-dir", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    assert "jaxquad default" in capsys.readouterr().out
    assert json.loads((tmp_path / "gpu-B10.json").read_text())["rows"][0]["batch"] == 10
