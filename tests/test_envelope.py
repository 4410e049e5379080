"""The flight envelope (``jaxquad envelope``, docs/model.md §21): the limits against a gain
set built to diverge above a known wind, the walk's rules, the JSON and the command."""

import json

import jax
import numpy as np
import pytest

import jaxquad as jq
from jaxquad import envelope
from jaxquad.cli import main as cli_main

# Law 1 in the air-relative coupling holds a crosswind W with the steady cross-track error
# W / lambda_v (its command has no wind term, docs/model.md §21), reached without
# overshoot. With the drag in the I&I model the air speed tracks ||V_c||, so a flight
# diverges (error > max_position_error E) exactly when W > lambda_v E = 5.25 m/s.
LAMBDA_V, MAX_ERROR = 0.5, 10.5
GAINS = jax.tree.map(
    np.float64, jq.Gains(lambda_v=LAMBDA_V, alpha_v=2.0, mu_v=1.9, lam=17.5, k_v=1.0, k_q=1.6)
)
CFG = jq.Config(
    law=1, path="line", wind_coupling="air-relative", ii_drag="nominal", start="trim",
    law1_start="bumpless", duration=30.0, dt=0.01, max_position_error=MAX_ERROR, penalty=1e3,
)  # fmt: skip
SPEEDS = envelope.parse_speeds("0:8:0.5")


@pytest.fixture(scope="module")
def report():
    return envelope.envelope(GAINS, CFG, {"line": "line"}, (1,), SPEEDS, [0], turbulence=0.0)


def test_a_gain_set_built_to_diverge_above_a_known_wind(report):
    (cell,) = report["cells"]
    w_star = LAMBDA_V * MAX_ERROR
    assert w_star - 0.5 <= cell["limit_diverged"] <= w_star
    assert cell["limit_attitude"] <= cell["limit_diverged"]
    rows = {r["wind_speed"]: r for r in cell["rows"]}
    assert rows[5.0]["n_diverged"] == 0 and rows[5.5]["n_diverged"] == 1
    assert rows[5.5]["ise_median"] is None and rows[5.0]["ise_median"] > 0


def test_report_round_trips_through_json(report):
    back = envelope.check_report(json.loads(json.dumps(report, allow_nan=False)))
    assert back == report
    for cell in back["cells"]:
        lim = envelope.limits(cell["rows"], back["pitch_limit"], back["roll_limit"])
        assert lim == {k: cell[k] for k in ("limit_diverged", "limit_attitude")}


def _row(w, div=0, pitch=0.1, roll=0.1):
    return {"wind_speed": w, "n_diverged": div, "peak_pitch_max": pitch, "peak_roll_max": roll}


def test_limits_walk_the_grid_upward():
    rows = [_row(0), _row(1), _row(2, pitch=0.7), _row(3, div=1), _row(4)]
    assert envelope.limits(rows) == {"limit_diverged": 2, "limit_attitude": 1}
    assert envelope.limits([_row(0, div=2), _row(1)])["limit_diverged"] is None
    assert envelope.limits([_row(0), _row(1, roll=0.66)]) == {
        "limit_diverged": 1, "limit_attitude": 0,
    }  # fmt: skip
    assert envelope.limits([_row(0), _row(1)])["limit_attitude"] == 1  # the grid's top


@pytest.mark.parametrize(
    "text, expected",
    [("0:2:0.5", [0.0, 0.5, 1.0, 1.5, 2.0]), ("0,1,5,10", [0.0, 1.0, 5.0, 10.0]), ("3", [3.0])],
)
def test_parse_speeds(text, expected):
    assert envelope.parse_speeds(text) == expected


@pytest.mark.parametrize("text", ["0:2", "0:2:0", "2:0:1", "5,1", "a,b", "-1,2", "0,nan"])
def test_bad_speed_grids_are_errors(text):
    with pytest.raises(ValueError):
        envelope.parse_speeds(text)


def test_envelope_checks_its_arguments():
    with pytest.raises(ValueError, match="envelope.laws"):
        envelope.envelope(GAINS, CFG, {"line": "line"}, (3,), SPEEDS, [0])
    with pytest.raises(ValueError, match="envelope.wind_speeds"):
        envelope.envelope(GAINS, CFG, {"line": "line"}, (1,), [5.0, 1.0], [0])
    with pytest.raises(ValueError, match="envelope.paths"):
        envelope.envelope(GAINS, CFG, {}, (1,), SPEEDS, [0])


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--wind-speeds", "0:5"], "--wind-speeds"),
        (["--path", "spiral"], "--path: unknown path 'spiral'"),
        (["--law", "3"], "--law"),
        (["--plot", "/nonexistent/e.png"], "--plot: folder"),
        (["--waypoints", "/nonexistent.toml"], "/nonexistent.toml"),
    ],
)
def test_cli_bad_input_is_one_line(args, needle, capsys):
    assert cli_main(["envelope", *args]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], lines


def test_cli_json_equals_the_library(tmp_path, capsys):
    gains = tmp_path / "g.json"
    gains.write_text(json.dumps({k: float(v) for k, v in GAINS._asdict().items()}))
    args = [
        "envelope", "--gains", str(gains), "--path", "line", "--law", "1", "--wind-speeds",
        "4,5,5.5", "--seeds", "0", "--turbulence", "0", "--wind-coupling", "air-relative",
        "--ii-drag", "nominal", "--start", "trim", "--law1-start", "bumpless", "--duration",
        "30", "--dt", "0.01", "--json", "--x64",
    ]  # fmt: skip
    # the command's Config is built from flags: max_position_error and penalty stay default,
    # so nothing diverges at these speeds (error ~ W / lambda_v <= 11 m < 50 m)
    assert cli_main(args) == 0
    out = json.loads(capsys.readouterr().out)
    lib = envelope.envelope(
        GAINS, CFG.replace(max_position_error=50.0, penalty=1e4), {"line": "line"}, (1,),
        [4.0, 5.0, 5.5], [0], turbulence=0.0,
    )  # fmt: skip
    assert out["cells"][0]["limit_diverged"] == 5.5
    np.testing.assert_allclose(
        [r["ise_median"] for r in out["cells"][0]["rows"]],
        [r["ise_median"] for r in lib["cells"][0]["rows"]],
        rtol=1e-12,
    )
