"""``jaxquad robustness``: the delay margin equals a brute-force walk of the grid, the
corners equal direct evaluations with ``Config.replace(mass_scale, drag_scale)``, and the
command's JSON and bad-input behaviour. Short flights (<= 2 s) and one or two seeds.

The delay case: the gains tuned in the paper's ideal loop (lambda = kV = 100 at the bound)
fly the paper's loop with sampled control at 0-10 ms of input delay and diverge within
2 s from 15 ms on (flight-scenario spec: "input delay at which the speed loop goes
unstable: 15 ms")."""

import json

import numpy as np
import pytest

import jaxquad as jq
from jaxquad import robustness
from jaxquad.cli import main as cli_main

AGGRESSIVE = {"lambda_v": 9.0, "alpha_v": 8.1, "mu_v": 5.9, "lam": 100.0, "k_v": 100.0, "k_q": 2.84}
DELAY_CFG = jq.Config(duration=2.0, dt=0.005)
MAX_DELAY = 0.02  # grid 0, 5, 10, 15, 20 ms


def _gains():
    return jq.Gains.from_dict(AGGRESSIVE)  # Python floats, as the CLI's load_gains builds them


def _delay_winds():
    return jq.wind_batch([0.0], [0])


def _brute_force_margin(gains, config, winds, grid):
    """Every grid delay flown directly; the margin by the first-failure rule."""
    diverged = []
    for d in grid:
        c = jq.evaluate(gains, config.replace(control="sampled", delay=d), winds)
        diverged.append(bool(np.asarray(c.diverged).any()))
    margin = None
    for d, bad in zip(grid, diverged, strict=True):
        if bad:
            break
        margin = d
    return margin, diverged


def test_delay_grid_steps_and_dt_check():
    grid = robustness.delay_grid(0.005)
    np.testing.assert_allclose(grid, np.arange(21) * 0.005, rtol=0, atol=1e-15)
    assert len(grid) == 21 and grid[0] == 0.0 and grid[-1] == 0.1 and grid[4] == 0.02
    assert robustness.delay_grid(0.0025, 0.01) == (0.0, 0.005, 0.01)
    with pytest.raises(ValueError, match=r"dt = 0\.01 s"):
        robustness.delay_grid(0.01)
    with pytest.raises(ValueError, match=r"dt = 0\.003 s"):
        robustness.delay_margin(_gains(), jq.Config(duration=0.3, dt=0.003), _delay_winds())


@pytest.mark.slow
def test_delay_margin_equals_brute_force():
    gains, winds = _gains(), _delay_winds()
    grid = robustness.delay_grid(DELAY_CFG.dt, MAX_DELAY)
    walk = robustness.delay_margins(gains, DELAY_CFG, winds, max_delay=MAX_DELAY)
    expected, diverged = _brute_force_margin(gains, DELAY_CFG, winds, grid)
    # the case is what it claims: fine at small delays, diverged at a larger one
    assert not diverged[0] and any(diverged)
    got = walk["groups"]["all"]
    assert got["delay_margin"] == expected == 0.01
    assert got["first_diverged_delay"] == grid[diverged.index(True)]
    assert got["n_diverged"] == 1 and got["n_flights"] == 1
    # the walk stops at the first failure: the delays above it are not flown
    assert walk["delays_flown"] == list(grid[: diverged.index(True) + 1])
    assert robustness.delay_margin(gains, DELAY_CFG, winds, MAX_DELAY) == expected


@pytest.mark.slow
def test_delay_margin_none_when_zero_delay_diverges_and_top_when_none_does():
    winds = _delay_winds()
    # a tilt limit below the gains' peak pitch (about 0.95 rad): diverged already at 0 ms
    strict = DELAY_CFG.replace(max_tilt=0.5)
    walk = robustness.delay_margins(_gains(), strict, winds, max_delay=MAX_DELAY)
    g = walk["groups"]["all"]
    assert g["delay_margin"] is None and g["first_diverged_delay"] == 0.0
    assert walk["delays_flown"] == [0.0]
    # the paper's gains fly the whole (short) grid: the margin is its top
    calm = robustness.delay_margins(jq.Gains.paper(), DELAY_CFG, winds, max_delay=0.005)
    assert calm["groups"]["all"]["delay_margin"] == 0.005
    assert calm["groups"]["all"]["first_diverged_delay"] is None
    assert "no flight diverged" in robustness.margin_text(0.005, None, 0.005)
    assert "diverge already at 0 ms" in robustness.margin_text(None, 0.0, 0.1, 1, 1)


def _known(div_at):
    """{delay_config(DELAY_CFG, d): Costs whose diverged flags are div_at[d]}."""
    out = {}
    for d, div in div_at.items():
        z = np.zeros(len(div))
        out[robustness.delay_config(DELAY_CFG, d)] = jq.Costs(z, z, z, np.array(div), z, z, z, z)
    return out


