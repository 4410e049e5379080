"""``jaxquad reproduce --quick``: every output exists and parses, Table II equals a direct
``jaxquad.evaluate`` of the same gains and winds, and diverged seeds are counted, not
averaged. The tuning outputs are a small folder written here (no tuning job runs)."""

import argparse
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad import reproduce
from jaxquad.cli import UsageError, _Parser

TUNED = {"lambda_v": 5.0, "alpha_v": 5.0, "mu_v": 3.0, "lam": 30.0, "k_v": 7.0, "k_q": 3.0}
HISTORY = (
    "generation,best,median,worst_finite,frac_diverged,best_so_far,seconds\n"
    "1,0.01,0.1,1000.0,0.5,0.01,1.0\n"
    "2,0.005,0.05,500.0,0.25,0.005,1.0\n"
)


def _parser():
    p = _Parser(prog="jaxquad")
    reproduce.add_cli(p.add_subparsers(dest="command", required=True, parser_class=_Parser))
    return p


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One ``reproduce --quick`` through the CLI parser into a temporary folder."""
    tdir = tmp_path_factory.mktemp("tuning")
    (tdir / "best_gains.json").write_text(json.dumps(TUNED))
    (tdir / "history.csv").write_text(HISTORY)
    out = tmp_path_factory.mktemp("results")
    args = _parser().parse_args(
        ["reproduce", "--quick", "--out", str(out), "--tuning-dir", str(tdir)]
    )
    args.func(args)
    rows = json.loads((out / "table2.json").read_text())
    meta = json.loads((out / "run.json").read_text())
    return out, rows, meta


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
    assert meta["quick"] is True and meta["wall_seconds"] > 0
    assert "-core CPU" in meta["machine"]["summary"]
    assert len(meta["claims"]) >= 8 and all(
        isinstance(c["reproduced"], bool) for c in meta["claims"]
    )
    assert not list(out.glob("*.tmp*")), "atomic writes leave no temporary files"


def test_rows_have_the_required_keys(quick):
    _, rows, _ = quick
    assert isinstance(rows, list) and rows
    for r in rows:
        for k in reproduce.ROW_KEYS:
            assert k in r, k
        assert r["quick"] is True
        assert r["gains"] in reproduce.GAIN_SETS
        assert r["paper_ise"] == reproduce.PAPER_TABLE2[r["law"]][r["wind_speed"]]
    assert {r["variant"] for r in rows} == {"default", *reproduce.QUICK_VARIANTS}
    assert {r["turbulence"] for r in rows} == {0.2, 0.0}
    assert {r["n_seeds"] for r in rows if r["turbulence"] == 0.2} == {len(reproduce.SEEDS_QUICK)}
    assert {r["n_seeds"] for r in rows if r["turbulence"] == 0.0} == {1}
    keys = [(r["variant"], r["gains"], r["law"], r["wind_speed"], r["turbulence"]) for r in rows]
    assert len(keys) == len(set(keys))


def _strong(values):
    return jq.Gains(*(jnp.asarray(float(v), jnp.float64) for v in values))


@pytest.mark.parametrize(
    ("variant", "config_kw", "law", "gains"),
    [
        ("default", {}, 1, "paper"),
        ("default", {}, 2, "tuned"),
        ("default", {}, 2, "paper"),
        ("rigid-body", {"plant": "rigid-body"}, 1, "tuned"),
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
            (row,) = [
                r
                for r in rows
                if (r["variant"], r["gains"], r["law"], r["wind_speed"], r["turbulence"])
                == (variant, gains, law, w, turb)
            ]
            assert row["n_seeds"] == len(sd)
            assert row["n_diverged"] == int(div[i].sum())
            ok = ise[i][~div[i]]
            if ok.size == 0:
                assert row["ise_mean"] is None and row["ise_std"] is None
            else:
                np.testing.assert_allclose(row["ise_mean"], ok.mean(), rtol=1e-9)
                np.testing.assert_allclose(row["ise_std"], ok.std(), rtol=1e-9, atol=1e-15)


def test_diverged_seeds_are_counted_not_averaged(quick):
    out, rows, _ = quick
    penalty = jq.Config().penalty
    for r in rows:
        assert r["ise_mean"] is None or r["ise_mean"] < penalty
        if r["n_diverged"] == r["n_seeds"]:
            assert r["ise_mean"] is None
    # the paper's law-2 gains diverge on the default path (spec section 5), and so does
    # the rigid-body plant: every seed is counted, none averaged
    law2 = [r for r in rows if (r["variant"], r["gains"], r["law"]) == ("default", "paper", 2)]
    assert all(r["n_diverged"] == r["n_seeds"] > 0 and r["ise_mean"] is None for r in law2)
    assert all(r["diverged_at_median"] is not None for r in law2)
    rigid = [r for r in rows if r["variant"] == "rigid-body" and r["gains"] == "paper"]
    assert sum(r["n_diverged"] for r in rigid) > 0
    assert "**diverged 2/2**" in (out / "table2.md").read_text()


def test_rows_average_only_the_flights_that_flew():
    """A batch with one diverged seed: the mean and std are over the others."""
    seeds = (7, 8, 9)
    n = len(reproduce.SPEEDS) * len(seeds)
    ise = np.full(n + len(reproduce.SPEEDS), 0.01)
    div = np.zeros(n + len(reproduce.SPEEDS), bool)
    ise[1], div[1] = 1e3, True  # W = 0, second seed
    ise[2] = 0.04
    costs = jq.Costs(jnp.asarray(ise), jnp.asarray(ise), jnp.asarray(ise), jnp.asarray(div))
    var = reproduce.VARIANTS[0]
    cfg = var.config(1, None)
    rows = reproduce._rows_of(costs, var, "paper", 1, seeds, cfg, False, "float64")
    r0 = rows[0]
    assert (r0["wind_speed"], r0["turbulence"], r0["n_seeds"], r0["n_diverged"]) == (0.0, 0.2, 3, 1)
    assert r0["ise_mean"] == pytest.approx(0.025) and r0["ise_std"] == pytest.approx(0.015)
    assert "[1/3 diverged" in reproduce._cell(r0)


def test_cli_errors_are_one_line():
    with pytest.raises(UsageError):
        _parser().parse_args(["reproduce", "--bogus"])
    args = _parser().parse_args(["reproduce", "--quick"])
    assert isinstance(args, argparse.Namespace) and args.quick and args.out == "results"


def test_missing_tuning_outputs_and_job_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        reproduce.run(
            tmp_path / "out", quick=True, tuning_dir=str(tmp_path / "none"),
            job_file=str(tmp_path / "missing.toml"),
        )  # fmt: skip
