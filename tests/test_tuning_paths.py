"""Tuning jobs on several reference paths: the ``paths`` / ``heldout_paths`` /
``[waypoints.NAME]`` keys, the objective over paths x winds x plants (path-major plant
draws), the one-path objective bit for bit, resume with several paths, heldout.json per
held-out path and its report, and the default output folder ``runs/<job name>``.

Horizons of 0.5 s at dt = 0.01, law 1 where one law does, and batches of a few flights keep
this file quick."""

import contextlib
import io
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _jobs import TINY_WIND, make_job, tiny_config, write_job
from _streams import KillAt

import jaxquad as jq
from jaxquad import tuning
from jaxquad.cli import main
from jaxquad.cli import tune as tune_cli

CITY_TIMES = [0.0, 0.25, 0.5, 1.0]
CITY_POINTS = [[0.0, 0.0, 1.0], [0.25, 0.05, 1.0], [0.5, 0.15, 1.05], [1.0, 0.4, 1.1]]

BASE = "\nseed = 3\n" + tiny_config(0.5) + TINY_WIND

CITY = f"""
[waypoints.city]
times = {CITY_TIMES}
points = {CITY_POINTS}
"""

RANDOMIZE = "[randomize]\nmass_scale = [0.8, 1.2]\ndrag_scale = [0.6, 1.6]\n"


def _genome(job):
    return tuning.gains_to_genome(jq.Gains.paper(), job.tune).astype(job.dtype)


# --------------------------------------------------------------------------- job files


def test_paths_default_to_the_config_path_and_heldout_to_paths(tmp_path):
    job = make_job(tmp_path, "laws = 1\n" + BASE)
    assert job.paths == ("helix",) and job.heldout_paths == ("helix",) and job.waypoints == ()
    assert job.path_config("helix") is job.config  # the one path flies the config itself
    line = make_job(tmp_path, "laws = 1\n" + BASE.replace("[config]", '[config]\npath = "line"'))
    assert line.paths == ("line",) and line.heldout_paths == ("line",)
    assert line.path_config("line") is line.config

    text = 'laws = 1\npaths = ["line", "city"]\nheldout_paths = ["figure8", "city"]\n'
    job = make_job(tmp_path, text + BASE + CITY)
    assert job.paths == ("line", "city") and job.heldout_paths == ("figure8", "city")
    assert job.waypoints == (("city", tuple(CITY_TIMES), tuple(tuple(p) for p in CITY_POINTS)),)
    city = job.path_config("city").path
    assert isinstance(city, jq._paths.WaypointPath)
    assert city == jq.waypoint_path(CITY_TIMES, CITY_POINTS)
    assert job.path_config("line") == job.config.replace(path="line")
    # the same file parsed twice: equal jobs and configs, one compiled rollout for both
    (tmp_path / "again").mkdir()
    again = make_job(tmp_path / "again", text + BASE + CITY)
    assert again == job and hash(again.path_config("city")) == hash(job.path_config("city"))
    # the helix's path_params stay with config.path; another path flies its defaults
    params = BASE.replace("[config]", "[config]\npath_params = {radius = 3.0}")
    job = make_job(tmp_path, 'laws = 1\npaths = ["helix", "line"]\n' + params)
    assert dict(job.path_config("helix").path_params) == {"radius": 3.0}
    assert job.path_config("line").path_params == ()


def test_one_waypoint_path_per_definition_and_compiled_once(tmp_path):
    text = 'laws = 1\npaths = ["city"]\n' + BASE + CITY
    a, b = make_job(tmp_path, text), make_job(tmp_path, text, "b.toml")
    assert a.path_config("city").path is b.path_config("city").path  # built once
    traces = []

    @jax.jit
    def f(x, config):  # Config is a static pytree: a new one means a new trace
        traces.append(config)
        return x * config.duration

    f(1.0, a.path_config("city"))
    f(1.0, b.path_config("city"))
    assert len(traces) == 1


ACCEPTED = "helix, figure8, line"
WP = 'paths = ["city"]\n[waypoints.city]\n'  # a job flying its own waypoint path "city"


