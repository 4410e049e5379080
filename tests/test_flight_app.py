"""The flight scenario in the applications: CLI flags, summary rows, tuning objective
(effort and pitch terms) and randomised training plants (spec flight-scenario.md 5-7).

Short horizons (1 s at dt = 0.01) and tiny batches keep this file quick."""

import json
import os

import jax.numpy as jnp
import numpy as np
import pytest
from _cli import assert_usage_error, one_line, run_cli
from _jobs import TINY_WIND, make_job, tiny_config

import jaxquad as jq
from jaxquad import cli, robustness, tuning
from jaxquad._summary import format_rows, summarize
from jaxquad.cli._common import config_from

FLIGHT_TOML = os.path.join(os.path.dirname(__file__), "..", "tuning", "flight.toml")

# A tiny flight job: law 1 only (one compile), 1 s at dt = 0.01 (delay 0.02 = 2 steps).
TINY = '\nname = "tiny"\nlaws = 1\nseed = 3\nscenario = "flight"\n' + tiny_config() + TINY_WIND


# --------------------------------------------------------------------------- job files


@pytest.mark.parametrize(
    "text, match",
    [
        (
            "[objective]\nspeed = 1.0\n",
            r"^objective\.speed: unknown key; accepted: effort, pitch_limit, pitch_weight, "
            r"roll_limit, roll_weight, saturation$",
        ),
        (
            "[randomize]\ngravity = [0.9, 1.1]\n",
            r"^randomize\.gravity: unknown key; accepted: drag_scale, draw, mass_scale$",
        ),
        ("objective = 3\n", r"^objective: expected a table"),
        ("randomize = [0.8, 1.2]\n", r"^randomize: expected a table"),
        ("[objective]\neffort = -1.0\n", r"^objective\.effort: must be >= 0"),
        ("[objective]\npitch_weight = -2.0\n", r"^objective\.pitch_weight: must be >= 0"),
        ("[objective]\npitch_limit = 0.0\n", r"^objective\.pitch_limit: must be > 0"),
        ("[objective]\npitch_limit = -0.5\n", r"^objective\.pitch_limit: must be > 0"),
        ("[objective]\neffort = 'some'\n", r"^objective\.effort: expected a finite number"),
        ("[objective]\npitch_weight = true\n", r"^objective\.pitch_weight: expected a finite"),
        ("[objective]\nroll_weight = -1\n", r"^objective\.roll_weight: must be >= 0"),
        ("[objective]\nroll_limit = 0\n", r"^objective\.roll_limit: must be > 0"),
        (
            "[randomize]\nmass_scale = [1.2, 0.8]\n",
            r"^randomize\.mass_scale: need 0 < low <= high, got \[1\.2, 0\.8\]",
        ),
        ("[randomize]\ndrag_scale = 1.5\n", r"^randomize\.drag_scale: expected \[low, high\]"),
        ("[randomize]\ndrag_scale = [0.5]\n", r"^randomize\.drag_scale: expected \[low, high\]"),
        (
            "[randomize]\ndrag_scale = [0.5, 1.0, 2.0]\n",
            r"^randomize\.drag_scale: expected \[low, high\]",
        ),
        ("[randomize]\nmass_scale = [0.0, 1.2]\n", r"^randomize\.mass_scale\[0\]: must be > 0"),
        (
            "[randomize]\nmass_scale = [0.8, 'big']\n",
            r"^randomize\.mass_scale\[1\]: expected a finite number",
        ),
        ("scenario = 'real'\n", r'^scenario: accepted "paper" or "flight", got \'real\''),
        ("scenario = 1\n", r"^scenario: accepted"),
        ("[config]\nstart = 'cruise'\n", r"^config\.start"),
        ("scenario = 'flight'\n[config]\ndelay = -0.01\n", r"^config\.delay"),
        ("[config]\ndelay = 0.02\n", r"^config\.delay"),  # paper scenario: continuous control
        ("scenario = 'flight'\n[config]\nmass_scale = 0.0\n", r"^config\.mass_scale"),
    ],
)
def test_flight_job_validation(tmp_path, text, match):
    with pytest.raises(tuning.JobError, match=match):
        make_job(tmp_path, text)


