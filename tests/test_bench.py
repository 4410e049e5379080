"""The benchmark's agreement checks really compare implementations, and a tiny run writes a
parseable bench.json with the expected keys. Timings are never asserted."""

import json

import numpy as np
import pytest

import jaxquad as jq
from jaxquad import _peers, bench

TINY = dict(duration=1.0, dt=0.01)


def _gains64(law=1):
    return bench.gains_for(law, "flying", np.float64)


@pytest.mark.parametrize("law", [1, 2])
def test_check_agreement_passes_on_the_real_peers(law):
    cfg = jq.Config(law=law, **TINY)
    peers = ("numpy", "numba") if _peers.numba_available() else ("numpy",)
    res = bench.check_agreement(cfg, _gains64(law), 2, peers)
    assert res["passed"] and res["n_flights"] == 2
    for name in peers:
        r = res["peers"][name]
        assert r["passed"] and r["diverged_equal"]
        assert set(r["max_rel"]) == {"ise", "ise_planar", "ise_heading"}
        assert max(r["max_rel"].values()) < 1e-10


def test_check_agreement_catches_a_wrong_peer(monkeypatch):
    """A peer off by 1e-5 relative in one ISE, or with a flipped divergence flag, fails."""
    real = _peers.numpy_evaluate

    def off(*a, **k):
        out = real(*a, **k)
        out["ise_heading"] = out["ise_heading"] * (1 + 1e-5)
        return out

    def flipped(*a, **k):
        out = real(*a, **k)
        out["diverged"] = ~out["diverged"]
        return out

    cfg = jq.Config(law=1, **TINY)
    monkeypatch.setattr(bench, "_peer_fn", lambda name: off)
    res = bench.check_agreement(cfg, _gains64(), 2, ("numpy",))
    assert not res["passed"] and not res["peers"]["numpy"]["passed"]
    assert res["peers"]["numpy"]["max_rel"]["ise_heading"] == pytest.approx(1e-5, rel=1e-3)
    assert res["peers"]["numpy"]["max_rel"]["ise"] < 1e-10

    monkeypatch.setattr(bench, "_peer_fn", lambda name: flipped)
    res = bench.check_agreement(cfg, _gains64(), 2, ("numpy",))
    assert not res["passed"] and not res["peers"]["numpy"]["diverged_equal"]


def test_check_agreement_uses_the_wind_the_core_flies(monkeypatch):
    """The peer gets the (B, N+1, 3) float64 grid of the core's gusts, not calm air."""
    seen = {}

    def spy(gains, grid, **kw):
        seen["grid"], seen["kw"] = grid, kw
        return _peers.numpy_evaluate(gains, grid, **kw)

    cfg = jq.Config(law=1, **TINY)
    monkeypatch.setattr(bench, "_peer_fn", lambda name: spy)
    bench.check_agreement(cfg, _gains64(), 2, ("numpy",))
    grid = seen["grid"]
    assert grid.shape == (2, cfg.n_steps + 1, 3) and grid.dtype == np.float64
    assert np.std(grid[0, :, 0]) > 0  # flight 0 has gusts (5 m/s mean)
    assert seen["kw"] == {"law": 1, "dt": cfg.dt, "duration": cfg.duration}


def test_check_agreement_needs_float64():
    cfg = jq.Config(law=1, **TINY)
    with pytest.raises(ValueError, match="float64"):
        bench.check_agreement(cfg, bench.gains_for(1, "flying", np.float32), 2, ("numpy",))


def test_scipy_gate_compares_dop853_with_rk4(monkeypatch):
    res = bench.check_scipy(1, _gains64())
    assert res["passed"] and res["rel"] < 1e-6 and 1e-3 < res["rk4_ise"] < 1.0
    real = _peers.scipy_solve_ivp_ise
    monkeypatch.setattr(_peers, "scipy_solve_ivp_ise", lambda *a, **k: real(*a, **k) * 1.001)
    res = bench.check_scipy(1, _gains64())
    assert not res["passed"] and res["rel"] == pytest.approx(1e-3, rel=1e-2)


