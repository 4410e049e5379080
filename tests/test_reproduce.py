"""``jaxquad reproduce``: every output of a ``--quick`` run exists and parses, Table II
equals a direct ``jaxquad.evaluate`` of the same gains and winds, diverged seeds are
counted, not averaged; the checks made before any computing (float64, the output folder,
the tuning outputs) and the claims. The tuning outputs of the quick run are a small folder
written here (no tuning job runs)."""

import json
import math
import os
import subprocess
import sys
import tempfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad import reproduce
from jaxquad.cli import build_parser
from jaxquad.cli._common import UsageError
from jaxquad.reproduce import _claims, _figures, _run, _tables, _tuned
from jaxquad.reproduce import _flight as flight
from jaxquad.reproduce._flight import flight_markdown
from jaxquad.reproduce._rows import rows_of

TUNED = {"lambda_v": 5.0, "alpha_v": 5.0, "mu_v": 3.0, "lam": 30.0, "k_v": 7.0, "k_q": 3.0}
# the paper's gains with mu_v = 3.13 (docs/model.md §9: flies law 2 up to W = 5)
FLIGHT_TUNED = {"lambda_v": 5.0, "alpha_v": 5.0, "mu_v": 3.13, "lam": 30.0, "k_v": 7.0, "k_q": 3.0}
HISTORY = (
    "generation,best,median,worst_finite,frac_diverged,best_so_far,seconds\n"
    "1,0.01,0.1,1000.0,0.5,0.01,1.0\n"
    "2,0.005,0.05,500.0,0.25,0.005,1.0\n"
)


