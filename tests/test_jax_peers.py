"""The JAX peers (benchmarks/peers/diffrax_loop.py, crazyflow_loop.py) and their benchmark
(python -m benchmarks.jax_peers). diffrax and crazyflow are optional (the ``peers`` extra):
their tests are skipped where they are not installed; the harness tests always run."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from benchmarks import _hlo, _jax_peers_run, jax_peers
from benchmarks._settings import UsageError

ROOT = Path(__file__).resolve().parents[1]
HAS_DIFFRAX = importlib.util.find_spec("diffrax") is not None
HAS_CRAZYFLOW = importlib.util.find_spec("crazyflow") is not None
needs_diffrax = pytest.mark.skipif(not HAS_DIFFRAX, reason="diffrax not installed (peers extra)")


def _wind(seed=3):
    return jq.Wind.create(5.0, turbulence=0.2, seed=seed)


@needs_diffrax
@pytest.mark.parametrize("law", [1, 2])
def test_diffrax_rk4_reproduces_jaxquads_trajectory(law):
    """An independent integrator on jaxquad's own field: diffrax's RK4 gives jaxquad's
    trajectory and ISE to rounding in float64, and a different gust realisation does not."""
    from benchmarks.peers import diffrax_loop

    cfg = jq.Config(law=law, duration=2.0)
    g = jq.Gains.from_values((5.0, 5.0, 3.0, 30.0, 7.0, 3.0), jnp.float64)
    ts = jnp.arange(cfg.n_steps + 1, dtype=jnp.float64) * cfg.dt
    tr = jq.rollout(g, cfg, _wind())
    assert not bool(tr.diverged)

    def solve(w):
        return jax.jit(lambda g, w: diffrax_loop.solve_one(g, cfg, w, ts=ts))(g, w)

    ise, sol = solve(_wind())
    assert int(sol.stats["num_accepted_steps"]) == cfg.n_steps
    np.testing.assert_allclose(np.asarray(sol.ys.vehicle[:, :3]), tr.position, rtol=0, atol=1e-11)
    assert abs(float(ise) / float(tr.ise) - 1) < 1e-12
    other, _ = solve(_wind(seed=4))  # the tolerance above discriminates: other gusts differ
    assert abs(float(other) / float(tr.ise) - 1) > 1e-6


@needs_diffrax
def test_diffrax_batch_matches_evaluate_and_tsit5_is_close():
    from benchmarks._flights import bench_winds
    from benchmarks.peers import diffrax_loop

    cfg = jq.Config(duration=1.0)
    g, winds = jq.Gains.paper(jnp.float64), bench_winds(4)
    ref = np.asarray(jq.evaluate(g, cfg, winds).ise)
    ise, steps = diffrax_loop.make_evaluate(cfg, "rk4")(g, winds)
    np.testing.assert_allclose(np.asarray(ise), ref, rtol=1e-11)
    assert np.all(np.asarray(steps) == cfg.n_steps)
    ise5, steps5 = diffrax_loop.make_evaluate(cfg, "tsit5", 1e-8, 1e-11)(g, winds)
    np.testing.assert_allclose(np.asarray(ise5), ref, rtol=1e-6)  # RK4 at 5 ms is that close
    assert np.all(np.asarray(steps5) >= cfg.n_steps)  # it lands on every kink of the wind


@needs_diffrax
def test_diffrax_refuses_sampled_control_and_unknown_solvers():
    from benchmarks.peers import diffrax_loop

    g = jq.Gains.paper(jnp.float64)
    with pytest.raises(ValueError, match="sampled control"):
        diffrax_loop.solve_one(g, jq.Config.flight(duration=0.1), _wind())
    with pytest.raises(ValueError, match="solver"):
        diffrax_loop.solve_one(g, jq.Config(duration=0.1), _wind(), solver="euler")


@pytest.mark.slow
@pytest.mark.skipif(not HAS_CRAZYFLOW, reason="crazyflow not installed (peers extra)")
def test_crazyflow_run_tracks_the_helix(tmp_path):
    """A quick jax_peers run of the crazyflow peer (its own process: crazyflow needs
    SCIPY_ARRAY_API before SciPy loads) writes its row, and the drones follow the helix."""
    out = tmp_path / "jp.json"
    cmd = [sys.executable, "-m", "benchmarks.jax_peers", "--quick", "--devices", "1",
           "--groups", "float32", "--peers", "crazyflow", "--duration", "4", "--no-hlo",
           "--out", str(out)]  # fmt: skip
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, env={**os.environ})
    (run,) = json.loads(out.read_text())["runs"]
    names = [r["impl"] for r in run["rows"]]
    assert names == ["jaxquad", "jaxquad-flight", "crazyflow"]
    dist = run["checks"]["crazyflow"]["final_distance_to_reference_m"]
    assert dist["max"] < 0.5  # wind up to 10 m/s on a 43 g drone; calm air is about 0.09 m
    assert {r["peer"] for r in run["ratios"]} == {"crazyflow"}


def test_kernel_count_follows_the_trip_count():
    def loop(n):
        body = lambda i, x: jnp.sin(x) * x + jnp.cos(2 * x)  # noqa: E731
        fn = jax.jit(lambda x: jax.lax.fori_loop(0, n, body, x))
        return fn.lower(jnp.ones(64)).compile()

    short, long = (_hlo.kernels_per_call(loop(n).as_text()) for n in (10, 30))
    per_iter = (long["kernels"] - short["kernels"]) / 20
    assert per_iter >= 1 and per_iter == int(per_iter)
    assert short["kernels"] >= 10 * per_iter
    k = _hlo.kernels_per_step(loop(30), 30)
    assert per_iter <= k["kernels_per_step"] < per_iter + 1


def test_hlo_walker_on_text():
    text = """HloModule m