@pytest.mark.parametrize(
    "text, match",
    [
        ('paths = ["helix", "foo"]\n', rf"^paths\[1\]: unknown path 'foo'; accepted: {ACCEPTED}$"),
        (
            'paths = ["foo"]\n' + CITY,
            rf"^paths\[0\]: unknown path 'foo'; accepted: {ACCEPTED}, city$",
        ),
        ("paths = []\n", r"^paths: expected a non-empty list of path names; accepted: helix"),
        ('paths = "helix"\n', r"^paths: expected a non-empty list of path names"),
        ('paths = ["line", "line"]\n', r"^paths: path names must be unique$"),
        ("heldout_paths = [3]\n", r"^heldout_paths\[0\]: unknown path 3; accepted: helix"),
        ("heldout_paths = []\n", r"^heldout_paths: expected a non-empty list"),
        ('heldout_paths = ["city"]\n', r"^heldout_paths\[0\]: unknown path 'city'"),
        (
            'paths = ["line"]\n[config]\npath = "helix"\n',
            r"^config\.path: set the training paths with the top-level key 'paths'",
        ),
        (
            'paths = ["line"]\n[config]\npath_params = {radius = 3.0}\n',
            r"^config\.path_params: they apply to config\.path \('helix'\), which is in neither",
        ),
        ("waypoints = 3\n", r"^waypoints: expected a table of \[waypoints\.NAME\] tables"),
        ("[waypoints]\ncity = 3\n", r"^waypoints\.city: expected a table with times = "),
        (
            'paths = ["helix"]\n' + CITY,
            r"^waypoints\.city: not flown; name it in paths or heldout_paths$",
        ),
        (
            CITY.replace("city", "line"),
            r"^waypoints\.line: 'line' is a built-in path; choose another name$",
        ),
        (
            CITY + "speed = 2.0\n",
            r"^waypoints\.city\.speed: unknown key; accepted: points, times$",
        ),
        (
            WP + "times = [0.0, 1.0]\n",
            r"^waypoints\.city\.points: missing; a waypoint path needs times = ",
        ),
        (
            WP + "times = [0.0]\npoints = [[0, 0, 1]]\n",
            r"^waypoints\.city\.times: expected a list of at least 2 strictly increasing",
        ),
        (
            WP + "times = [0.0, 1.0, 1.0]\npoints = [[0, 0, 1], [1, 0, 1], [2, 0, 1]]\n",
            r"^waypoints\.city\.times\[2\]: times must be strictly increasing, got 1 after 1$",
        ),
        (
            WP + 'times = [0.0, "a"]\npoints = [[0, 0, 1], [1, 0, 1]]\n',
            r"^waypoints\.city\.times\[1\]: expected a finite number, got 'a'$",
        ),
        (
            WP + "times = [0.0, 1.0]\npoints = [[0, 0, 1]]\n",
            r"^waypoints\.city\.points: expected 2 points \[x, y, z\] \[m\], one per time, got 1 ",
        ),
        (
            WP + "times = [0.0, 1.0]\npoints = [[0, 0, 1], [1, 0]]\n",
            r"^waypoints\.city\.points\[1\]: expected \[x, y, z\] \[m\], got \[1, 0\]$",
        ),
        (
            WP + 'times = [0.0, 1.0]\npoints = [[0, 0, 1], [1, 0, "z"]]\n',
            r"^waypoints\.city\.points\[1\]\[2\]: expected a finite number, got 'z'$",
        ),
        (
            WP + "times = [0.0, 1.0]\npoints = [[0, 0, 1], [1, 0, inf]]\n",
            r"^waypoints\.city\.points\[1\]\[2\]: expected a finite number, got inf$",
        ),
    ],
)
def test_bad_paths_and_waypoints_name_the_key(tmp_path, text, match):
    with pytest.raises(tuning.JobError, match=match):
        tuning.load_job(write_job(tmp_path, text))