def test_delay_walk_of_groups_reuses_known_costs_and_stops_at_the_last_failure():
    """Known costs at 0, 5 and 10 ms (nothing is flown): per group the margin is the delay
    before its own first divergence, and no delay above the last group's first
    divergence is flown. Fails if the groups share one margin, if a group's count is
    taken at another delay, or if the walk goes on past 10 ms (it would fly 15 ms)."""
    winds = jq.wind_batch([0.0, 5.0, 10.0], [0])
    known = _known(
        {0.0: [False, False, False], 0.005: [True, False, False], 0.01: [True, True, False]}
    )
    groups = {  # "b" first: its walk flies 10 ms before "ab" and "a" are walked
        "b": np.array([False, True, False]),  # diverges from 10 ms
        "ab": np.array([True, True, False]),  # from 5 ms (1 of 2), 2 of 2 at 10 ms
        "a": np.array([True, False, False]),  # from 5 ms
        "c": np.array([False, False, True]),  # never on the grid 0-10 ms
    }
    walk = robustness.delay_margins(_gains(), DELAY_CFG, winds, groups, 0.01, known=known)
    assert walk["delays_flown"] == [0.0, 0.005, 0.01] and walk["max_delay"] == 0.01
    g = walk["groups"]
    assert g["a"] == {"delay_margin": 0.0, "first_diverged_delay": 0.005, "n_diverged": 1,
                      "n_flights": 1}  # fmt: skip
    assert g["ab"] == {"delay_margin": 0.0, "first_diverged_delay": 0.005, "n_diverged": 1,
                       "n_flights": 2}  # fmt: skip
    assert g["b"] == {"delay_margin": 0.005, "first_diverged_delay": 0.01, "n_diverged": 1,
                      "n_flights": 1}  # fmt: skip
    assert g["c"] == {"delay_margin": 0.01, "first_diverged_delay": None, "n_diverged": 0,
                      "n_flights": 1}  # fmt: skip
    # a longer grid: every group but "c" has failed by 10 ms, "c" alone would fly 15 ms
    del groups["c"]
    walk = robustness.delay_margins(_gains(), DELAY_CFG, winds, groups, 0.015, known=known)
    assert walk["delays_flown"] == [0.0, 0.005, 0.01] and walk["max_delay"] == 0.015
    with pytest.raises(ValueError, match="boolean mask of shape"):
        robustness.delay_margins(_gains(), DELAY_CFG, winds, {"x": np.array([True])})
    with pytest.raises(ValueError, match="selects no flight"):
        robustness.delay_margins(_gains(), DELAY_CFG, winds, {"x": np.zeros(3, bool)})


def test_first_failure_walks_up_to_the_first_false_and_no_further():
    """Fails if the walk skips a failure (it would return 3 for the first grid), calls
    ``ok`` past the first failure (the walk would fly delays it does not need), or
    returns anything but None before a failing first value."""
    asked = []

    def ok(v):
        asked.append(v)
        return v not in (2, 4)

    assert robustness.first_failure([0, 1, 2, 3, 4], ok) == (1, 2)
    assert asked == [0, 1, 2]
    assert robustness.first_failure([2, 3], ok) == (None, 2)
    assert robustness.first_failure([0, 1, 3], ok) == (3, None)


@pytest.mark.parametrize("laws", [(3,), (), (1, 0)])
def test_assess_accepts_only_the_config_laws(laws):
    """Fails if assess lets a law outside jaxquad._config.LAWS (1, 2) through, or flies
    anything before it says so (no flight here: the error comes first)."""
    with pytest.raises(ValueError, match=r"^robustness\.laws: accepted 1 and/or 2, got "):
        robustness.assess(_gains(), DELAY_CFG, _delay_winds(), laws)


@pytest.mark.slow
def test_corners_equal_direct_evaluate_with_config_replace():
    cfg = jq.Config(duration=1.0, dt=0.01)
    winds = jq.wind_batch([0.0, 5.0], [0, 1])
    gains = jq.Gains.paper()
    out = robustness.corners(gains, cfg, winds)
    assert set(out) == {"nominal", "corners"}
    nominal = jq.evaluate(gains, cfg, winds)
    assert not np.asarray(nominal.diverged).any()
    nom_mean = float(np.asarray(nominal.ise).mean())
    assert out["nominal"]["ise_mean"] == pytest.approx(nom_mean, rel=1e-12)
    assert out["nominal"]["ratio_to_nominal"] == 1.0
    assert [(r["mass_scale"], r["drag_scale"]) for r in out["corners"]] == [
        (0.8, 0.6), (0.8, 1.6), (1.2, 0.6), (1.2, 1.6),
    ]  # fmt: skip
    for r in out["corners"]:
        assert set(r) == set(robustness.ROW_FIELDS)
        direct = jq.evaluate(
            gains, cfg.replace(mass_scale=r["mass_scale"], drag_scale=r["drag_scale"]), winds
        )
        div = np.asarray(direct.diverged)
        flew = np.asarray(direct.ise)[~div]
        assert r["n_diverged"] == int(div.sum())
        assert r["ise_mean"] == pytest.approx(float(flew.mean()), rel=1e-10)
        assert r["ratio_to_nominal"] == pytest.approx(float(flew.mean()) / nom_mean, rel=1e-10)
        pitch = np.asarray(direct.peak_pitch)[~div]
        assert r["peak_pitch_max"] == pytest.approx(float(pitch.max()), rel=1e-10)
        # the plant mismatch changes the flight (the corners are not the nominal one)
        assert abs(r["ratio_to_nominal"] - 1.0) > 1e-6
    with pytest.raises(ValueError, match="mass_scale"):
        robustness.corners(gains, cfg.replace(mass_scale=1.1), winds)


