"""The flight envelope (``jaxquad envelope``, docs/model.md §21): the limits against a gain
set built to diverge above a known wind, each row against single flights of its own speed,
the walk's rules, the JSON and the command."""

import json

import jax
import jax.numpy as jnp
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

# The batch case: the command's Config (max_position_error and penalty at their defaults,
# so nothing diverges up to 5 m/s) over 2 speeds x 3 gust seeds, with the gains built as
# the command builds them (one compile serves the library, the single flights and the
# command).
WIDE = CFG.replace(max_position_error=50.0, penalty=1e4)
GAIN_VALUES = {k: float(v) for k, v in GAINS._asdict().items()}
BATCH_SPEEDS, BATCH_SEEDS, BATCH_TURBULENCE = [3.0, 5.0], [0, 1, 2], 0.2


@pytest.fixture(scope="module")
def report():
    return envelope.envelope(GAINS, CFG, {"line": "line"}, (1,), SPEEDS, [0], turbulence=0.0)


@pytest.fixture(scope="module")
def batch():
    """(the library's report of the batch case, {(speed, seed): that flight's costs}) with
    each flight's wind built on its own by Wind.create, seed-major (wind_batch's order is
    speed-major)."""
    gains = jq.Gains.from_dict(GAIN_VALUES)
    rep = envelope.envelope(
        gains, WIDE, {"line": "line"}, (1,), BATCH_SPEEDS, BATCH_SEEDS, BATCH_TURBULENCE
    )
    pairs = [(w, s) for s in BATCH_SEEDS for w in BATCH_SPEEDS]
    winds = [jq.Wind.create(w, turbulence=BATCH_TURBULENCE, seed=s) for w, s in pairs]
    costs = jq.evaluate(gains, WIDE, jax.tree.map(lambda *a: jnp.stack(a), *winds))
    flights = {
        pair: {k: float(np.asarray(getattr(costs, k))[j]) for k in jq.Costs._fields}
        for j, pair in enumerate(pairs)
    }
    return rep, flights


def test_a_gain_set_built_to_diverge_above_a_known_wind(report):
    """Fails if the rows are paired with the wrong speeds (e.g. ``wind_speed`` read from
    the reversed grid) or the walk starts from the top: the limit lands off W* =
    lambda_v E, and the ISE at 5 m/s off 4 x that at 2.5 m/s."""
    (cell,) = report["cells"]
    w_star = LAMBDA_V * MAX_ERROR
    assert w_star - 0.5 <= cell["limit_diverged"] <= w_star
    rows = {r["wind_speed"]: r for r in cell["rows"]}
    assert rows[5.0]["n_diverged"] == 0 and rows[5.5]["n_diverged"] == 1
    # the cross-track error is linear in W (steady value W / lambda_v, reached without
    # overshoot): the ISE scales as W^2 and stays below (W / lambda_v)^2
    assert rows[5.0]["ise_median"] == pytest.approx(4 * rows[2.5]["ise_median"], rel=0.01)
    assert 0.5 * (5.0 / LAMBDA_V) ** 2 < rows[5.0]["ise_median"] < (5.0 / LAMBDA_V) ** 2


def test_rows_pool_the_seeds_of_their_own_speed(batch):
    """Each row's numbers are those of the single flights of its own speed with every
    seed (the median ISE at 5 m/s among them). Fails if speed_rows reads the batch
    seed-major (``reshape(n_seeds, n_speeds).T``): each row then pools both speeds."""
    rep, flights = batch
    (cell,) = rep["cells"]
    assert [r["wind_speed"] for r in cell["rows"]] == BATCH_SPEEDS
    for row in cell["rows"]:
        own = [flights[(row["wind_speed"], s)] for s in BATCH_SEEDS]
        ise = [f["ise"] for f in own]
        assert np.ptp(ise) > 0.1 * min(ise)  # the seeds differ, so an exchange shows
        assert not any(f["diverged"] for f in own)
        assert row["n_flights"] == 3 and row["n_diverged"] == 0 and row["frac_diverged"] == 0
        assert row["ise_median"] == pytest.approx(np.median(ise), rel=1e-9)
        pitch = max(f["peak_pitch"] for f in own)
        assert row["peak_pitch_max"] == pytest.approx(pitch, rel=1e-9)
        assert row["peak_roll_max"] == 0.0  # the nonholonomic plant does not roll
        sat = np.mean([f["saturation"] for f in own])
        assert row["saturation_mean"] == pytest.approx(sat, abs=1e-12)


def test_limits_of_flown_rows_follow_the_single_flights(batch):
    """With a pitch limit between the single flights' peak pitch at 3 and at 5 m/s, the
    attitude limit is 3 m/s and the divergence limit the grid's top. Fails if
    ``limit_attitude`` ignores the pitch limit or ``limit_diverged`` applies it."""
    rep, flights = batch
    (cell,) = rep["cells"]
    peak = {w: max(flights[(w, s)]["peak_pitch"] for s in BATCH_SEEDS) for w in BATCH_SPEEDS}
    limit = (peak[3.0] + peak[5.0]) / 2
    assert peak[3.0] < limit < peak[5.0] < envelope.PITCH_LIMIT
    assert envelope.limits(cell["rows"], pitch_limit=limit) == {
        "limit_diverged": 5.0, "limit_attitude": 3.0,
    }  # fmt: skip
    assert cell["limit_diverged"] == cell["limit_attitude"] == 5.0  # the default limits


