"""The search phase a job chooses (``[search]``, docs/model.md §19): the section's keys and
errors, ``--search`` / ``--search-seed``, the search seed apart from the plants' seed, and
CMA-ES on the smoke job: killed and resumed it gives bitwise the uninterrupted run, and a
checkpoint of one search is not resumed by another."""

import json
import os

import numpy as np
import pytest
from _jobs import make_job
from _streams import KillAt

from jaxquad import tuning
from jaxquad.cli import main
from jaxquad.tuning import _checkpoint

ROOT = os.path.join(os.path.dirname(__file__), "..")
SMOKE = os.path.join(ROOT, "tuning", "smoke.toml")
OUTPUTS = ("best_gains.json", "heldout.json", "summary.json", "history.csv", "refine.csv")


@pytest.mark.parametrize(
    "text, match",
    [
        ("[search]\nmethod = 'pso'\n", r'^search\.method: accepted "ga" or "cmaes", got \'pso\'$'),
        ("[search]\nmethod = 1\n", r'^search\.method: accepted "ga" or "cmaes", got 1$'),
        ("[search]\nsigma = 0\n", r"^search\.sigma: must be > 0, got 0$"),
        ("[search]\nsigma = 2.0\n", r"^search\.sigma: accepted range \(0, 1\]"),
        ("[search]\nseed = -1\n", r"^search\.seed: must be >= 0, got -1$"),
        ("[search]\nseed = 1.5\n", r"^search\.seed: expected an integer"),
        ("[search]\npopulation = 8\n", r"^search\.population: unknown key; accepted: method, "),
        ("search = 'cmaes'\n", r"^search: expected a table"),
    ],
)
def test_bad_search_section_names_the_key(tmp_path, text, match):
    with pytest.raises(tuning.JobError, match=match):
        make_job(tmp_path, text)


def test_search_defaults_and_settings(tmp_path):
    plain = make_job(tmp_path, "seed = 4\n")
    assert (plain.search, plain.search_key, plain.sigma) == ("ga", 4, 0.25)
    assert plain.search_settings() == {"method": "ga", "seed": 4}
    job = make_job(tmp_path, "seed = 4\n[search]\nmethod = 'cmaes'\nseed = 9\nsigma = 0.4\n")
    assert job.search_settings() == {"method": "cmaes", "seed": 9, "sigma": 0.4}
    assert job.cma.pop_size == job.ga.pop_size == 64 and job.cma.sigma == 0.4
    every = {tuning.find_job(name).search for name in tuning.bundled_jobs()}
    assert every <= set(tuning.SEARCHES)


