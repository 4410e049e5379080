"""The command line: JSON output equals the library, bad input is one line and exit 2,
the persistent compilation cache can be turned off."""

import json
import os

import pytest
from _cli import assert_usage_error, one_line, run_cli

import jaxquad as jq
from jaxquad.cli import main as cli_main

PAPER = jq.Gains.paper().to_dict()


@pytest.mark.slow
def test_simulate_json_equals_rollout(tmp_path):
    gains_file = tmp_path / "g.json"
    gains_file.write_text(json.dumps({**PAPER, "lam": 20.0, "k_v": 6.0}))
    out = run_cli(
        "simulate", "--json", "--x64", "--duration", "2", "--dt", "0.01", "--wind-speed", "5",
        "--seed", "3", "--gains", str(gains_file), "--gain", "k_q=2.5", "--plot",
        str(tmp_path / "f.png"),
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    gains = jq.Gains.paper()._replace(lam=20.0, k_v=6.0, k_q=2.5)
    gains = jq.Gains.from_values(gains)
    tr = jq.rollout(gains, jq.Config(duration=2.0, dt=0.01), jq.Wind.create(5.0, seed=3))
    assert res["ise"] == pytest.approx(float(tr.ise), rel=1e-12)
    assert res["ise_heading"] == pytest.approx(float(tr.ise_heading), rel=1e-12)
    assert res["diverged"] is False and res["settings"]["gains"]["k_q"] == 2.5
    assert res["settings"]["config"]["dt"] == 0.01 and res["settings"]["dtype"] == "float64"
    assert (tmp_path / "f.png").stat().st_size > 10_000


def test_simulate_human_summary():
    out = run_cli("simulate", "--duration", "1", "--dt", "0.01", "--law", "2", "--gain", "mu_v=5")
    assert out.returncode == 0, out.stderr
    assert "law 2" in out.stdout and "ISE" in out.stdout


@pytest.mark.slow
def test_evaluate_json_rows():
    out = run_cli(
        "evaluate", "--json", "--x64", "--law", "both", "--wind-speeds", "0,5", "--seeds", "0-2",
        "--duration", "1", "--dt", "0.01",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert [(r["law"], r["wind_speed"]) for r in rows] == [(1, 0.0), (1, 5.0), (2, 0.0), (2, 5.0)]
    assert set(rows[0]) == {
        "law", "wind_speed", "ise_mean", "ise_std", "n_seeds", "n_diverged", "peak_pitch_max",
        "peak_roll_max", "saturation_mean", "effort_mean",
    }  # fmt: skip
    c = jq.evaluate(
        jq.Gains.paper(), jq.Config(duration=1.0, dt=0.01), jq.wind_batch([5.0], [0, 1, 2])
    )
    assert rows[1]["ise_mean"] == pytest.approx(float(c.ise.mean()), rel=1e-12)
    assert rows[1]["n_seeds"] == 3


@pytest.mark.parametrize(
    "args, needle",
    [
        (["simulate", "--plant", "quad"], "--plant"),
        (["simulate", "--dt", "0"], "config.dt"),
        (["simulate", "--duration", "1", "--dt", "0.3"], "config.duration"),
        (["simulate", "--gain", "lam=-1"], "gains.lam"),
        (["simulate", "--gain", "lam"], "--gain: expected NAME=VALUE"),
        (["simulate", "--gain", "speed=3"], "unknown field 'speed'"),
        (["simulate", "--gains", "/nonexistent.json"], "gains: cannot read"),
        (["simulate", "--wind-speed", "-1"], "wind.speed"),
        (["simulate", "--turbulence", "nan"], "wind.intensity_h"),
        (["simulate", "--law", "3"], "--law"),
        (["simulate", "--seed", "-3"], "--seed: must be a non-negative integer, got -3"),
        (["simulate", "--plot", "/nonexistent/f.png"], "--plot: folder '/nonexistent'"),
        (["simulate", "--frobnicate"], "unrecognized arguments"),
        (["evaluate", "--seeds", "a-b"], "--seeds"),
        (["evaluate", "--seeds", "5-2"], "--seeds: range 5-2 is descending; write 2-5"),
        (["evaluate", "--seeds", "-3"], "--seeds"),
        (["evaluate", "--wind-speeds", "0,,5"], "--wind-speeds: expected a comma-separated"),
        (["evaluate", "--wind-speeds", "0,inf"], "--wind-speeds: expected a comma-separated"),
        (["evaluate", "--law", "three"], "--law"),
        (["evaluate", "--penalty"], "unrecognized arguments"),
        (["tune", "/nonexistent.toml"], "/nonexistent.toml"),
    ],
)
def test_bad_input_one_line_exit_2(args, needle, capsys):
    """In-process (fast); the subprocess test below checks the real exit status. Every
    message has the one prefix ``jaxquad:``."""
    assert cli_main(args) == 2
    line = one_line(capsys.readouterr().err, needle)
    assert line.startswith("jaxquad: "), line


def test_gains_file_must_name_all_six(tmp_path, capsys):
    """A gains file with a missing key is an error naming it (no silent paper values)."""
    partial = tmp_path / "g.json"
    partial.write_text(json.dumps({k: v for k, v in PAPER.items() if k not in ("mu_v", "k_q")}))
    assert cli_main(["simulate", "--gains", str(partial)]) == 2
    err = capsys.readouterr().err
    assert "lacks mu_v, k_q" in err and str(partial) in err and err.count("\n") == 1
    partial.write_text(json.dumps({**PAPER, "k_q": "3"}))
    assert cli_main(["simulate", "--gains", str(partial)]) == 2
    assert "gains.k_q: must be a number" in capsys.readouterr().err


def test_help_shows_defaults_and_gain_names(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli_main(["evaluate", "--help"])
    assert exit_.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 0-15)" in text and "(default: 0,1,5,10)" in text
    assert "lam (lambda), k_v (kV), k_q (kQ)" in text
    # the scenario flags' defaults are the scenario's: both shown where they differ
    paper, flight = jq.Config(), jq.Config.flight()
    assert f"(default: paper {paper.plant}, flight {flight.plant})" in text
    assert f"(default: paper {paper.delay}, flight {flight.delay})" in text
    assert f"(default: {paper.path})" in text and f"(default: {paper.ii_drag})" in text


def test_plot_without_matplotlib_fails_before_computing(monkeypatch, capsys):
    """With matplotlib unimportable, --plot is one line and exit 2, and nothing is flown."""
    import builtins

    import jaxquad._rollout

    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name.split(".")[0] == "matplotlib":
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    def flown(*a, **k):
        raise AssertionError("flew before checking --plot")

    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    monkeypatch.setattr(jq, "rollout", flown)
    monkeypatch.setattr(jaxquad._rollout, "rollout", flown)
    assert cli_main(["simulate", "--plot", "f.png"]) == 2
    assert "--plot needs matplotlib" in capsys.readouterr().err


def test_diverged_flight_says_its_ise_is_the_penalty(capsys):
    """The paper's law-2 gains diverge on the helix (docs/model.md §22); the summary says the
    ISE is the penalty, not a measured error, and reports no m^2 for it."""
    args = ["simulate", "--law", "2", "--duration", "16", "--dt", "0.02", "--turbulence", "0"]
    assert cli_main([*args, "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["diverged"] and res["ise"] == jq.Config().penalty
    assert res["ise_heading"] == pytest.approx(3.141592653589793**2)
    assert cli_main(args) == 0
    text = capsys.readouterr().out
    assert "DIVERGED" in text and "is the divergence penalty" in text
    assert "m^2 (planar" not in text


@pytest.mark.slow
def test_compile_cache_can_be_turned_off(tmp_path):
    """The command caches compiled loops in JAXQUAD's cache folder (here XDG_CACHE_HOME);
    JAXQUAD_COMPILE_CACHE=0 writes nothing there and the command still works."""
    base = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "JAXQUAD_"))}
    args = ("simulate", "--json", "--duration", "1", "--dt", "0.01")
    on = run_cli(*args, env={**base, "XDG_CACHE_HOME": str(tmp_path / "on")})
    assert on.returncode == 0, on.stderr
    assert any((tmp_path / "on" / "jaxquad" / "jax-compilation").iterdir())
    off_env = {**base, "XDG_CACHE_HOME": str(tmp_path / "off"), "JAXQUAD_COMPILE_CACHE": "0"}
    off = run_cli(*args, env=off_env)
    assert off.returncode == 0, off.stderr
    assert not (tmp_path / "off").exists()
    assert json.loads(off.stdout)["ise"] == json.loads(on.stdout)["ise"]


def test_bad_input_exit_status_in_a_subprocess():
    assert_usage_error(run_cli("simulate", "--gain", "lam=-1"), "gains.lam")