def test_speed_rows_pool_only_the_flights_that_flew():
    """Hand-made costs of 3 speeds x 3 seeds, speed-major: one flight diverged at the
    first speed, all three at the last. Fails if the diverged flight's penalty or pitch
    enters the statistics (the ``flew`` mask dropped) or the batch is read seed-major."""
    ise = np.array([1.0, 1e3, 3.0, 10.0, 20.0, 40.0, 1e3, 1e3, 1e3])
    div = np.array([0, 1, 0, 0, 0, 0, 1, 1, 1], bool)
    pitch = np.array([0.1, 2.0, 0.3, 0.4, 0.5, 0.2, 3.0, 3.0, 3.0])
    roll = np.array([0.0, 1.5, 0.2, 0.1, 0.3, 0.0, 1.0, 1.0, 1.0])
    sat = np.array([0.0, 1.0, 0.5, 0.1, 0.2, 0.3, 1.0, 1.0, 1.0])
    z = np.zeros(9)
    rows = envelope.speed_rows(jq.Costs(ise, ise, z, div, pitch, sat, z, roll), [0, 5, 10], 3)
    assert rows[0] == {
        "wind_speed": 0.0, "n_flights": 3, "n_diverged": 1, "frac_diverged": pytest.approx(1 / 3),
        "ise_median": 2.0, "peak_pitch_max": 0.3, "peak_roll_max": 0.2, "saturation_mean": 0.25,
    }  # fmt: skip
    assert rows[1] == {
        "wind_speed": 5.0, "n_flights": 3, "n_diverged": 0, "frac_diverged": 0.0,
        "ise_median": 20.0, "peak_pitch_max": 0.5, "peak_roll_max": 0.3,
        "saturation_mean": pytest.approx(0.2),
    }  # fmt: skip
    assert rows[2] == {
        "wind_speed": 10.0, "n_flights": 3, "n_diverged": 3, "frac_diverged": 1.0,
        "ise_median": None, "peak_pitch_max": None, "peak_roll_max": None,
        "saturation_mean": None,
    }  # fmt: skip


def test_report_round_trips_through_json(report):
    """Fails if a report field is not plain JSON (a tuple, a NumPy integer) or
    check_report changes the report it checks."""
    back = json.loads(json.dumps(report, allow_nan=False))
    assert envelope.check_report(back) is back
    assert back == report


def _bare_report():
    """A report with every field (None), and two cells with every cell field."""
    cell = dict.fromkeys(envelope.CELL_FIELDS)
    return {**dict.fromkeys(envelope.REPORT_FIELDS), "cells": [dict(cell), dict(cell)]}


def test_check_report_names_what_is_missing():
    """Each error branch of check_report, with its message. Fails if a branch is dropped
    (the malformed report passes) or names the wrong field or cell."""
    good = _bare_report()
    assert envelope.check_report(good) is good
    with pytest.raises(ValueError, match=r"^envelope report: expected a JSON object$"):
        envelope.check_report([good])
    bad = _bare_report()
    del bad["seeds"], bad["roll_limit"]
    with pytest.raises(ValueError, match=r"^envelope report: missing seeds, roll_limit$"):
        envelope.check_report(bad)
    bad = _bare_report()
    del bad["cells"][1]["limit_attitude"], bad["cells"][1]["rows"]
    with pytest.raises(
        ValueError, match=r"^envelope report: cells\[1\] misses limit_attitude, rows$"
    ):
        envelope.check_report(bad)


def _row(w, div=0, pitch=0.1, roll=0.1):
    return {"wind_speed": w, "n_diverged": div, "peak_pitch_max": pitch, "peak_roll_max": roll}


def test_limits_walk_the_grid_upward():
    """Hand-made rows with known limits. Fails if the walk does not stop at the first
    failing row (it would skip the diverged row at 3 and return 4) or if an attitude
    excess counts against ``limit_diverged``."""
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
    for laws in ((3,), (), (1, 0)):
        with pytest.raises(ValueError, match=r"^envelope\.laws: accepted 1 and/or 2, got "):
            envelope.envelope(GAINS, CFG, {"line": "line"}, laws, SPEEDS, [0])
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


def test_cli_json_equals_the_library(batch, tmp_path, capsys):
    """The command's JSON is the library's report of the same flights, to the bit, with
    the library's default limits. Fails if the command reads the seeds, speeds or a limit
    otherwise (e.g. a ``--pitch-limit`` default other than ``envelope.PITCH_LIMIT``)."""
    gains = tmp_path / "g.json"
    gains.write_text(json.dumps(GAIN_VALUES))
    args = [
        "envelope", "--gains", str(gains), "--path", "line", "--law", "1", "--wind-speeds",
        "3,5", "--seeds", "0-2", "--turbulence", "0.2", "--wind-coupling", "air-relative",
        "--ii-drag", "nominal", "--start", "trim", "--law1-start", "bumpless", "--duration",
        "30", "--dt", "0.01", "--json", "--x64",
    ]  # fmt: skip
    # the command's Config is built from flags: max_position_error and penalty stay
    # default, as in WIDE
    assert cli_main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out == batch[0]
    assert out["pitch_limit"] == 0.6 and out["roll_limit"] == 0.65  # the documented defaults