def test_search_seed_leaves_the_training_batch_alone():
    flight = tuning.find_job("flight")  # a randomised job: its plants come from its seed
    other = tuning.with_search(flight, "cmaes", 5)
    assert (other.search, other.search_key, other.seed) == ("cmaes", 5, flight.seed)
    assert other.source_hash == flight.source_hash
    for a, b in zip(tuning.plant_draws(flight, 8), tuning.plant_draws(other, 8), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert tuning.with_search(flight) == flight
    with pytest.raises(tuning.JobError, match=r'^search\.method: accepted "ga" or "cmaes"'):
        tuning.with_search(flight, "nelder-mead")


@pytest.mark.parametrize(
    "flags, needle",
    [(["--search", "pso"], "--search: invalid choice: 'pso'"),
     (["--search-seed", "x"], "--search-seed: invalid int value: 'x'")],
)  # fmt: skip
def test_bad_search_flags_one_line_exit_2(tmp_path, capsys, flags, needle):
    assert main(["tune", "smoke", "--out", str(tmp_path / "o"), *flags]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], lines
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- CMA-ES runs


@pytest.fixture(scope="module")
def cma_smoke(tmp_path_factory):
    """The smoke job searched by CMA-ES, uninterrupted: (job, its folder)."""
    job = tuning.with_search(tuning.load_job(SMOKE), "cmaes")
    out = str(tmp_path_factory.mktemp("cma") / "ref")
    tuning.run_job(job, out, log=KillAt("no such line"))
    return job, out


@pytest.mark.slow
def test_cmaes_job_outputs_search_and_its_checkpoint(cma_smoke):
    job, out = cma_smoke
    summary = json.loads(open(os.path.join(out, "summary.json")).read())
    assert summary["search"] == {"method": "cmaes", "seed": 0, "sigma": 0.25}
    assert summary["population"] == 8 and summary["generations"] == 6
    history = open(os.path.join(out, "history.csv")).read().splitlines()
    assert len(history) == 7  # one row per generation
    best = [float(r.split(",")[-1]) for r in history[1:]]
    assert best == sorted(best, reverse=True) and summary["objective_search"] == best[-1]
    assert summary["objective_final"] <= summary["objective_search"]
    assert "objective_ga" not in summary  # named after the search, not the GA
    kept_search = summary["objective_final"] == summary["objective_search"]
    assert summary["kept"] == ("cmaes" if kept_search else "refined")
    meta, arrays = _checkpoint.load_checkpoint(out)
    assert meta["phase"] == "done" and meta["search"] == summary["search"]
    assert not [k for k in arrays if k.startswith("ga.")]
    assert arrays["cmaes.cov"].shape == (4, 4) and arrays["cmaes.cov"].dtype == np.float64
    assert arrays["cmaes.rng_key"].dtype == np.uint32 and int(arrays["cmaes.count"]) == 6
    # the best genome is a float32 genome the job flew
    x = arrays["cmaes.best_x"]
    np.testing.assert_array_equal(x, x.astype(np.float32).astype(np.float64))
    assert "objective J (training winds): CMA-ES " in tuning.report(out)


@pytest.mark.slow
def test_cmaes_kill_and_resume_is_bitwise_identical(cma_smoke, tmp_path):
    job, ref = cma_smoke
    out = str(tmp_path / "killed")
    first = KillAt("smoke CMA-ES [", "] 3/6 ")  # checkpoint at 2 only
    with pytest.raises(KeyboardInterrupt):
        tuning.run_job(job, out, log=first)
    meta, _ = _checkpoint.load_checkpoint(out)
    assert meta["phase"] == "cmaes" and len(meta["history"]) == 2
    second = KillAt("smoke refine [", "] 3/4 ")  # checkpoint at 2
    with pytest.raises(KeyboardInterrupt):
        tuning.run_job(job, out, resume=True, log=second)
    assert "resuming smoke at phase cmaes" in second.lines
    meta, _ = _checkpoint.load_checkpoint(out)
    assert meta["phase"] == "refine" and len(meta["refine"]) == 2
    third = KillAt("no such line")
    tuning.run_job(job, out, resume=True, log=third)
    assert "resuming smoke at phase refine" in third.lines
    for name in OUTPUTS:
        assert (
            open(os.path.join(out, name), "rb").read() == open(os.path.join(ref, name), "rb").read()
        ), name
    # a checkpoint of one search is not resumed by another, nor by another search seed
    for other in (tuning.with_search(job, "ga"), tuning.with_search(job, seed=1)):
        with pytest.raises(tuning.JobError, match="was made by the search"):
            tuning.run_job(other, out, resume=True, log=KillAt("no such line"))


# --------------------------------------------------------------------------- the comparison


def _heldout(ise_by_cell, plants=("rigid-body", "nonholonomic")):
    """A heldout.json with one path whose cells fly the given per-flight ISE lists:
    {(plant, delay, law): [ISE or None]}."""
    cells = [{"plant": p, "delay": d, "law": law, "rows": [], "ise": ise}
             for (p, d, law), ise in ise_by_cell.items()]  # fmt: skip
    return {"plants": list(plants), "paths": {"helix": {"cells": cells}}}


def _flights(a1, a2, nh=(1.0, 1.0)):
    return tuning.heldout_flights(_heldout({("rigid-body", 0.045, 2): a1,
                                            ("rigid-body", 0.02, 2): a2,
                                            ("nonholonomic", 0.045, 2): list(nh)}))  # fmt: skip


def _run(flights, margin=0.05, corners=0):
    return tuning.RunEvidence(flights, margin, corners)


def _decide(fa, fb, ma=0.05, mb=0.05, ca=0, cb=0):
    """decide between one seed run on each side."""
    return tuning.decide([_run(fa, ma, ca)], [_run(fb, mb, cb)])


def test_search_criterion_decides_each_way():
    """Each rule in its place. Fails if the other plant's flights are counted, if pooled
    means replace the per-flight ratios, or if a rule's sign flips."""
    base = _flights([1.0, 2.0], [1.0, 4.0])
    assert set(base) == {"helix|rigid-body|0.045|2", "helix|rigid-body|0.02|2"}  # the job's plant
    # 1. fewer flights lost wins, whatever the ISE (the other plant is not counted)
    worse_but_flies = _flights([3.0, 6.0], [3.0, 12.0], nh=(None, None))
    loses_one = _flights([0.5, None], [0.5, 2.0])
    d = _decide(worse_but_flies, loses_one, 0.04, 0.06)
    assert (d["winner"], d["by"], d["lost"]) == ("a", "flights lost", (0, 1))
    assert _decide(loses_one, worse_but_flies, 0.06, 0.04)["winner"] == "b"
    # 3. at equal counts the geometric mean of per-flight ratios
    better = _flights([0.9, 1.8], [0.9, 3.6])  # 10 % lower on every flight
    d = _decide(better, base, 0.03, 0.06)
    assert (d["winner"], d["by"]) == ("a", "paired ISE") and d["geomean"] == pytest.approx(0.9)
    assert _decide(base, better, 0.06, 0.03)["winner"] == "b"
    # pooled means call this one worse (3.675 against 3.5 m^2), paired per flight it is
    # 12 % better: one large flight does not outweigh three that improved
    wide, mixed = _flights([1.0, 2.0], [1.0, 10.0]), _flights([0.8, 1.6], [0.8, 11.5])
    d = _decide(mixed, wide)
    assert d["winner"] == "a" and d["geomean"] == pytest.approx((0.8**3 * 1.15) ** 0.25)
    # 4. within 1 %: the larger smallest delay margin wins (none is the smallest), else neither
    close = _flights([1.005, 2.0], [1.0, 3.99])
    d = _decide(close, base, 0.05, 0.04)
    assert (d["winner"], d["by"]) == ("a", "delay margin")
    assert _decide(close, base, None, 0.04)["winner"] == "b"
    assert _decide(close, base, 0.05, 0.05)["winner"] is None
    # several seed runs: counts and ratios pool over all of them, paired by position
    d = tuning.decide([_run(base), _run(better)], [_run(better), _run(base)])
    assert d["winner"] is None and d["geomean"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="same number"):
        tuning.decide([_run(base)], [_run(base), _run(base)])
    with pytest.raises(ValueError, match="different cells"):
        tuning.decide([_run(base)], [_run({"helix|rigid-body|0.045|2": [1.0, 2.0]})])
    from benchmarks import search as compare

    assert compare.plan(["paper", "flight"], (0, 1, 2), {"flight": (0, 1)}, ("ga", "cmaes"))[
        -2:
    ] == [("flight", "ga", 1), ("flight", "cmaes", 1)]


@pytest.mark.parametrize(
    "ratio, winner, by",
    [(0.99 * (1 - 1e-6), "a", "paired ISE"),  # just past 1 % lower: a wins
     (0.99 * (1 + 1e-6), "a", "delay margin"),  # just inside: a tie, the margin decides
     (1 / 0.99 * (1 - 1e-6), "a", "delay margin"),  # 1.0101 (over 1.01): still a tie
     (1 / 0.99 * (1 + 1e-6), "b", "paired ISE")],  # just past 1 % higher: b wins
)  # fmt: skip
def test_search_criterion_tie_boundary_is_1_percent_either_way(ratio, winner, by):
    """The tie band is 0.99 < r < 1/0.99, the same with a and b swapped. Fails if the band
    is measured as |r - 1| < 1 % (then 1.0101 is no tie), if TIE is not 1 %, or if a tie is
    decided by the ratio. a has the larger delay margin, so a tie goes to a."""
    b_ise = [1.0, 2.0, 3.0, 5.0]
    fa = {"c": [ratio * x for x in b_ise]}
    fb = {"c": b_ise}
    d = _decide(fa, fb, 0.06, 0.05)
    assert (d["winner"], d["by"]) == (winner, by) and d["geomean"] == pytest.approx(ratio)
    swapped = _decide(fb, fa, 0.05, 0.06)  # the same verdict from the other side
    assert (swapped["winner"], swapped["by"]) == ({"a": "b", "b": "a"}[winner], by)


def test_search_criterion_without_common_flights_skips_the_paired_ise():
    """Equal losses on different flights leave no flight both fly: no ratio (None), and
    the margin decides, else neither. Fails if the geomean is taken over flights only one
    side flew (or raises on an empty set), or if an ISE of 0 enters a log."""
    fa = {"c": [None, 1.0, 0.0], "d": [None]}  # the only flight both fly has ISE 0 on a
    fb = {"c": [1.0, None, 4.0], "d": [None]}
    d = _decide(fa, fb, 0.04, 0.05)
    assert (d["lost"], d["flights"], d["geomean"]) == ((2, 2), (4, 4), None)
    assert (d["winner"], d["by"]) == ("b", "delay margin")
    d = _decide(fa, fb, 0.05, 0.05)
    assert (d["winner"], d["by"], d["geomean"]) == (None, None, None)


def test_search_criterion_corners_veto_an_arm_the_paired_ise_prefers():
    """Rule 2: at equal held-out losses the arm that loses corner flights loses, though its
    held-out ISE is 5x lower (docs/tuning.md's ii_drag arm); held-out losses still come
    first. Fails if the corners are ignored (the old rule: the arm wins by paired ISE), or
    put before the held-out flights lost."""
    base = _flights([1.0, 2.0], [1.0, 4.0])
    drag = _flights([0.2, 0.4], [0.2, 0.8])  # 5x lower on every flight
    d = _decide(drag, base, ca=2, cb=0)
    assert (d["winner"], d["by"], d["corners_lost"]) == ("b", "corner flights lost", (2, 0))
    assert d["geomean"] == pytest.approx(0.2)  # reported, but not what decided
    assert _decide(drag, base, ca=0, cb=0)["by"] == "paired ISE"  # without the corners
    # summed over seed runs: 1 + 1 against 2 + 0 is a tie, the ISE decides again
    d = tuning.decide([_run(drag, corners=1), _run(drag, corners=1)],
                      [_run(base, corners=2), _run(base, corners=0)])  # fmt: skip
    assert (d["winner"], d["by"], d["corners_lost"]) == ("a", "paired ISE", (2, 2))
    # fewer held-out flights lost beats fewer corner flights lost
    loses_one = _flights([0.2, None], [0.2, 0.8])
    d = _decide(base, loses_one, ca=3, cb=0)
    assert (d["winner"], d["by"]) == ("a", "flights lost")


def test_compare_tables_name_the_corner_veto():
    """The study's tables record the veto where the rule's output is: an arm that loses
    corner flights is marked the loser 'by corner flights lost'. Fails if the records'
    corner counts do not reach the rule."""
    from benchmarks import search as compare

    def rec(job, corners, ise):
        flights = _flights(ise, ise)
        return {"job": job, "method": "ga", "seed": 0, "population": 4, "generations": 2,
                "objective_search": 1.0, "objective_final": 1.0, "kept": "ga",
                "heldout": {"lost": 0, "flights": 4}, "flights": flights,
                "delay_margin": {"1": 0.05, "2": 0.055},
                "corners_diverged": corners, "seconds": 1.0}  # fmt: skip

    records = [rec("flight-base", 0, [1.0, 2.0]), rec("flight-drag", 2, [0.2, 0.4])]
    arms = compare.arm_decisions(records, "flight-base")
    d = arms["flight-drag"]["ga"]
    assert (d["winner"], d["by"], d["corners_lost"]) == ("b", "corner flights lost", (2, 0))
    text = compare.markdown(records, compare.aggregate(records), arms, "flight-base")
    assert (
        "- flight-drag (ga): the baseline, by corner flights lost (seeds 0: flights lost "
        "0 / 0 of 4, corner flights lost 2 / 0, paired ISE arm/baseline 0.2000" in text
    )
    assert compare.evidence(records[0]).margin == 0.05  # the smallest over the laws


def test_compare_keeps_the_records_of_runs_whose_folders_are_gone(tmp_path):
    from benchmarks import search as compare
    from jaxquad._io import write_json

    rec = {"job": "smoke", "method": "cmaes", "seed": 1, "heldout": {"lost": 0, "flights": 4}}
    write_json(str(tmp_path / "compare.json"), {"runs": [rec], "jobs": {}})
    kept = compare.kept_records(str(tmp_path))
    assert kept == {("smoke", "cmaes", 1): rec}
    todo = [("smoke", "ga", 1), ("smoke", "cmaes", 1), ("smoke", "cmaes", 2)]
    runs = str(tmp_path / "runs")  # no run folders at all
    assert compare.collect(todo, runs, kept) == [rec]
    assert compare.collect(todo, runs) == []
    assert compare.kept_records(str(tmp_path / "absent")) == {}