def test_corner_rows_count_diverged_and_average_only_flights_that_flew():
    n = 4
    z = np.zeros(n)
    ise = np.array([0.01, 0.03, 1e3, 0.05])
    div = np.array([False, False, True, False])
    pitch = np.array([0.1, 0.2, 1.5, 0.3])
    roll = np.array([0.3, 0.25, 1.4, 0.5])
    flown = jq.Costs(ise, ise, ise, div, pitch, z, z, roll)
    nominal = jq.Costs(ise / 2, ise, ise, np.zeros(n, bool), pitch, z, z, z)
    costs = [((1.0, 1.0), nominal), ((0.8, 0.6), flown)]
    nom, (row,) = robustness.corner_rows(costs, 1, np.array([True, True, True, False]))
    assert nom["ise_mean"] == pytest.approx((0.005 + 0.015 + 500) / 3)
    assert row["n_diverged"] == 1 and row["ise_mean"] == pytest.approx(0.02)
    assert row["peak_pitch_max"] == pytest.approx(0.2)
    assert row["peak_roll_max"] == pytest.approx(0.3) and nom["peak_roll_max"] == 0.0
    assert row["ratio_to_nominal"] == pytest.approx(0.02 / nom["ise_mean"])
    every = jq.Costs(ise, ise, ise, np.ones(n, bool), pitch, z, z, roll)
    _, (dead,) = robustness.corner_rows([((1.0, 1.0), nominal), ((1.2, 1.6), every)], 2)
    assert dead["ise_mean"] is None and dead["ratio_to_nominal"] is None and dead["n_diverged"] == 4


def _write_gains(tmp_path):
    path = tmp_path / "gains.json"
    path.write_text(json.dumps(AGGRESSIVE))
    return str(path)


@pytest.mark.slow
def test_cli_json_structure(tmp_path, capsys):
    args = [
        "robustness", "--json", "--x64", "--gains", _write_gains(tmp_path), "--law", "1",
        "--wind-speeds", "0", "--seeds", "0", "--duration", "2", "--dt", "0.005",
    ]  # fmt: skip
    assert cli_main(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert isinstance(report, list) and len(report) == 1
    (entry,) = report
    assert set(entry) == {"law", "delay_margin", "nominal", "corners"}
    assert entry["law"] == 1 and entry["delay_margin"] == 0.01
    assert set(entry["nominal"]) == set(robustness.ROW_FIELDS)
    assert set(robustness.ROW_FIELDS) == {
        "mass_scale", "drag_scale", "ise_mean", "n_diverged", "peak_pitch_max", "peak_roll_max",
        "ratio_to_nominal",
    }  # fmt: skip
    assert len(entry["corners"]) == 4
    for r in entry["corners"]:
        assert set(r) == set(robustness.ROW_FIELDS)
    # the same as the library on the same inputs (the corners fly the nominal config)
    lib = robustness.corners(_gains(), DELAY_CFG, _delay_winds())
    assert entry["nominal"]["ise_mean"] == pytest.approx(lib["nominal"]["ise_mean"], rel=1e-12)
    # the readable table says the same
    assert cli_main([a for a in args if a != "--json"]) == 0
    text = capsys.readouterr().out
    assert "law 1: delay margin 10 ms (first divergence at 15 ms: 1/1 flights)" in text
    assert "mass x0.8 drag x0.6" in text and "nominal" in text


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--gains", "/nonexistent/gains.json"], "gains: cannot read"),
        (["--law", "3"], "--law: invalid choice"),
        (["--wind-speeds=0,-1"], "--wind-speeds: speeds must be >= 0"),
        (["--wind-speeds=-5"], "--wind-speeds: speeds must be >= 0"),
        (["--wind-speeds=0,nan"], "--wind-speeds: expected a comma-separated list"),
        (["--seeds", "x"], "--seeds"),
        (["--dt", "0.01"], "dt = 0.01 s does not divide"),
        (["--mass-scale", "1.2"], "leave them at 1"),
    ],
)
def test_cli_bad_input_one_line_exit_2(extra, needle, capsys):
    assert cli_main(["robustness", "--duration", "1", *extra]) == 2
    err = capsys.readouterr().err
    assert needle in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