def _tuning_dir(folder, gains=TUNED):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "best_gains.json").write_text(json.dumps(gains))
    (folder / "history.csv").write_text(HISTORY)
    return folder


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One ``reproduce --quick`` through the CLI parser into a temporary folder."""
    tdir = _tuning_dir(tmp_path_factory.mktemp("tuning"))
    fdir = _tuning_dir(tmp_path_factory.mktemp("flight_tuning"), FLIGHT_TUNED)
    out = tmp_path_factory.mktemp("results")
    args = build_parser().parse_args(
        ["reproduce", "--quick", "--out", str(out), "--tuning-dir", str(tdir),
         "--flight-tuning-dir", str(fdir)]
    )  # fmt: skip
    args.func(args)
    rows = json.loads((out / "table2.json").read_text())
    meta = json.loads((out / "run.json").read_text())
    return out, rows, meta


@pytest.mark.slow
def test_every_output_exists_and_parses(quick):
    out, rows, meta = quick
    # every output but the head-wind figure (its variant is flown by the full run only)
    assert set(meta["outputs"]) == set(reproduce.OUTPUTS) - {"headwind_line.png"}
    for name in meta["outputs"]:
        data = (out / name).read_bytes()
        assert len(data) > 1000, name
        if name.endswith(".png"):
            assert data[:8] == b"\x89PNG\r\n\x1a\n", name
    md = (out / "table2.md").read_text()
    assert "QUICK SMOKE RUN" in md and "diverged" in md
    for v in ("default", *reproduce.QUICK_VARIANTS):
        assert f"## {v}:" in md
    assert meta["quick"] is True and meta["wall_seconds"] > 0 and meta["out"] == str(out)
    assert "-core CPU" in meta["machine"]["summary"]
    assert len(meta["claims"]) >= 8 and all(
        isinstance(c["reproduced"], bool) for c in meta["claims"]
    )
    assert meta["figures"]["ga_convergence.png"].count(f"{jq.Config().penalty:g} m^2") == 1
    # the rigid-body figures: roll held at zero beside the side-slip loop, and one flight
    # of Config.flight() with the flight-tuned gains (given here, so it is drawn)
    assert "rigid_body_flight.png" in meta["figures"] and meta["figures_skipped"] == {}
    cap = meta["figures"]["rigid_body_flight.png"]
    assert "Config.flight()" in cap and "flight-tuned" in cap and "law 2" in cap
    assert "mean wind 10 m/s" in cap and "Peak roll" in cap
    rb = meta["figures"]["rigid_body.png"]
    assert "variant rigid-body)" in rb and "variant rigid-body-lateral" in rb
    assert not list(out.glob(".*.tmp-*")), "atomic writes leave no temporary files"


@pytest.mark.slow
def test_rows_have_the_required_keys(quick):
    _, all_rows, _ = quick
    assert isinstance(all_rows, list) and all_rows
    rows = [r for r in all_rows if r["variant"] != flight.ROBUST_VARIANT]
    for r in rows:
        for k in reproduce.ROW_KEYS:
            assert k in r, k
        assert r["quick"] is True
        in_flight = r["variant"] in flight.PLANTS
        sets = flight.TABLE_GAIN_SETS if in_flight else reproduce.GAIN_SETS
        assert r["gains"] in sets
        assert r["paper_ise"] == reproduce.PAPER_TABLE2[r["law"]][r["wind_speed"]]
    assert {r["variant"] for r in all_rows} == {
        "default", *reproduce.QUICK_VARIANTS, flight.VARIANT, flight.NONHOLONOMIC_VARIANT,
        flight.ROBUST_VARIANT,
    }  # fmt: skip
    assert "rigid-body-lateral" in reproduce.QUICK_VARIANTS
    assert {r["turbulence"] for r in rows} == {0.2, 0.0}
    assert {r["n_seeds"] for r in rows if r["turbulence"] == 0.2} == {len(reproduce.SEEDS_QUICK)}
    assert {r["n_seeds"] for r in rows if r["turbulence"] == 0.0} == {1}
    keys = [(r["variant"], r["gains"], r["law"], r["wind_speed"], r["turbulence"]) for r in rows]
    assert len(keys) == len(set(keys))


def _row(rows, variant, gains, law, w, turb):
    """The one row of ``rows`` with these keys (asserted to be exactly one)."""
    (row,) = [
        r
        for r in rows
        if (r["variant"], r["gains"], r["law"], r["wind_speed"], r["turbulence"])
        == (variant, gains, law, w, turb)
    ]
    return row


def _strong(values):
    return jq.Gains(*(jnp.asarray(float(v), jnp.float64) for v in values))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("variant", "config_kw", "law", "gains"),
    [
        ("default", {}, 1, "paper"),
        ("default", {}, 2, "tuned"),
        ("default", {}, 2, "paper"),
        ("rigid-body", {"plant": "rigid-body"}, 1, "tuned"),
        (
            "rigid-body-lateral",
            {"plant": "rigid-body", "lateral": "ground", "bank_limit": 0.8},
            1,
            "paper",
        ),
        ("air-relative", {"wind_coupling": "air-relative"}, 1, "paper"),
    ],
)
def test_table_equals_direct_evaluate(quick, variant, config_kw, law, gains):
    _, rows, _ = quick
    values = jq.Gains.paper().to_dict() if gains == "paper" else TUNED
    g = _strong(jq.Gains.from_dict(values))
    cfg = jq.Config(law=law, duration=reproduce.QUICK_DURATION, **config_kw)
    seeds = list(reproduce.SEEDS_QUICK)
    speeds = [0.0, 1.0, 5.0, 10.0]
    for turb, sd in ((0.2, seeds), (0.0, seeds[:1])):
        winds = jq.wind_batch(speeds, sd, direction=math.pi / 2, turbulence=turb)
        # the table flies the turbulent and turbulence-free winds in one batch
        both = reproduce.table_winds(speeds, seeds)
        lo = 0 if turb else len(speeds) * len(seeds)
        for a, b in zip(jax.tree.leaves(winds), jax.tree.leaves(both), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[lo : lo + len(a)])
        costs = jq.evaluate(g, cfg, both)
        ise = np.asarray(costs.ise)[lo : lo + len(speeds) * len(sd)].reshape(len(speeds), -1)
        div = np.asarray(costs.diverged)[lo : lo + len(speeds) * len(sd)].reshape(len(speeds), -1)
        for i, w in enumerate(speeds):
            row = _row(rows, variant, gains, law, w, turb)
            assert row["n_seeds"] == len(sd)
            assert row["n_diverged"] == int(div[i].sum())
            ok = ise[i][~div[i]]
            if ok.size == 0:
                assert row["ise_mean"] is None and row["ise_std"] is None
            else:
                np.testing.assert_allclose(row["ise_mean"], ok.mean(), rtol=1e-9)
                np.testing.assert_allclose(row["ise_std"], ok.std(), rtol=1e-9, atol=1e-15)


def _flight_row(rows, gains, law, w, turb, variant=flight.VARIANT):
    return _row(rows, variant, gains, law, w, turb)


@pytest.mark.slow
@pytest.mark.parametrize("variant", [flight.VARIANT, flight.NONHOLONOMIC_VARIANT])
def test_flight_rows_exist_and_equal_direct_evaluate(quick, variant):
    _, rows, meta = quick
    plant = flight.PLANTS[variant]
    fl = [r for r in rows if r["variant"] == variant]
    keys = [(r["gains"], r["law"], r["wind_speed"], r["turbulence"]) for r in fl]
    assert sorted(keys) == sorted(
        (g, law, w, t)
        for g in flight.TABLE_GAIN_SETS
        for law in (1, 2)
        for w in reproduce.SPEEDS
        for t in (0.2, 0.0)
    )
    # the rigid body is the preset itself; the nonholonomic rows are its idealisation
    preset = jq.Config.flight() if plant == "rigid-body" else jq.Config.flight(plant=plant)
    assert preset.plant == plant
    for r in fl:
        for k in (
            "plant", "lateral", "bank_limit", "lateral_gain", "lateral_rate", "kp_phi",
            "kd_phi", "start", "actuators", "control", "delay", "altitude_ki", "wind_coupling",
        ):  # fmt: skip
            assert r[k] == getattr(preset, k), k
        assert r["duration"] == flight.QUICK_DURATION and r["quick"] is True
        for k in ("peak_pitch_max", "peak_roll_max", "saturation_mean", "effort_mean"):
            assert (r[k] is None) == (r["ise_mean"] is None), k
        if r["ise_mean"] is not None:
            assert 0 <= r["peak_pitch_max"] < preset.max_tilt and 0 <= r["saturation_mean"] <= 1
    assert meta["flight"]["table_gain_sets"] == list(flight.TABLE_GAIN_SETS)
    assert meta["flight"]["flight_tuned"]["gains"] == FLIGHT_TUNED
    assert meta["flight"]["plants"] == flight.PLANTS
    # one row against a direct evaluate on this plant (same seeds and duration)
    seeds = list(reproduce.SEEDS_QUICK)
    cfg = jq.Config.flight(law=2, duration=flight.QUICK_DURATION, plant=plant)
    winds = jq.wind_batch([5.0], seeds, direction=math.pi / 2, turbulence=0.2)
    c = jq.evaluate(_strong(jq.Gains.from_dict(FLIGHT_TUNED)), cfg, winds)
    div = np.asarray(c.diverged)
    row = _flight_row(rows, "flight-tuned", 2, 5.0, 0.2, variant)
    assert row["n_seeds"] == len(seeds) and row["n_diverged"] == int(div.sum())
    assert not div.all(), "the compared row must have flights that flew"
    np.testing.assert_allclose(row["ise_mean"], np.asarray(c.ise)[~div].mean(), rtol=1e-9)
    for k, v in (("peak_pitch_max", c.peak_pitch), ("peak_roll_max", c.peak_roll)):
        np.testing.assert_allclose(row[k], np.asarray(v)[~div].max(), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(
        row["saturation_mean"], np.asarray(c.saturation)[~div].mean(), rtol=1e-9, atol=1e-15
    )


@pytest.mark.slow
def test_flight_section_flies_both_plants_and_reports_peak_roll(quick):
    """The rigid body banks (peak roll > 0, within the bank limit plus the roll loop's
    overshoot and the tilt bound); the nonholonomic plant has no roll (peak roll 0)."""
    out, rows, meta = quick
    preset = jq.Config.flight()
    flew = {v: [r for r in rows if r["variant"] == v and r["ise_mean"] is not None]
            for v in flight.PLANTS}  # fmt: skip
    assert all(flew.values()), "each plant has rows that flew"
    assert all(r["peak_roll_max"] == 0.0 for r in flew[flight.NONHOLONOMIC_VARIANT])
    rigid = flew[flight.VARIANT]
    assert all(0 < r["peak_roll_max"] < preset.max_tilt for r in rigid)
    # in wind the rigid body banks: at W = 10 m/s every row that flew rolls by > 0.05 rad
    assert all(r["peak_roll_max"] > 0.05 for r in rigid if r["wind_speed"] == 10.0)
    assert {(t["variant"], t["law"]) for t in meta["flight"]["timings"]} == {
        (v, law) for v in flight.PLANTS for law in (1, 2)
    }
    md = (out / "table2.md").read_text()
    section = md[md.index("## flight:") :]
    assert "rigid body + side-slip loop: ISE" in section and "nonholonomic: ISE" in section
    assert 'Config.flight(plant="nonholonomic")' in section
    assert section.count("| ISE rigid / nonholonomic |") == len(flight.TABLE_GAIN_SETS)
    assert "| paper | 1 | nonholonomic |" in section
    assert "| paper | 1 | rigid body + side-slip loop |" in section


@pytest.mark.slow
def test_flight_robustness_rows(quick):
    out, rows, _ = quick
    rb = [r for r in rows if r["variant"] == flight.ROBUST_VARIANT]
    groups = dict(flight.WIND_GROUPS)
    assert sorted((r["gains"], r["law"], r["wind_group"]) for r in rb) == sorted(
        (g, law, name) for g in flight.ROBUST_GAIN_SETS for law in (1, 2) for name in groups
    )
    grid = [0.0, 0.005]  # --quick walks the 5 ms grid up to 5 ms
    assert flight.QUICK_MAX_DELAY == grid[-1]
    for r in rb:
        assert (r["plant"], r["lateral"]) == ("rigid-body", "air")  # Config.flight()
        assert r["wind_speeds"] == list(groups[r["wind_group"]])
        assert r["n_flights"] == len(reproduce.SEEDS_QUICK) * len(r["wind_speeds"])
        assert r["delay_grid_max"] == grid[-1]
        assert r["delays_flown"] == grid[: len(r["delays_flown"])]
        first = r["first_diverged_delay"]
        if first is None:  # no flight of the group diverged on the walked grid
            assert r["delay_margin"] == grid[-1] and r["delays_flown"] == grid
        else:  # the first-failure rule
            i = grid.index(first)
            assert r["delay_margin"] == (grid[i - 1] if i else None)
            assert first in r["delays_flown"] and r["n_diverged_at_first"] > 0
        assert [(c["mass_scale"], c["drag_scale"]) for c in r["corners"]] == [
            (0.8, 0.6), (0.8, 1.6), (1.2, 0.6), (1.2, 1.6),
        ]  # fmt: skip
        assert r["nominal"]["mass_scale"] == r["nominal"]["drag_scale"] == 1.0
        for c in (r["nominal"], *r["corners"]):  # the rigid body rolls: peak roll > 0
            assert (c["peak_roll_max"] is None) == (c["ise_mean"] is None)
            assert c["ise_mean"] is None or c["peak_roll_max"] > 0
    # the nominal plant is the flight table's flight: its pooled ISE mean over the group
    for g in ("paper", "flight-tuned"):
        for law in (1, 2):
            for name, ws in groups.items():
                (r,) = [x for x in rb if (x["gains"], x["law"], x["wind_group"]) == (g, law, name)]
                t = [_flight_row(rows, g, law, w, 0.2) for w in ws]
                assert r["nominal"]["n_diverged"] == sum(x["n_diverged"] for x in t)
                flew = [(x["ise_mean"], x["n_seeds"] - x["n_diverged"]) for x in t if x["ise_mean"]]
                if not flew:
                    assert r["nominal"]["ise_mean"] is None
                    continue
                pooled = sum(m * k for m, k in flew) / sum(k for _, k in flew)
                np.testing.assert_allclose(r["nominal"]["ise_mean"], pooled, rtol=1e-9)
    md = (out / "table2.md").read_text()
    assert "## flight:" in md and "### robustness of the rigid body" in md
    assert "(c) flight-tuned gains" in md and "peak pitch, peak roll" in md
    assert "--quick walks the grid only up to 5 ms" in md


@pytest.mark.slow
def test_flight_markdown_says_when_flight_tuned_gains_are_missing(quick, tmp_path):
    values, note = _tuned.flight_tuned(str(tmp_path))
    assert values is None and "not found" in note and "skipped" in note
    _, rows, meta = quick
    fl = [r for r in rows if r["variant"] in flight.PLANTS and r["gains"] != "flight-tuned"]
    rb = [r for r in rows if r["variant"] == flight.ROBUST_VARIANT]
    rb = [r for r in rb if r["gains"] != "flight-tuned"]
    fmeta = dict(
        meta["flight"],
        table_gain_sets=["paper", "paper-damped"],
        robustness_gain_sets=["paper", "tuned"],
        flight_tuned={"dir": str(tmp_path), "note": note, "gains": None},
    )
    md = flight_markdown(fl, rb, fmeta)
    assert f"*Flight-tuned gains: {note}.*" in md
    assert "(c) flight-tuned" not in md and "| flight-tuned |" not in md
    assert "(a) paper's gains" in md and "| tuned | 1 |" in md


@pytest.mark.slow
def test_diverged_seeds_are_counted_not_averaged(quick):
    out, rows, _ = quick
    rows = [r for r in rows if r["variant"] != flight.ROBUST_VARIANT]
    penalty = jq.Config().penalty
    for r in rows:
        assert r["ise_mean"] is None or r["ise_mean"] < penalty
        if r["n_diverged"] == r["n_seeds"]:
            assert r["ise_mean"] is None
    # the paper's law-2 gains diverge on the default path (docs/model.md §22), and so does
    # the rigid-body plant: every seed is counted, none averaged
    law2 = [r for r in rows if (r["variant"], r["gains"], r["law"]) == ("default", "paper", 2)]
    assert all(r["n_diverged"] == r["n_seeds"] > 0 and r["ise_mean"] is None for r in law2)
    assert all(r["diverged_at_median"] is not None for r in law2)
    rigid = [r for r in rows if r["variant"] == "rigid-body" and r["gains"] == "paper"]
    assert sum(r["n_diverged"] for r in rigid) > 0
    assert "**diverged 2/2**" in (out / "table2.md").read_text()


@pytest.mark.slow
def test_every_claim_on_the_quick_rows_is_an_entry_or_not_applicable(quick):
    _, rows, meta = quick
    entries = [claim(_claims.Facts(rows, meta["steady_state_error"])) for claim in reproduce.CLAIMS]
    for e in entries:
        assert e is None or (tuple(e) == reproduce.CLAIM_KEYS and isinstance(e["reproduced"], bool))
    assert [e for e in entries if e is not None] == meta["claims"]
    # --quick flies no line-headwind: its three per-case claims x 2 gain sets are left out
    assert sum(e is None for e in entries) == 6
    # the quick run flies both rigid-body variants: the side-slip claim is evaluated, and
    # holds (law 1, paper's gains: the loop flies within 1.2x the nonholonomic ISE)
    (lateral,) = [c for c in meta["claims"] if "side-slip loop" in c["claim"]]
    assert lateral == _claims.rigid_body_flies_with_side_slip_loop(
        _claims.Facts(rows, meta["steady_state_error"])
    )
    assert lateral["reproduced"] is True, lateral["evidence"]
    assert "roll held at zero, diverged: W=0: 2/2" in lateral["evidence"]


def test_rows_average_only_the_flights_that_flew():
    """A batch with one diverged seed: the mean and std are over the others."""
    seeds = (7, 8, 9)
    n = len(reproduce.SPEEDS) * len(seeds)
    ise = np.full(n + len(reproduce.SPEEDS), 0.01)
    div = np.zeros(n + len(reproduce.SPEEDS), bool)
    ise[1], div[1] = 1e3, True  # W = 0, second seed
    ise[2] = 0.04
    zero = jnp.zeros_like(jnp.asarray(ise))
    costs = jq.Costs(
        jnp.asarray(ise), jnp.asarray(ise), jnp.asarray(ise), jnp.asarray(div), zero, zero, zero,
        zero,
    )  # fmt: skip
    var = reproduce.VARIANTS[0]
    cfg = var.config(1, None)
    rows = rows_of(costs, var, "paper", 1, seeds, cfg, False, "float64")
    r0 = rows[0]
    assert (r0["wind_speed"], r0["turbulence"], r0["n_seeds"], r0["n_diverged"]) == (0.0, 0.2, 3, 1)
    assert r0["ise_mean"] == pytest.approx(0.025) and r0["ise_std"] == pytest.approx(0.015)
    assert "[1/3 diverged" in _tables.cell(r0)


def _paper_rows(variant="default"):
    """Rows whose means are the paper's Table II, for every gain set, law and W."""
    return [
        {"variant": variant, "gains": g, "law": law, "wind_speed": w, "turbulence": 0.2,
         "ise_mean": reproduce.PAPER_TABLE2[law][w], "ise_std": 0.0, "n_seeds": 16,
         "n_diverged": 0, "diverged_at_median": None}
        for g in reproduce.GAIN_SETS for law in (1, 2) for w in reproduce.SPEEDS
    ]  # fmt: skip