def test_flight_job_parses_scenario_objective_and_ranges(tmp_path):
    plain = make_job(tmp_path, "[config]\nduration = 1.0\ndt = 0.01\n")
    assert plain.scenario == "paper" and plain.config == jq.Config(duration=1.0, dt=0.01)
    assert (plain.effort_weight, plain.pitch_limit, plain.pitch_weight) == (0.0, 0.6, 0.0)
    assert plain.mass_scale_range is None and plain.drag_scale_range is None
    assert tuning.plant_draws(plain, 4) is None

    job = make_job(
        tmp_path,
        TINY + "[objective]\neffort = 0.5\npitch_limit = 0.4\npitch_weight = 7\n"
        "[randomize]\nmass_scale = [0.9, 1.1]\ndrag_scale = [1, 1]\n",
    )
    assert job.config == jq.Config.flight(duration=1.0, dt=0.01)
    assert job.config.control == "sampled" and job.config.start == "trim"
    assert (job.effort_weight, job.pitch_limit, job.pitch_weight) == (0.5, 0.4, 7.0)
    assert job.mass_scale_range == (0.9, 1.1) and job.drag_scale_range == (1.0, 1.0)
    s = tuning.objective_settings(job)
    assert s["scenario"] == "flight"
    assert s["objective"] == {
        "effort": 0.5, "saturation": 0.0, "pitch_limit": 0.4, "pitch_weight": 7.0,
        "roll_limit": 0.6, "roll_weight": 0.0,
    }  # fmt: skip
    assert s["randomize"]["mass_scale"] == [0.9, 1.1] and s["randomize"]["seed"] == 3
    assert len(s["randomize"]["train_mass_scale"]) == 4
    json.dumps(s)  # JSON-able for summary.json
    # the flight config may override the preset
    over = make_job(tmp_path, TINY.replace("dt = 0.01\n", "dt = 0.01\ndelay = 0.03\n"))
    assert over.config == jq.Config.flight(duration=1.0, dt=0.01, delay=0.03)


def test_repository_flight_job():
    job = tuning.load_job(FLIGHT_TOML)
    # the flight preset, trained with a larger delay and a penalty above any flying ISE
    assert job.scenario == "flight" and job.config == jq.Config.flight(delay=0.045, penalty=1e4)
    assert job.config.penalty > job.config.max_position_error**2
    assert job.laws == (1, 2) and len(job.tune) == 6
    assert job.mean_speeds == (0.0, 1.0, 5.0, 10.0) and len(job.train_seeds) >= 4
    assert not set(job.train_seeds) & set(job.heldout_seeds)
    assert job.mass_scale_range == (0.8, 1.2) and job.drag_scale_range == (0.6, 1.6)
    assert 0 < job.pitch_limit < 0.6 and job.pitch_weight > 0 and 0 < job.effort_weight < 1
    assert job.ga.pop_size == 64 and job.generations >= 20 and job.refine_steps == 0
    # the rigid body with the side-slip loop, two training paths, two held out
    assert job.config.plant == "rigid-body" and job.config.lateral == "air"
    assert job.paths == ("helix", "figure8") and {"line", "block"} <= set(job.heldout_paths)
    assert not {"line", "block"} & set(job.paths) and job.roll_weight > 0


# --------------------------------------------------------------------------- objective


def _costs(**kw):
    base = dict(
        ise=jnp.asarray([1.0, 2.0, 1e3]),
        ise_planar=jnp.zeros(3),
        ise_heading=jnp.zeros(3),
        diverged=jnp.asarray([False, False, True]),
        peak_pitch=jnp.asarray([0.3, 0.9, 1.3]),
        saturation=jnp.asarray([0.0, 0.1, 0.5]),
        effort=jnp.asarray([2.0, 4.0, 99.0]),
        peak_roll=jnp.zeros(3),
    )
    base.update(kw)
    return jq.Costs(**base)


def test_flight_cost_terms_and_diverged_penalty_alone(tmp_path):
    job = make_job(
        tmp_path, TINY + "[objective]\neffort = 0.25\npitch_limit = 0.5\npitch_weight = 10\n"
    )
    got = np.asarray(tuning.flight_cost(_costs(), job))
    # flight 0 under the limit, flight 1 over it by 0.4, flight 2 diverged: penalty alone
    np.testing.assert_allclose(got, [1.0 + 0.5, 2.0 + 1.0 + 10 * 0.4**2, 1e3], rtol=1e-14)
    plain = make_job(tmp_path, TINY)
    c = _costs()
    assert tuning.flight_cost(c, plain) is c.ise  # weights 0: the paper's objective itself
    rolled = make_job(tmp_path, TINY + "[objective]\nroll_limit = 0.5\nroll_weight = 100\n")
    got = tuning.flight_cost(_costs(peak_roll=jnp.asarray([0.7, 0.2, 1.4])), rolled)
    # flight 0 over the roll limit by 0.2, flight 1 under it, flight 2 diverged
    np.testing.assert_allclose(np.asarray(got), [1.0 + 100 * 0.2**2, 2.0, 1e3], rtol=1e-14)