@pytest.mark.parametrize(
    "text, key",
    [
        ('paths = ["helix", "foo"]\n', "paths[1]: unknown path 'foo'; accepted: helix"),
        ("heldout_paths = []\n", "heldout_paths: expected a non-empty list"),
        (
            WP + "times = [1.0, 0.0]\npoints = [[0, 0, 1], [1, 0, 1]]\n",
            "waypoints.city.times[1]: times must be strictly increasing",
        ),
    ],
)
def test_bad_paths_cli_one_line_exit_2(tmp_path, capsys, text, key):
    path = write_job(tmp_path, text)
    assert main(["tune", path, "--out", str(tmp_path / "o")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in lines[0]
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- objective


@pytest.mark.slow
def test_objective_is_the_mean_over_paths_laws_winds_and_path_major_plants(tmp_path):
    text = 'x64 = true\nlaws = "both"\npaths = ["figure8", "city"]\n' + BASE + CITY + RANDOMIZE
    job = make_job(tmp_path, text)
    single, population = tuning.make_objective(job)
    genome = _genome(job)
    gains = tuning.genome_to_gains(genome, job.tune, job.base_gains)
    winds = jq.wind_batch(job.mean_speeds, job.train_seeds, job.direction, job.turbulence)
    n = 4  # 2 mean speeds x 2 seeds
    ms, ds = tuning.plant_draws(job, 2 * n)  # one draw per flight of both paths
    assert ms.shape == (2 * n,) and np.unique(np.asarray(ms)).size == 2 * n
    paths = ["figure8", jq.waypoint_path(CITY_TIMES, CITY_POINTS)]

    def mean_j(slices):
        per = {}
        for i, path in enumerate(paths):
            lo, hi = slices[i] * n, (slices[i] + 1) * n
            phys = jq.scaled_physical(jq.Config().physical(jnp.float64), ms[lo:hi], ds[lo:hi])
            for law in (1, 2):
                config = jq.Config(duration=0.5, dt=0.01, path=path, law=law)
                c = jq.evaluate(gains, config, winds, phys)
                assert not np.asarray(c.diverged).any()
                per[i, law] = float(np.asarray(c.ise, np.float64).mean())
        return sum(per.values()) / len(per), per

    want, per = mean_j([0, 1])  # path-major: path i flies draws [i n, (i + 1) n)
    got = float(single(genome))
    assert got == pytest.approx(want, rel=1e-10)
    assert abs(per[0, 1] - per[1, 1]) > 1e-3 * per[0, 1]  # the paths differ
    swapped, _ = mean_j([1, 0])
    assert abs(swapped - want) > 1e-6 * want  # and so do their plants
    j, div = population(jnp.stack([genome, genome]))
    np.testing.assert_allclose(np.asarray(j), [want, want], rtol=1e-10)
    assert float(div) == 0.0

    s = tuning.objective_settings(job)
    assert s["train_paths"] == ["figure8", "city"] and s["heldout_paths"] == ["figure8", "city"]
    assert s["train_flights"] == 2 * n  # paths x speeds x seeds (one plant each)
    assert s["randomize"]["train_mass_scale"] == np.asarray(ms).tolist()
    assert s["randomize"]["train_drag_scale"] == np.asarray(ds).tolist()
    assert s["waypoints"] == {"city": {"times": CITY_TIMES, "points": CITY_POINTS}}


def _old_objective(job):
    """make_objective as it was before jobs had several paths (the reference)."""
    from jaxquad.tuning._objective import flight_cost

    winds = jq.wind_batch(job.mean_speeds, job.train_seeds, job.direction, job.turbulence)
    configs = [job.config.replace(law=law) for law in job.laws]
    dtype = job.dtype
    draws = tuning.plant_draws(job, int(winds.speed.shape[0]), dtype)
    phys = None
    if draws is not None:
        phys = jq.scaled_physical(job.config.physical(dtype), *draws)

    def single(genome):
        gains = tuning.genome_to_gains(genome, job.tune, job.base_gains)
        costs = [jq.evaluate(gains, c, winds, phys) for c in configs]
        return sum(flight_cost(c, job).mean() for c in costs) / len(configs)

    return jax.jit(single)


@pytest.mark.slow
def test_one_path_gives_exactly_the_old_objective(tmp_path):
    job = make_job(tmp_path, "x64 = true\nlaws = 1\n" + BASE + RANDOMIZE)
    text = 'x64 = true\nlaws = 1\npaths = ["helix"]\n' + BASE + RANDOMIZE
    explicit = make_job(tmp_path, text, "two.toml")
    assert job.paths == explicit.paths == ("helix",)
    genome = _genome(job) + 0.05  # not the paper's gains exactly
    single, _ = tuning.make_objective(job)
    got = float(single(genome))
    assert got == float(_old_objective(job)(genome))  # bit for bit
    assert float(tuning.make_objective(explicit)[0](genome)) == got
    # and it is the mean of one explicit evaluate on the config's one path
    winds = jq.wind_batch(job.mean_speeds, job.train_seeds, job.direction, job.turbulence)
    ms, ds = tuning.plant_draws(job, 4)
    phys = jq.scaled_physical(jq.Config().physical(jnp.float64), ms, ds)
    gains = tuning.genome_to_gains(genome, job.tune, job.base_gains)
    c = jq.evaluate(gains, jq.Config(duration=0.5, dt=0.01, law=1), winds, phys)
    assert got == pytest.approx(float(np.asarray(c.ise).mean()), rel=1e-12)
    s = tuning.objective_settings(job)
    assert s["train_paths"] == ["helix"] and s["train_flights"] == 4
    assert s["randomize"]["train_mass_scale"] == np.asarray(ms).tolist()


# --------------------------------------------------------------------------- runs

RUN = (
    'name = "paths2"\nlaws = 1\npaths = ["helix", "city"]\nheldout_paths = ["line", "city"]\n'
    + BASE.replace("train_seeds = [0, 1]", "train_seeds = [0]")
    + CITY
    + "[randomize]\nmass_scale = [0.9, 1.1]\n"
    + "[ga]\npopulation = 8\ngenerations = 4\ncheckpoint_every = 2\nn_elite = 2\n"
    + "[refine]\nsteps = 3\nlearning_rate = 0.05\n"
)
OUTPUTS = ("best_gains.json", "heldout.json", "summary.json", "history.csv", "refine.csv")


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """``jaxquad tune JOB`` without --out, in a fresh working directory: (cwd, stdout)."""
    cwd = tmp_path_factory.mktemp("cwd")
    job_file = write_job(cwd, RUN, "paths2.toml")
    here = os.getcwd()
    out = io.StringIO()
    try:
        os.chdir(cwd)
        with contextlib.redirect_stdout(out):
            assert main(["tune", job_file]) == 0
    finally:
        os.chdir(here)
    return cwd, out.getvalue()


@pytest.mark.slow
def test_tune_writes_runs_job_name_by_default(default_run):
    cwd, stdout = default_run
    assert sorted(os.listdir(cwd)) == ["paths2.toml", "runs"]
    assert os.listdir(cwd / "runs") == ["paths2"]
    assert all((cwd / "runs" / "paths2" / f).exists() for f in OUTPUTS)
    assert stdout.splitlines()[-1].endswith(f"outputs in {os.path.join('runs', 'paths2')}")


def test_tune_default_out_and_explicit_out(tmp_path, monkeypatch):
    """No --out: runs/<job name>; an explicit --out (e.g. results/tuning/NAME) is kept."""
    calls = []

    def fake_run_job(job, out, resume=False, log=None):
        calls.append(out)
        return {"objective_search": 1.0, "objective_refined": 0.5, "kept": "refined"}

    monkeypatch.setattr(tuning, "run_job", fake_run_job)
    monkeypatch.setattr(tuning, "report", lambda out: f"report of {out}")
    monkeypatch.chdir(tmp_path)
    job_file = write_job(tmp_path, 'name = "tiny"\nlaws = 1\n' + BASE)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["tune", job_file]) == 0
        assert main(["tune", job_file, "--out", os.path.join("results", "tuning", "tiny")]) == 0
    assert calls == [os.path.join("runs", "tiny"), os.path.join("results", "tuning", "tiny")]
    assert tune_cli.DEFAULT_OUT == "runs"
    lines = out.getvalue().splitlines()
    assert lines[0] == "report of runs/tiny" and lines[1].endswith("outputs in runs/tiny")
    assert lines[3].endswith("outputs in results/tuning/tiny")
    gitignore = open(os.path.join(os.path.dirname(__file__), "..", ".gitignore")).read()
    assert "/runs/" in gitignore.splitlines()


@pytest.mark.slow
def test_heldout_json_and_report_have_one_block_per_heldout_path(default_run):
    cwd, stdout = default_run
    folder = cwd / "runs" / "paths2"
    heldout = json.loads((folder / "heldout.json").read_text())
    assert heldout["train_paths"] == ["helix", "city"]
    assert heldout["heldout_paths"] == ["line", "city"]
    assert list(heldout["paths"]) == ["line", "city"]  # one entry per held-out path, in order
    assert heldout["paths"]["line"]["trained"] is False
    assert heldout["paths"]["city"]["trained"] is True
    assert heldout["seeds"] == [50] and heldout["mean_speeds"] == [0.0, 5.0]
    for block in heldout["paths"].values():
        assert [(r["law"], r["wind_speed"]) for r in block["tuned"]] == [(1, 0.0), (1, 5.0)]
        assert [(r["law"], r["wind_speed"]) for r in block["paper"]] == [(1, 0.0), (1, 5.0)]
    line, city = heldout["paths"]["line"], heldout["paths"]["city"]
    assert line["paper"][1]["ise_mean"] != city["paper"][1]["ise_mean"]  # other paths flown
    # the rows are evaluate_table's own, on the path's config
    from jaxquad._summary import evaluate_table

    job = tuning.load_job(str(cwd / "paths2.toml"))
    config = jq.Config(duration=0.5, dt=0.01, path=jq.waypoint_path(CITY_TIMES, CITY_POINTS))
    with jax.enable_x64(False):  # the job's float32 (x64 = false), not this process's float64
        want = evaluate_table(jq.Gains.paper(), config, (1,), (0.0, 5.0), (50,), 0.2, job.direction)
    assert json.loads(json.dumps(want)) == city["paper"]

    summary = json.loads((folder / "summary.json").read_text())
    assert summary["train_paths"] == ["helix", "city"] and summary["train_winds"] == 2
    assert summary["train_flights"] == 4 and len(summary["randomize"]["train_mass_scale"]) == 4

    text = tuning.report(str(folder))
    assert text in stdout
    assert "objective J (training winds on paths helix, city): GA " in text
    lines = text.splitlines()
    assert "trained on paths: helix, city; held-out paths (not trained on): line" in lines
    i, j = (
        lines.index("path line (held out, not trained on):"),
        lines.index("path city (trained on):"),
    )
    assert i < j
    rows = [line.split() for line in lines if line.startswith("    ")]
    assert len(rows) == 4 and [r[:2] for r in rows] == [["1", "0"], ["1", "5"]] * 2
    assert lines[i + 1].split()[0] == "law" and lines[j + 1].split()[0] == "law"


@pytest.mark.slow
def test_resume_after_kills_with_two_paths_is_bitwise_identical(default_run, tmp_path):
    cwd, _ = default_run
    ref = cwd / "runs" / "paths2"
    job = tuning.load_job(str(cwd / "paths2.toml"))
    out = str(tmp_path / "killed")
    first = KillAt("paths2 GA [", "] 3/4 ")  # checkpoint at 2 only
    with pytest.raises(KeyboardInterrupt):
        tuning.run_job(job, out, log=first)
    meta, _ = tuning._checkpoint.load_checkpoint(out)
    assert meta["phase"] == "ga" and len(meta["history"]) == 2
    second = KillAt("paths2 refine [", "] 3/3 ")  # checkpoint at 2
    with pytest.raises(KeyboardInterrupt):
        tuning.run_job(job, out, resume=True, log=second)
    assert "resuming paths2 at phase ga" in second.lines
    meta, _ = tuning._checkpoint.load_checkpoint(out)
    assert meta["phase"] == "refine" and len(meta["refine"]) == 2
    third = KillAt("no such line")
    tuning.run_job(job, out, resume=True, log=third)
    assert "resuming paths2 at phase refine" in third.lines
    for name in OUTPUTS:
        assert open(os.path.join(out, name), "rb").read() == (ref / name).read_bytes(), name
    assert len(open(os.path.join(out, "history.csv")).read().splitlines()) == 5
    # the checkpoint is tied to the job file: another set of paths is another job
    other = make_job(tmp_path, RUN.replace('heldout_paths = ["line", "city"]', ""))
    with pytest.raises(tuning.JobError, match="belongs to a different job file"):
        tuning.run_job(other, out, resume=True, log=KillAt("no such line"))