def test_claims_are_checked_one_function_each():
    rows = _paper_rows()
    steady = [
        {"variant": "default", "gains": g, "law": law, "wind_speed": w,
         "mean_planar_error_last_third": (0.01 + w / 10) if law == 1 else 0.01}
        for g in reproduce.GAIN_SETS for law in (1, 2) for w in reproduce.SPEEDS
    ]  # fmt: skip
    facts = _claims.Facts(rows, steady)
    entries = {claim: claim(facts) for claim in reproduce.CLAIMS}
    for e in entries.values():
        assert e is None or (tuple(e) == reproduce.CLAIM_KEYS and isinstance(e["reproduced"], bool))
    # the paper's own numbers reproduce the paper's Table II and its claims on it
    assert _claims.table2_law1(facts)["reproduced"] and _claims.table2_law2(facts)["reproduced"]
    assert _claims.law1_tracks_without_wind(facts)["reproduced"]
    assert _claims.law2_flies_with_paper_gains(facts)["reproduced"]
    assert _claims.law1_error_grows_with_wind(facts)["reproduced"]
    assert _claims.law2_cancels_steady_error(facts, "default", "tuned")["reproduced"]
    assert _claims.printed_ii_tracks(facts) is None  # variant ii-paper-form not flown
    assert _claims.law2_beats_law1(facts, "line-headwind", "tuned") is None
    assert [e for e in entries.values() if e is not None] == reproduce.check_claims(rows, steady)
    # a diverged row is counted: law 2 no longer flies every seed with the paper's gains
    rows[len(reproduce.SPEEDS) + 3].update(n_diverged=1)
    assert rows[len(reproduce.SPEEDS) + 3]["law"] == 2
    assert not _claims.law2_flies_with_paper_gains(_claims.Facts(rows, steady))["reproduced"]