@pytest.mark.slow
def test_objective_equals_hand_computation_from_evaluate(tmp_path):
    job = make_job(
        tmp_path,
        TINY.replace("laws = 1", 'x64 = true\nlaws = "both"')
        + "[objective]\neffort = 0.3\npitch_limit = 0.01\npitch_weight = 20\n",
    )
    single, population = tuning.make_objective(job)
    genome = tuning.gains_to_genome(jq.Gains.paper(), job.tune)
    gains = tuning.genome_to_gains(genome, job.tune, job.base_gains)
    winds = jq.wind_batch(job.mean_speeds, job.train_seeds, job.direction, job.turbulence)
    per_law, ise_only = [], []
    for law in (1, 2):
        c = jq.evaluate(gains, jq.Config.flight(duration=1.0, dt=0.01, law=law), winds)
        ise, pp, eff = (np.asarray(a, np.float64) for a in (c.ise, c.peak_pitch, c.effort))
        div = np.asarray(c.diverged)
        assert (~div).any() and (pp[~div] > 0.01).any() and (eff[~div] > 0).any()
        extra = 0.3 * eff + 20 * np.maximum(pp - 0.01, 0.0) ** 2
        per_law.append(np.where(div, ise, ise + extra).mean())
        ise_only.append(ise.mean())
    want = sum(per_law) / 2
    assert float(single(genome)) == pytest.approx(want, rel=1e-10)
    assert want > sum(ise_only) / 2 * (1 + 1e-6)  # the extra terms count
    j, _ = population(jnp.stack([genome, genome]))
    np.testing.assert_allclose(np.asarray(j), [want, want], rtol=1e-10)


def test_corner_draws_are_the_robustness_corners_nearest_the_uniform_draws(tmp_path):
    """With the flight job's ranges, ``draw = "corners"`` draws exactly the four mass/drag
    corners of jaxquad.robustness, each factor at the end of its range nearer the uniform
    draw of the same key. Fails if a factor is drawn inside its range, at one end only
    (a corner missing), or at the end farther from the uniform draw."""
    flight = tuning.load_job(FLIGHT_TOML)
    ranges = (
        f"mass_scale = {list(flight.mass_scale_range)}\n"
        f"drag_scale = {list(flight.drag_scale_range)}\n"
    )
    uniform = make_job(tmp_path, TINY + "[randomize]\n" + ranges)
    corners = make_job(tmp_path, TINY + '[randomize]\ndraw = "corners"\n' + ranges, "c.toml")
    n = 64
    (um, ud), (cm, cd) = (
        [np.asarray(a) for a in tuning.plant_draws(job, n)] for job in (uniform, corners)
    )
    dtype = cm.dtype
    assert set(zip(cm.tolist(), cd.tolist(), strict=True)) == {
        (float(dtype.type(m)), float(dtype.type(d))) for m, d in robustness.CORNERS
    }
    for u, c, (lo, hi) in zip(
        (um, ud), (cm, cd), (flight.mass_scale_range, flight.drag_scale_range), strict=True
    ):
        other = np.where(c == dtype.type(lo), dtype.type(hi), dtype.type(lo))
        assert np.all(np.abs(c - u) <= np.abs(other - u))  # the nearer end
        assert 0.3 < np.mean(c == dtype.type(hi)) < 0.7  # both ends, about half each
    with pytest.raises(tuning.JobError, match="randomize.draw"):
        make_job(tmp_path, TINY + '[randomize]\ndraw = "edges"\n' + ranges, "bad.toml")


