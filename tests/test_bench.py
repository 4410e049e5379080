"""The benchmark (benchmarks/, ``python -m benchmarks.bench``): its agreement checks really
compare implementations, its command line fails cleanly, and a tiny run writes a parseable
bench.json with the expected keys. Timings are never asserted."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import jaxquad as jq
from benchmarks import _agreement, _runs, bench, numba_speed, peers
from benchmarks._flights import gains_for
from benchmarks._report import format_report

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(duration=1.0, dt=0.01)


def _gains64(law=1):
    return gains_for(law, "flying", np.float64)


@pytest.mark.parametrize(
    "law,names,info",
    [(1, ("numpy",), ()),
     pytest.param(2, ("numpy", "numba", "numba-scalar"), ("numba-float32",),
                  marks=pytest.mark.slow)],
)  # fmt: skip
def test_check_agreement_passes_on_the_real_peers(law, names, info):
    cfg = jq.Config(law=law, **TINY)
    res = _agreement.check_agreement(cfg, _gains64(law), 2, names, info=info)
    assert res["passed"] and res["n_flights"] == 2
    for name in names:
        r = res["peers"][name]
        assert r["passed"] and r["diverged_equal"]
        assert set(r["max_rel"]) == {"ise", "ise_planar", "ise_heading"}
        assert max(r["max_rel"].values()) < 1e-12
    for name in info:  # the float32 numba peer: close, but float32
        assert 1e-9 < max(res["info"][name]["max_rel"].values()) < 1e-4


def test_check_agreement_catches_a_wrong_peer(monkeypatch):
    """A peer off by 1e-5 relative in one ISE, or with a flipped divergence flag, fails."""
    real = peers.numpy_evaluate

    def off(*a, **k):
        out = real(*a, **k)
        out["ise_heading"] = out["ise_heading"] * (1 + 1e-5)
        return out

    def flipped(*a, **k):
        out = real(*a, **k)
        out["diverged"] = ~out["diverged"]
        return out

    cfg = jq.Config(law=1, **TINY)
    monkeypatch.setitem(_agreement.PEERS, "numpy", off)
    res = _agreement.check_agreement(cfg, _gains64(), 2, ("numpy",))
    assert not res["passed"] and not res["peers"]["numpy"]["passed"]
    assert res["peers"]["numpy"]["max_rel"]["ise_heading"] == pytest.approx(1e-5, rel=1e-3)
    assert res["peers"]["numpy"]["max_rel"]["ise"] < 1e-10

    monkeypatch.setitem(_agreement.PEERS, "numpy", flipped)
    res = _agreement.check_agreement(cfg, _gains64(), 2, ("numpy",))
    assert not res["passed"] and not res["peers"]["numpy"]["diverged_equal"]

    res = _agreement.check_agreement(cfg, _gains64(), 2, (), info=("numpy",))
    assert res["passed"] and not res["info"]["numpy"]["passed"]  # info peers are not gated


def test_check_agreement_uses_the_wind_the_core_flies(monkeypatch):
    """The peer gets the (B, N+1, 3) float64 grid of the core's gusts, not calm air."""
    seen = {}

    def spy(gains, grid, **kw):
        seen["grid"], seen["kw"] = grid, kw
        return peers.numpy_evaluate(gains, grid, **kw)

    cfg = jq.Config(law=1, **TINY)
    monkeypatch.setitem(_agreement.PEERS, "numpy", spy)
    _agreement.check_agreement(cfg, _gains64(), 2, ("numpy",))
    grid = seen["grid"]
    assert grid.shape == (2, cfg.n_steps + 1, 3) and grid.dtype == np.float64
    assert np.std(grid[0, :, 0]) > 0  # flight 0 has gusts (5 m/s mean)
    assert seen["kw"] == {"law": 1, "dt": cfg.dt, "duration": cfg.duration}


def test_check_agreement_needs_float64():
    cfg = jq.Config(law=1, **TINY)
    with pytest.raises(ValueError, match="float64"):
        _agreement.check_agreement(cfg, gains_for(1, "flying", np.float32), 2, ("numpy",))


def test_scipy_gate_compares_dop853_with_rk4(monkeypatch):
    res = _agreement.check_scipy(1, _gains64())
    assert res["passed"] and res["rel"] < 1e-6 and 1e-3 < res["rk4_ise"] < 1.0
    real = peers.scipy_solve_ivp_ise
    monkeypatch.setattr(peers, "scipy_solve_ivp_ise", lambda *a, **k: real(*a, **k) * 1.001)
    res = _agreement.check_scipy(1, _gains64())
    assert not res["passed"] and res["rel"] == pytest.approx(1e-3, rel=1e-2)