def _scaled_rows(variant, factor=1.0, diverged=False):
    """Rows of law 1, paper's gains: the paper's ISE x ``factor``, or all diverged."""
    rows = [r for r in _paper_rows(variant) if (r["gains"], r["law"]) == ("paper", 1)]
    for r in rows:
        r["ise_mean"] = None if diverged else r["ise_mean"] * factor
        r["n_diverged"] = r["n_seeds"] if diverged else 0
    return rows


def test_side_slip_claim_needs_both_rigid_variants_and_checks_each_part():
    claim = _claims.rigid_body_flies_with_side_slip_loop
    base = _paper_rows()
    held = _scaled_rows("rigid-body", diverged=True)
    lateral = _scaled_rows("rigid-body-lateral", 1.15)
    assert claim(_claims.Facts(base, [])) is None
    assert claim(_claims.Facts(base + lateral, [])) is None  # roll held at zero not flown
    e = claim(_claims.Facts(base + held + lateral, []))
    assert tuple(e) == reproduce.CLAIM_KEYS and e["reproduced"] is True
    assert "W=10: 1.15" in e["evidence"] and "W=0: 16/16" in e["evidence"]
    assert e in reproduce.check_claims(base + held + lateral, [])
    # the side-slip loop's ISE above 1.2x the nonholonomic plant's at one W
    worse = _scaled_rows("rigid-body-lateral", 1.15)
    worse[3]["ise_mean"] = 1.25 * reproduce.PAPER_TABLE2[1][10.0]
    assert claim(_claims.Facts(base + held + worse, []))["reproduced"] is False
    # one flight of the side-slip loop diverges
    lost = _scaled_rows("rigid-body-lateral", 1.0)
    lost[1]["n_diverged"] = 1
    assert claim(_claims.Facts(base + held + lost, []))["reproduced"] is False
    # roll held at zero flies (fewer than half of the flights diverge at W = 5)
    flies = _scaled_rows("rigid-body", diverged=True)
    flies[2].update(ise_mean=0.1, n_diverged=7)
    assert claim(_claims.Facts(base + flies + lateral, []))["reproduced"] is False