@pytest.mark.slow
def test_randomised_plants_deterministic_in_range_and_used(tmp_path):
    text = "x64 = true\n" + TINY + "[randomize]\nmass_scale = [0.8, 1.2]\ndrag_scale = [0.6, 1.6]\n"
    job = make_job(tmp_path, text)
    ms, ds = tuning.plant_draws(job, 4)
    ms2, ds2 = tuning.plant_draws(make_job(tmp_path, text, "again.toml"), 4)
    np.testing.assert_array_equal(ms, ms2)
    np.testing.assert_array_equal(ds, ds2)
    assert ms.shape == ds.shape == (4,)
    assert np.all((0.8 <= ms) & (ms <= 1.2)) and np.all((0.6 <= ds) & (ds <= 1.6))
    assert np.unique(np.asarray(ms)).size == 4 and not np.allclose(ms, ds)
    other, _ = tuning.plant_draws(make_job(tmp_path, text.replace("seed = 3", "seed = 4")), 4)
    assert not np.allclose(ms, other)
    only_mass = make_job(tmp_path, "x64 = true\n" + TINY + "[randomize]\nmass_scale = [0.8, 1.2]\n")
    ms3, ds3 = tuning.plant_draws(only_mass, 4)
    np.testing.assert_array_equal(ms3, ms)  # the same stream per factor
    np.testing.assert_array_equal(ds3, np.ones(4))

    single, _ = tuning.make_objective(job)
    genome = tuning.gains_to_genome(jq.Gains.paper(), job.tune)
    gains = tuning.genome_to_gains(genome, job.tune, job.base_gains)
    winds = jq.wind_batch(job.mean_speeds, job.train_seeds, job.direction, job.turbulence)
    cfg = job.config.replace(law=1)
    phys = jq.scaled_physical(cfg.physical(jnp.float64), ms, ds)
    phys = jq.Physical(*(jnp.broadcast_to(a, (4,)) for a in phys))  # gravity too
    randomised = jq.evaluate(gains, cfg, winds, phys)
    nominal = jq.evaluate(gains, cfg, winds)
    assert float(single(genome)) == pytest.approx(float(randomised.ise.mean()), rel=1e-10)
    flew = ~np.asarray(randomised.diverged | nominal.diverged)
    assert flew.any()
    r, n = np.asarray(randomised.ise)[flew], np.asarray(nominal.ise)[flew]
    assert np.all(np.abs(r - n) > 1e-3 * n)  # every flown plant differs from the nominal


# --------------------------------------------------------------------------- CLI


def _args(*argv):
    return cli.build_parser().parse_args(["simulate", *argv])


def test_cli_scenario_builds_the_preset_and_flags_override_it():
    assert config_from(_args()) == jq.Config()
    assert config_from(_args("--scenario", "paper")) == jq.Config()
    assert config_from(_args("--scenario", "flight")) == jq.Config.flight()
    got = config_from(_args("--scenario", "flight", "--delay", "0.03", "--dt", "0.01"))
    assert got == jq.Config.flight(delay=0.03, dt=0.01)
    got = config_from(
        _args(
            "--scenario", "flight", "--start", "hover", "--actuators", "ideal", "--mass-scale",
            "1.2", "--drag-scale", "0.6", "--altitude-ki", "0", "--law2-start", "reference",
        )
    )  # fmt: skip
    want = jq.Config.flight(
        start="hover", actuators="ideal", mass_scale=1.2, drag_scale=0.6, altitude_ki=0.0,
        law2_start="reference",
    )  # fmt: skip
    assert got == want
    got = config_from(_args("--start", "trim", "--control", "sampled", "--delay", "0.01"))
    assert got == jq.Config(start="trim", control="sampled", delay=0.01)
    assert config_from(_args("--scenario", "flight"), law=2).law == 2


@pytest.mark.parametrize(
    "args, needle",
    [
        (["simulate", "--scenario", "real"], "--scenario"),
        (["evaluate", "--scenario", "real"], "--scenario"),
        (["simulate", "--start", "cruise"], "--start"),
        (["simulate", "--actuators", "jets"], "--actuators"),
        (["simulate", "--control", "discrete"], "--control"),
        (["simulate", "--delay", "soon"], "--delay"),
        (["simulate", "--scenario", "flight", "--delay", "-0.01"], "config.delay"),
        (["simulate", "--scenario", "flight", "--delay", "0.0123"], "config.delay"),
        (["simulate", "--delay", "0.02"], "config.delay"),  # continuous control
        (["evaluate", "--control", "continuous", "--delay", "0.01"], "config.delay"),
        (["simulate", "--scenario", "flight", "--mass-scale", "0"], "config.mass_scale"),
        (["simulate", "--mass-scale", "-1"], "config.mass_scale"),
        (["evaluate", "--scenario", "flight", "--drag-scale", "0"], "config.drag_scale"),
        (["simulate", "--drag-scale", "nan"], "config.drag_scale"),
        (["simulate", "--altitude-ki", "-1"], "config.altitude_ki"),
    ],
)
def test_bad_flight_flags_one_line_exit_2(args, needle, capsys):
    assert cli.main(args) == 2
    one_line(capsys.readouterr().err, needle)