%body (p: (s32[], f32[4])) -> (s32[], f32[4]) {
  %p = (s32[], f32[4]{0}) parameter(0)
  %a = f32[4]{0} fusion(%p), kind=kLoop, calls=%f1
  %b = f32[4]{0} sine(%a)
  ROOT %t = (s32[], f32[4]{0}) tuple(%p, %b)
}

%cond (p: (s32[], f32[4])) -> pred[] {
  %p = (s32[], f32[4]{0}) parameter(0)
  ROOT %c = pred[] fusion(%p), kind=kLoop, calls=%f2
}

ENTRY %main (x: f32[4]) -> f32[4] {
  %x = f32[4]{0} parameter(0)
  %w = (s32[], f32[4]{0}) while(%x), condition=%cond, body=%body, backend_config=TRIP
  %u = (s32[], f32[4]{0}) while(%x), condition=%cond, body=%body
  ROOT %r = f32[4]{0} get-tuple-element(%w), index=1
}
"""
    text = text.replace("TRIP", '{"known_trip_count":{"n":"7"}}')
    # known loop: 7 x 2 body + 8 x 1 condition; unknown loop: 3 x 2 + 4 x 1
    assert _hlo.kernels_per_call(text, unknown_trip=3) == {"kernels": 32, "fusions": 22}
    with pytest.raises(ValueError, match="ENTRY"):
        _hlo.kernels_per_call("HloModule m\n")


def test_ratios_pair_each_peer_with_its_jaxquad_row():
    row = dict(batch=4, n_steps=10, dt=0.005)
    rows = {"jaxquad": {**row, "times_s": [1.0, 2.0], "pair": ""},
            "jaxquad-flight": {**row, "times_s": [2.0, 2.0], "pair": ""},
            "crazyflow": {**row, "n_steps": 25, "dt": 0.002, "times_s": [4.0, 4.0],
                          "pair": "jaxquad-flight"},
            "diffrax-rk4": {**row, "times_s": [3.0, 3.0], "pair": "jaxquad"}}  # fmt: skip
    got = {(r["jaxquad"], r["peer"]): r["ratio_per_round"] for r in _jax_peers_run.ratios(rows)}
    assert got == {("jaxquad-flight", "crazyflow"): [2.0, 2.0],  # same flight seconds
                   ("jaxquad", "crazyflow"): [4.0, 2.0],
                   ("jaxquad", "diffrax-rk4"): [3.0, 1.5]}  # fmt: skip


def test_cli_without_peers_notes_and_times_nothing(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    out = tmp_path / "x.json"
    assert jax_peers.main(["--quick", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "skip diffrax not installed" in err and "skip crazyflow not installed" in err
    assert "nothing to time" in err and not out.exists()


@pytest.mark.parametrize(
    "argv,msg",
    [(["--peers", "brax"], "--peers"), (["--batch", "3", "--devices", "2"], "divide"),
     (["--rounds", "0"], ">= 1"), (["--groups", "float16"], "--groups"),
     (["--devices", "x"], "--devices")],
)  # fmt: skip
def test_cli_rejects_bad_input(argv, msg, capsys):
    assert jax_peers.main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and err.startswith("jax_peers:") and err.count("\n") == 1
    with pytest.raises(UsageError):
        jax_peers.parse(argv)


def test_report_formats_a_run():
    data = {"machine": "2-core X", "notes": ["crazyflow not installed"],
            "settings": {"batch": 8, "duration": 1.0, "rounds": 2},
            "runs": [{"devices": 2, "group": "float64", "failed": "worker exit 1"},
                     {"devices": 1, "group": "float32", "load_average_before": 0.5,
                      "load_average_after": 0.6, "checks": {"diffrax-rk4": {"x": 1}},
                      "rows": [{"impl": "jaxquad", "steps_per_s": 2e6, "dt": 0.005,
                                "what": "w", "hlo": {"kernels_per_step": 90.4}}],
                      "ratios": [{"jaxquad": "jaxquad", "peer": "diffrax-rk4",
                                  "ratio_per_round": [1.5, 2.5],
                                  "ratio_median": 2.0}]}]}  # fmt: skip
    text = jax_peers.format_report(data)
    assert "skipped: crazyflow not installed" in text and "FAILED (worker exit 1)" in text
    assert "jaxquad            2.000 M steps/s (dt 5 ms, kernels/step     90)" in text
    assert "jaxquad / diffrax-rk4 = 2.00x (flight s per wall s; rounds 1.50, 2.50)" in text