def test_rigid_body_flight_figure_is_skipped_without_flight_tuned_gains():
    note = "results/tuning/flight/best_gains.json not found: the flight-tuned rows are skipped"
    meta = {"flight": {"flight_tuned": {"dir": "x", "note": note, "gains": None}}}
    why = _figures.flight_figure_skip(meta)
    assert why is not None and note in why
    meta["flight"]["flight_tuned"]["gains"] = FLIGHT_TUNED
    assert _figures.flight_figure_skip(meta) is None
    assert "rigid_body_flight.png" in reproduce.FIGURES and "rigid_body_flight.png" in (
        reproduce.OUTPUTS
    )


def test_cli_errors_are_one_line():
    with pytest.raises(UsageError):
        build_parser().parse_args(["reproduce", "--bogus"])
    args = build_parser().parse_args(["reproduce", "--quick"])
    assert args.quick and args.out is None and args.x64
    assert (
        args.tuning_dir
        == reproduce.DEFAULT_TUNING_DIR
        == os.path.join("results", "tuning", "paper")
    )


def test_missing_tuning_outputs_and_job_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="neither a file nor a bundled job"):
        reproduce.run(
            tmp_path / "out", quick=True, tuning_dir=str(tmp_path / "none"),
            job=str(tmp_path / "missing.toml"),
        )  # fmt: skip