def test_ratios_pair_each_jaxquad_row_with_the_peer_row_of_its_dtype():
    def row(impl, dtype, rate, batch=64):
        return {"impl": impl, "law": 1, "dtype": dtype, "batch": batch, "steps_per_s": rate}

    rows = [row("jaxquad", "float32", 8.0), row("jaxquad", "float64", 6.0),
            row("numba", "float32", 4.0), row("numba", "float64", 2.0),
            row("numpy", "float64", 1.0), row("numpy", "float64", 1.0, batch=1)]  # fmt: skip
    got = {(r["jaxquad_dtype"], r["peer"], r["peer_dtype"]): r["ratio"] for r in _runs.ratios(rows)}
    assert got == {
        ("float32", "numba", "float32"): 2.0, ("float64", "numba", "float64"): 3.0,
        ("float32", "numpy", "float64"): 8.0, ("float64", "numpy", "float64"): 6.0,
    }  # fmt: skip


EXPECTED_KEYS = {
    "schema", "complete", "created", "command", "machine", "settings", "agreement",
    "forward", "ratios", "float32_accuracy", "gradient", "ga_generation", "skipped",
    "failed", "elapsed_s",
}  # fmt: skip


@pytest.mark.slow
def test_tiny_run_writes_the_json(tmp_path, capsys):
    out = tmp_path / "sub" / "bench.json"
    argv = [
        "--quick", "--duration", "1", "--dt", "0.01", "--laws", "1", "--batches", "1",
        "--numpy-batches", "1", "--numba-batches", "1", "--grad-batches", "1",
        "--check-batch", "1", "--repeats", "1", "--peer-repeats", "1", "--grad-repeats", "1",
        "--ga-job", "tuning/smoke.toml", "--ga-repeats", "1", "--out", str(out), "--no-scaling",
    ]  # fmt: skip
    assert bench.main(argv) == 0
    printed = capsys.readouterr().out
    assert "law 1: M rollout-steps/s" in printed and str(out) in printed
    assert "naive scalar numba" in printed and "numba (SIMD across flights)" in printed
    data = json.loads(out.read_text())
    assert EXPECTED_KEYS <= set(data)
    assert data["complete"] and data["failed"] == []
    assert data["command"] == ["python -m benchmarks.bench", *argv]
    assert not list(out.parent.glob(".*tmp*"))  # the atomic write left no temporary
    m = data["machine"]
    for key in ("cores", "cpu", "jax", "devices", "device_count", "XLA_FLAGS", "numba"):
        assert key in m
    st = data["settings"]
    assert st["n_steps"] == 100 and st["laws"] == [1] and st["batches"] == [1]
    ag = data["agreement"]["law1"]
    assert ag["passed"] and set(ag["peers"]) == {"numpy", "numba", "numba-scalar"}
    assert ag["scipy"]["passed"] and "timed_rk45_vs_rk4_rel" in ag["scipy"]
    impls = {(r["impl"], r["dtype"], r["batch"]) for r in data["forward"]}
    assert {("jaxquad", "float32", 1), ("jaxquad", "float64", 1), ("numpy", "float64", 1),
            ("numba", "float32", 1), ("numba", "float64", 1), ("numba-scalar", "float64", 1),
            ("scipy", "float64", 1)} == impls  # fmt: skip
    for r in data["forward"]:
        assert r["steps_per_s"] > 0 and r["repeats"] == 1 and r["n_steps"] == 100
    jax_rows = [r for r in data["forward"] if r["impl"] == "jaxquad"]
    assert all(r["compile_s"] is not None and r["sharded"] in (False, True) for r in jax_rows)
    assert {(r["peer"], r["peer_dtype"]) for r in data["ratios"]} >= {("numba", "float32")}
    (acc,) = data["float32_accuracy"]
    assert acc["batch"] == 1 and 0 <= acc["max_rel"] < 1e-3
    (g,) = data["gradient"]
    assert g["batch"] == 1 and g["grad_finite"] and g["multiple_of_forward"] > 0
    assert g["memory_bytes"] is None or g["memory_bytes"]["total"] > 0
    ga = data["ga_generation"]
    assert ga["name"] == "smoke" and ga["median_s"] > 0 and ga["n_steps"] == 100
    assert "jaxquad bench" in format_report(data)