def test_bad_flight_flag_exit_status_in_a_subprocess():
    out = run_cli("simulate", "--scenario", "flight", "--delay", "0.0123", timeout=120)
    assert_usage_error(out, "config.delay")


def test_simulate_reports_pitch_saturation_effort(capsys):
    argv = ["--scenario", "flight", "--law", "2", "--duration", "1", "--dt", "0.01"]
    argv += ["--wind-speed", "5"]
    assert cli.main(["simulate", "--json", *argv]) == 0
    res = json.loads(capsys.readouterr().out)
    cfg = jq.Config.flight(duration=1.0, dt=0.01, law=2)
    tr = jq.rollout(jq.Gains.paper(), cfg, jq.Wind.create(5.0, seed=0))
    for k in ("ise", "peak_pitch", "saturation", "effort"):
        assert res[k] == pytest.approx(float(getattr(tr, k)), rel=1e-12), k
    assert res["peak_pitch"] > 0 and res["settings"]["scenario"] == "flight"
    assert res["settings"]["config"]["control"] == "sampled"
    assert cli.main(["simulate", *argv]) == 0
    text = capsys.readouterr().out
    assert "flight scenario" in text and "peak pitch" in text and "saturation" in text


@pytest.mark.slow
def test_evaluate_json_rows_carry_pitch_saturation_effort(capsys):
    argv = ["--scenario", "flight", "--law", "2", "--wind-speeds", "0,5", "--seeds", "0-1"]
    argv += ["--duration", "1", "--dt", "0.01", "--json"]
    assert cli.main(["evaluate", *argv]) == 0
    rows = json.loads(capsys.readouterr().out)
    cfg = jq.Config.flight(duration=1.0, dt=0.01, law=2)
    c = jq.evaluate(jq.Gains.paper(), cfg, jq.wind_batch([0, 5], [0, 1]))
    assert {"peak_pitch_max", "saturation_mean", "effort_mean"} <= set(rows[0])
    for i, r in enumerate(rows):
        sl = slice(2 * i, 2 * i + 2)
        ok = ~np.asarray(c.diverged[sl])
        assert ok.any()
        assert r["peak_pitch_max"] == pytest.approx(np.asarray(c.peak_pitch[sl])[ok].max())
        assert r["saturation_mean"] == pytest.approx(np.asarray(c.saturation[sl])[ok].mean())
        assert r["effort_mean"] == pytest.approx(np.asarray(c.effort[sl])[ok].mean())
    assert rows[1]["peak_pitch_max"] > 0 and rows[1]["effort_mean"] > 0
    assert "pitch" in format_rows(rows) and "saturated" in format_rows(rows)


def test_summary_rows_skip_diverged_flights():
    c = _costs(
        ise=jnp.asarray([1.0, 3.0, 1e3, 1e3]),
        ise_planar=jnp.zeros(4),
        ise_heading=jnp.zeros(4),
        diverged=jnp.asarray([False, False, True, True]),
        peak_pitch=jnp.asarray([0.2, 0.4, 1.3, 1.4]),
        saturation=jnp.asarray([0.1, 0.3, 0.9, 0.9]),
        effort=jnp.asarray([1.0, 2.0, 50.0, 60.0]),
        peak_roll=jnp.asarray([0.3, 0.1, 1.2, 1.3]),
    )
    a, b = summarize(c, 2, [0.0, 10.0], 2)
    assert a["peak_pitch_max"] == pytest.approx(0.4) and a["peak_roll_max"] == pytest.approx(0.3)
    assert a["saturation_mean"] == pytest.approx(0.2) and a["effort_mean"] == pytest.approx(1.5)
    assert b["ise_mean"] is None and b["n_diverged"] == 2
    assert b["peak_pitch_max"] is None and b["saturation_mean"] is None
    assert b["effort_mean"] is None
    assert "-" in format_rows([a, b]).splitlines()[-1]