EXPECTED_KEYS = {
    "schema", "complete", "created", "machine", "settings", "agreement", "forward", "ratios",
    "float32_accuracy", "gradient", "ga_generation", "skipped", "failed", "elapsed_s",
}  # fmt: skip


def test_tiny_run_writes_the_json(tmp_path, capsys):
    out = tmp_path / "sub" / "bench.json"
    argv = [
        "--quick", "--duration", "1", "--dt", "0.01", "--laws", "1", "--batches", "1",
        "--numpy-batches", "1", "--numba-batches", "1", "--grad-batches", "1",
        "--check-batch", "1", "--repeats", "1", "--peer-repeats", "1", "--grad-repeats", "1",
        "--ga-job", "tuning/smoke.toml", "--ga-repeats", "1", "--out", str(out),
    ]  # fmt: skip
    assert bench.main(argv) == 0
    printed = capsys.readouterr().out
    assert "law 1: M rollout-steps/s" in printed and str(out) in printed
    data = json.loads(out.read_text())
    assert EXPECTED_KEYS <= set(data)
    assert data["complete"] and data["failed"] == []
    assert not list(out.parent.glob(".*tmp*"))  # the atomic write left no temporary
    m = data["machine"]
    for key in ("platform", "cpu_count", "jax", "devices", "device_count", "XLA_FLAGS"):
        assert key in m
    st = data["settings"]
    assert st["n_steps"] == 100 and st["laws"] == [1] and st["batches"] == [1]
    assert data["agreement"]["law1"]["passed"]
    assert data["agreement"]["law1"]["scipy"]["passed"]
    assert "timed_rk45_vs_rk4_rel" in data["agreement"]["law1"]["scipy"]
    impls = {(r["impl"], r["dtype"], r["batch"]) for r in data["forward"]}
    assert {("jaxquad", "float32", 1), ("jaxquad", "float64", 1), ("numpy", "float64", 1)} <= impls
    assert ("scipy", "float64", 1) in impls
    for r in data["forward"]:
        assert r["steps_per_s"] > 0 and r["repeats"] == 1 and r["n_steps"] == 100
    jax_rows = [r for r in data["forward"] if r["impl"] == "jaxquad"]
    assert all(r["compile_s"] is not None and r["sharded"] in (False, True) for r in jax_rows)
    peers = {(r["peer"], r["batch"]) for r in data["ratios"]}
    assert ("numpy", 1) in peers
    if _peers.numba_available():
        assert ("numba", 1) in peers
    (acc,) = data["float32_accuracy"]
    assert acc["batch"] == 1 and 0 <= acc["max_rel"] < 1e-3
    (g,) = data["gradient"]
    assert g["batch"] == 1 and g["grad_finite"] and g["multiple_of_forward"] > 0
    assert g["memory_bytes"] is None or g["memory_bytes"]["total"] > 0
    ga = data["ga_generation"]
    assert ga["name"] == "smoke" and ga["median_s"] > 0 and ga["n_steps"] == 100
    assert "bench" in bench.format_report(data)


@pytest.mark.parametrize(
    "argv",
    [["--batches", "x"], ["--batches", "0"], ["--dtypes", "float16"], ["--laws", "3"],
     ["--dt", "0.007"], ["--repeats", "0"], ["--ga-job", "nope.toml"]],
)  # fmt: skip
def test_bad_flags_are_one_line_exit_2(argv, tmp_path, capsys):
    assert bench.main([*argv, "--out", str(tmp_path / "b.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err
    assert not (tmp_path / "b.json").exists()


def test_cli_subcommand_is_registered(capsys):
    from jaxquad import cli

    assert cli.main(["bench", "--laws", "7"]) == 2
    assert "--laws" in capsys.readouterr().err