def test_run_needs_float64(tmp_path):
    """A process with x64 off (no conftest there): a ValueError before any file is made."""
    code = (
        "import sys; from jaxquad import reproduce\n"
        "try:\n    reproduce.run(sys.argv[1], quick=True)\n"
        "except ValueError as e:\n    print(e)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}
    out = tmp_path / "never"
    p = subprocess.run(
        [sys.executable, "-c", code, str(out)], capture_output=True, text=True, env=env,
        cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert p.stdout.strip() == reproduce.X64_ERROR, p.stderr
    assert not out.exists()


def test_quick_without_out_writes_into_a_new_temporary_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    a, b = _run.output_folder(None, True), _run.output_folder(None, True)
    try:
        assert a != b and os.path.isdir(a) and os.path.isdir(b)
        for d in (a, b):
            assert os.path.dirname(d) == tempfile.gettempdir()
            assert os.path.basename(d).startswith(reproduce.QUICK_PREFIX)
    finally:
        os.rmdir(a)
        os.rmdir(b)
    assert _run.output_folder(None, False) == "results" and (tmp_path / "results").is_dir()


def test_quick_refuses_a_full_reproductions_folder(tmp_path):
    full, old_quick = tmp_path / "full", tmp_path / "quick"
    for folder, flag in ((full, False), (old_quick, True)):
        folder.mkdir()
        (folder / "run.json").write_text(json.dumps({"quick": flag}))
    with pytest.raises(ValueError, match="holds a full reproduction") as e:
        reproduce.run(full, quick=True)
    assert str(full) in str(e.value)
    assert json.loads((full / "run.json").read_text()) == {"quick": False}
    assert _run.output_folder(old_quick, True) == str(old_quick)  # a quick run's folder is fine
    assert _run.output_folder(full, False) == str(full)  # the full run rewrites its own


class _Say:
    stream = None

    def __init__(self):
        self.said = []

    def __call__(self, msg):
        self.said.append(msg)


@pytest.mark.parametrize(
    ("quick", "present", "retune", "ran"),
    [
        (True, False, False, "smoke"),
        (False, False, False, "paper"),
        (False, True, False, None),
        (False, True, True, "paper"),
    ],
)
def test_missing_tuning_outputs_run_the_bundled_job(
    tmp_path, monkeypatch, quick, present, retune, ran
):
    """Missing outputs: the bundled paper job (smoke under --quick) runs into OUT/tuning."""
    from jaxquad import tuning

    calls = []

    def fake_run_job(job, out, resume=False, log=None):
        calls.append((job.name, out, resume))
        _tuning_dir(tmp_path / out)

    monkeypatch.setattr(tuning, "run_job", fake_run_job)
    monkeypatch.chdir(tmp_path)
    given = _tuning_dir(tmp_path / "given") if present else tmp_path / "absent"
    say = _Say()
    folder = _tuned.ensure_tuned(str(given), None, retune, quick, "out", say)
    if ran is None:
        assert calls == [] and folder == str(given)
    else:
        assert calls == [(ran, os.path.join("out", "tuning", ran), False)]
        assert folder == os.path.join("out", "tuning", ran)
        assert any(f"bundled {ran!r} job" in m for m in say.said) == quick
    assert _tuned.read_tuned(folder)["gains"] == TUNED