@pytest.mark.parametrize(
    "argv",
    [["--batches", "x"], ["--batches", "0"], ["--dtypes", "float16"], ["--laws", "3"],
     ["--dt", "0.007"], ["--repeats", "0"], ["--ga-job", "nope.toml"], ["--no-such-flag"],
     ["--durations", "0,5"], ["--durations", "5,x"], ["--sweep-batches", "1,-4"],
     ["--sweep-duration", "inf"], ["--alt-rounds", "0"]],
)  # fmt: skip
def test_bad_flags_are_one_line_exit_2(argv, tmp_path, capsys):
    assert bench.main([*argv, "--out", str(tmp_path / "b.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err
    flag = argv[0]
    assert flag in err or flag == "--no-such-flag" or "unrecognized" in err
    assert not (tmp_path / "b.json").exists()


def test_module_entry_point_runs_from_a_checkout():
    """``python -m benchmarks.bench`` from the repository root (not an installed module)."""
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks.bench", "--laws", "7"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2 and "--laws" in proc.stderr and proc.stdout == ""


def test_the_jaxquad_command_has_no_bench_subcommand(capsys):
    from jaxquad import cli

    assert cli.main(["bench"]) == 2
    assert "bench" in capsys.readouterr().err
    import jaxquad

    assert not (Path(jaxquad.__file__).parent / "bench.py").exists()


def test_numba_speed_rejects_bad_sizes(capsys):
    assert numba_speed.main(["--batch", "0"]) == 2
    assert "--batch" in capsys.readouterr().err


@pytest.mark.slow
def test_numba_speed_measures_both_dtypes():
    out = numba_speed.measure(batch=8, repeats=1, law=1, duration=0.1, dt=0.01)
    assert set(out) == {"float32", "float64"}
    assert all(rate > 0 and len(times) == 1 for rate, times in out.values())


@pytest.mark.slow
def test_scaling_sections_record_consistent_rows_and_plot(tmp_path):
    """Each scaling section on tiny sizes (chosen so the sections share compiled shapes):
    rates equal batch x steps / median, the
    alternated ratio is the median of its rounds' numba / jaxquad seconds, the sweeps
    cover what was asked, and the figure is a PNG. Timings themselves are not asserted."""
    from benchmarks import _scaling, _settings

    argv = ["--quick", "--duration", "0.2", "--dt", "0.01", "--laws", "1", "--batches", "1",
            "--dtypes", "float32",
            "--sweep-batches", "1,16", "--sweep-duration", "0.2", "--durations", "0.1,0.2",
            "--alt-rounds", "3", "--repeats", "1", "--out", str(tmp_path / "b.json"),
            "--plot", str(tmp_path / "scaling.png")]  # fmt: skip
    s = _settings.settings_from(_settings.build_parser().parse_args(argv))
    b = _runs.Bench(s)
    for section in (_scaling.alternated, _scaling.batch_sweep, _scaling.duration_sweep,
                    _scaling.single_flights):  # fmt: skip
        section(b)
    sc = b.rec.data["scaling"]
    for r in sc["alternated"]:
        assert len(r["ratio_per_round"]) == 3
        each = [p / j for j, p in zip(r["jaxquad_s"], r["numba_s"], strict=True)]
        assert r["ratio_median"] == pytest.approx(np.median(each))
    assert {(r["dtype"], r["batch"]) for r in sc["alternated"]} == {("float32", 64)}
    assert {(r["impl"], r["dtype"], r["batch"]) for r in sc["batch"]} == {
        (i, d, b) for i, d in (("jaxquad", "float32"), ("numba", "float32"), ("numpy", "float64"))
        for b in (1, 16)
    }  # fmt: skip
    for r in sc["batch"] + sc["duration"]:
        assert r["steps_per_s"] == pytest.approx(r["batch"] * r["n_steps"] / r["median_s"])
        assert r["n_steps"] == round(r["duration"] / 0.01)
    assert sorted({r["duration"] for r in sc["duration"]}) == [0.1, 0.2]
    assert {r["what"] for r in sc["single"]} == {"rollout B=1", "evaluate B=1", "evaluate B=16"}
    _scaling.plot(b.rec.data, s.plot)
    assert (tmp_path / "scaling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert any("alternated in one process" in line for line in _scaling.report(b.rec.data))


def test_profile_step_counts_the_kernels_of_the_busiest_computation():
    """hlo_summary reads the computation with the most fusions and counts its kernels and
    unfused instructions (parameters, constants, tuples and bitcasts aside)."""
    from benchmarks.profile_step import hlo_summary

    hlo = """%small (p: f32[4]) -> f32[4] {
  %p = f32[4]{0} parameter(0)
  ROOT %f = f32[4]{0} fusion(%p), kind=kLoop, calls=%a
}

%body (t: (f32[8], f32[8])) -> (f32[8], f32[8]) {
  %t = (f32[8]{0}, f32[8]{0}) parameter(0)
  %x = f32[8]{0} get-tuple-element(%t), index=0
  %f1 = f32[8]{0} fusion(%x), kind=kLoop, calls=%b
  %f2 = f32[8]{0} fusion(%f1), kind=kLoop, calls=%c
  %f3 = f32[8]{0} fusion(%f1, %f2), kind=kInput, calls=%d
  %c1 = f32[8]{0} copy(%f3)
  ROOT %r = (f32[8]{0}, f32[8]{0}) tuple(%c1, %f2)
}"""
    h = hlo_summary(hlo)
    assert h["fusions"] == 3 and h["kinds"] == {"kLoop": 2, "kInput": 1}
    assert h["instructions"] == 4 and dict(h["ops"]) == {"copy": 1}


def test_profile_step_runs_on_the_current_evaluate():
    """The script end to end (tiny batch and flight): it compiles the step through
    _evaluate_jit's own signature and counts the body's kernels."""
    proc = subprocess.run(
        [sys.executable, "-m", "benchmarks.profile_step", "--batch", "4", "--steps", "4",
         "--top", "1"], cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    m = re.search(r"(\d+) fused kernels", proc.stdout)
    assert m and int(m.group(1)) > 10, proc.stdout


def test_revision_medians_summary():
    """compare_revisions.sh's summary: the median per (kind, batch) over the rounds."""
    lines = "".join(f"abc {k}: {v} M rollout-steps/s\n" for k, v in
                    [("batch 1024", 3.0), ("batch 1024", 5.0), ("batch 1024", 4.0),
                     ("batch 1", 0.1), ("grad 1024", 6.5)])  # fmt: skip
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "_medians.py")], input=lines,
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    assert "batch   1024: median 4.000 (rounds: 3.000, 5.000, 4.000)" in out
    assert "batch      1: median 0.100" in out and "grad   1024: median 6.500" in out


def test_profile_grad_names_each_loop_body_kernel_by_its_root():
    from benchmarks import profile_grad

    text = """HloModule m

%fused (a: f32[4]) -> f32[8] {
  %a = f32[4]{0} parameter(0)
  %z = f32[] constant(0)
  ROOT %pad = f32[8]{0} pad(%a, %z), padding=0_4
}

%body (p: (s32[], f32[4])) -> (s32[], f32[4]) {
  %p = (s32[], f32[4]{0}) parameter(0)
  %a = f32[8]{0} fusion(%p), kind=kLoop, calls=%fused
  %b = f32[4]{0} sine(%p)
  %c = f32[4]{0} sine(%b)
  ROOT %t = (s32[], f32[4]{0}) tuple(%p, %c)
}

%cond (p: (s32[], f32[4])) -> pred[] {
  %p = (s32[], f32[4]{0}) parameter(0)
  ROOT %c = pred[] compare(%p, %p), direction=LT
}

ENTRY %main (x: f32[4]) -> f32[4] {
  %x = f32[4]{0} parameter(0)
  %w = (s32[], f32[4]{0}) while(%x), condition=%cond, body=%body, backend_config=TRIP
  ROOT %r = f32[4]{0} get-tuple-element(%w), index=1
}
""".replace("TRIP", '{"known_trip_count":{"n":"64"}}')
    ((trip, body, hist, copies),) = profile_grad.loops(text)
    assert (trip, body) == (64, "body")
    assert hist == {"fusion:pad": 1, "sine": 2}  # the tuple and parameter launch nothing
    assert copies == {}
    copying = text.replace(
        "ROOT %t = (s32[], f32[4]{0}) tuple(%p, %c)",
        "%d = f32[4]{0} copy(%c)\n  ROOT %t = (s32[], f32[4]{0}) tuple(%p, %d)",
    )
    ((_, _, hist, copies),) = profile_grad.loops(copying)
    assert hist["copy"] == 1 and copies == {"f32[4]": 1}  # copies are listed by shape
    assert profile_grad.main(["--batch", "0"]) == 2
    assert profile_grad.main(["--trace-steps", "0"]) == 2


def test_digest_rejects_a_bad_batch(capsys):
    from benchmarks import digest

    assert digest.main(["--batch", "0"]) == 2
    assert capsys.readouterr().err.strip() == "digest: --batch must be >= 1"
