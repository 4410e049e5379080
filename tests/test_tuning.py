"""Tuning: genome round trip, refinement, job validation and bundled jobs, the checkpoint
(names, damage), the folder lock, the report, timings, kill-and-resume."""

import io
import json
import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from _cli import assert_usage_error, run_cli
from _jobs import TINY_WIND, make_job, tiny_config, write_job
from _streams import KillAt

import jaxquad as jq
from jaxquad import tuning
from jaxquad._ga import ga_init
from jaxquad.cli import main
from jaxquad.tuning import _checkpoint, _finish, _lock, _log, _objective, _refine

ROOT = os.path.join(os.path.dirname(__file__), "..")
JOBS = os.path.join(ROOT, "tuning")
SMOKE = os.path.join(JOBS, "smoke.toml")


def test_genome_round_trip():
    names = tuning.LAW_GAINS[2]
    base = jq.Gains.paper()
    g = base._replace(alpha_v=jnp.asarray(2.5), k_q=jnp.asarray(0.75))
    genome = tuning.gains_to_genome(g, names)
    back = tuning.genome_to_gains(genome, names, base)
    for n in jq.Gains._fields:
        np.testing.assert_allclose(float(getattr(back, n)), float(getattr(g, n)), rtol=1e-15)
    assert float(back.lambda_v) == float(base.lambda_v)  # untuned: exactly the base value
    again = tuning.gains_to_genome(back, names)
    np.testing.assert_allclose(again, genome, rtol=0, atol=1e-15)
    pop = jnp.stack([genome, genome + 0.1])
    batch = tuning.genome_to_gains(pop, names, base)
    assert batch.lam.shape == (2,) and batch.lambda_v.shape == (2,)
    np.testing.assert_allclose(batch.lam[1], float(g.lam) * np.exp(0.1), rtol=1e-14)


# --------------------------------------------------------------------------- refinement


def _sequential_step(state, value_and_grad, objective, opt, lower, upper, backtracks):
    """The reference line search, one candidate flown at a time (the refinement before its
    candidates shared one batched call): (state, tries, accepted)."""
    _, g = value_and_grad(state.params)
    g = jnp.where(jnp.isfinite(g), g, 0.0)
    update, opt_state = opt.update(g, state.opt_state, state.params)
    moved = state._replace(opt_state=opt_state, step=state.step + 1)
    for k in range(backtracks + 1):
        cand = jnp.clip(optax.apply_updates(state.params, update * 0.5**k), lower, upper)
        j = objective(cand)
        if bool(j < state.objective):
            return moved._replace(params=cand, objective=jnp.asarray(j, cand.dtype)), k + 1, True
    return moved, backtracks + 1, False


def _table_step(js, backtracks=3, j0=0.0):
    """One step from x = (0, 0) with the gradient (1, 0) and learning rate 1: Adam's first
    update is -(1, 0) (m / sqrt(v) = g / |g|, to its eps), so candidate k is (-2^-k, 0).
    The objective gives candidate k the J ``js[k]`` (by nearest x_0). Returns (start,
    new state, row, candidates flown)."""
    opt = _refine.optimizer(1.0, 10.0)
    x0 = jnp.zeros(2)
    state = _refine.init(x0, j0, opt)
    at = -(0.5 ** np.arange(len(js)))
    flown = []

    def objectives(cands):
        flown.append(np.asarray(cands))
        nearest = np.abs(np.asarray(cands)[:, :1] - at[None, :]).argmin(axis=1)
        return jnp.asarray(np.asarray(js)[nearest])

    def value_and_grad(x):
        return jnp.asarray(j0), jnp.asarray([1.0, 0.0])

    lower, upper = jnp.full(2, -5.0), jnp.full(2, 5.0)
    new, row = _refine.step(state, value_and_grad, objectives, opt, lower, upper, backtracks)
    return state, new, row, flown


def test_refine_step_keeps_the_first_improving_candidate():
    """Of candidates with J 5, -0.1, -0.2, -0.3 against J(x) = 0 the second is kept: the
    first that improves, not the best; all four fly in one call, each x + u / 2^k.
    Fails if the best candidate is kept, if a worse one is accepted, or if the candidates
    are not the halvings of one update."""
    state, new, row, flown = _table_step([5.0, -0.1, -0.2, -0.3])
    (cands,) = flown  # one batched call
    np.testing.assert_allclose(cands[:, 0], [-1.0, -0.5, -0.25, -0.125], rtol=1e-7)
    np.testing.assert_array_equal(cands[:, 1], 0.0)
    np.testing.assert_array_equal(np.asarray(new.params), cands[1])
    assert float(new.objective) == row["objective"] == -0.1
    assert (row["tries"], row["accepted"], int(new.step)) == (2, True, 1)
    _, first, row, _ = _table_step([-2.0, -3.0, -4.0, -5.0])  # the full step improves
    assert row["tries"] == 1 and float(first.objective) == -2.0
    assert float(first.params[0]) == pytest.approx(-1.0, rel=1e-7)


def test_refine_step_without_a_strictly_lower_j_is_rejected_and_moves_no_parameter():
    """J equal to J(x), above it or NaN is no improvement: the step is rejected, params and
    J stay bitwise as they were, only the step count and Adam's moments move. Fails if an
    equal or worse J is accepted, or if a rejected step updates the parameters."""
    state, new, row, _ = _table_step([1.0, 0.0, float("nan"), 0.5], j0=0.0)
    assert (row["accepted"], row["tries"], row["objective"]) == (False, 4, 0.0)
    np.testing.assert_array_equal(np.asarray(new.params), np.asarray(state.params))
    assert float(new.objective) == float(state.objective) and int(new.step) == 1
    mu = np.asarray(new.opt_state[1][0].mu)  # Adam's first moment: (1 - b1) g
    np.testing.assert_allclose(mu, [0.1, 0.0], rtol=1e-12)
    _, new, row, _ = _table_step([0.0], backtracks=0, j0=0.0)  # equal J, no backtracking
    assert not row["accepted"] and float(new.params[0]) == 0.0


def _cliff(x):
    """A bowl with a cliff: J = |x - 2|^2 below x_0 = 1, the penalty 1e4 from there on;
    the gradient (that of the bowl) points over the cliff and never sees it."""
    bowl = jnp.sum((x - 2.0) ** 2)
    return jnp.where(x[0] < 1.0, bowl, 1e4)


def test_refine_steps_match_the_sequential_line_search_and_lower_j_strictly():
    """Steps on the cliff bowl: each accepted step's J is strictly below the last and is
    J of its params; the steps that backtrack (the full step crosses the cliff) choose,
    bitwise, what the one-at-a-time line search chooses. Fails if a worse or equal J is
    accepted, if the best candidate is kept, or if the batched candidates differ from the
    sequential ones."""
    opt = _refine.optimizer(0.5, 10.0)  # steps of about 0.5: the first crosses the cliff
    value_and_grad, cliff = jax.jit(jax.value_and_grad(_cliff)), jax.jit(_cliff)
    lower, upper = jnp.full(2, -5.0), jnp.full(2, 5.0)
    x0 = jnp.asarray([0.8, 0.0])
    state = ref = _refine.init(x0, cliff(x0), opt)
    rows = []
    for _ in range(8):
        last = float(state.objective)
        ref, tries, accepted = _sequential_step(ref, value_and_grad, cliff, opt, lower, upper, 3)
        state, row = _refine.step(state, value_and_grad, jax.vmap(_cliff), opt, lower, upper, 3)
        rows.append(row)
        np.testing.assert_array_equal(np.asarray(state.params), np.asarray(ref.params))
        # J of the same params, batched or not: equal to the summation order's last bit
        assert float(state.objective) == row["objective"]
        assert row["objective"] == pytest.approx(float(ref.objective), rel=1e-15, abs=0)
        assert (row["tries"], row["accepted"]) == (tries, accepted)
        assert row["objective"] == pytest.approx(float(cliff(state.params)), rel=1e-15, abs=0)
        assert (row["objective"] < last) if accepted else (row["objective"] == last)
        if not accepted:
            break
    assert any(r["accepted"] and r["tries"] > 1 for r in rows)  # some step backtracked
    assert float(state.params[0]) < 1.0 and rows[-1]["objective"] < float(cliff(x0))


@pytest.mark.slow
def test_refine_through_the_simulator_is_the_sequential_line_search():
    """_refine.step on the smoke job's objective (its float32, its population objective
    flying the candidates): every step chooses bitwise what the one-at-a-time line search
    (the single-genome objective) chooses, each accepted step strictly lowers J, and J
    falls. Fails if the batched candidates or their choice differ from the sequential."""
    job = tuning.load_job(SMOKE)
    single, population = tuning.make_objective(job)
    with job.precision():
        x = tuning.gains_to_genome(jq.Gains.paper(job.dtype)._replace(lam=8.0), job.tune)
        vg = jax.jit(jax.value_and_grad(single))
        opt = _refine.optimizer(0.05, 1.0)
        lower, upper = (
            jnp.log(jnp.asarray(job.lower, x.dtype)),
            jnp.log(jnp.asarray(job.upper, x.dtype)),
        )

        def objectives(genomes):
            return population(genomes)[0]

        j0 = _refine.start_objective(x, objectives, 3)
        assert float(j0) == float(single(x))
        state = ref = _refine.init(x, j0, opt)
        for _ in range(4):
            last = float(state.objective)
            ref, tries, accepted = _sequential_step(ref, vg, single, opt, lower, upper, 3)
            state, row = _refine.step(state, vg, objectives, opt, lower, upper, 3)
            np.testing.assert_array_equal(np.asarray(state.params), np.asarray(ref.params))
            assert float(state.objective) == float(ref.objective) == row["objective"]
            assert (row["tries"], row["accepted"]) == (tries, accepted)
            assert row["objective"] < last if accepted else row["objective"] == last
            assert np.isfinite(row["grad_norm"]) and row["grad_norm"] > 0
        assert state.params.dtype == np.float32
        assert float(single(state.params)) == float(state.objective) < 0.99 * float(j0)


@pytest.mark.slow
def test_population_objective_matches_single():
    job = tuning.load_job(SMOKE)
    single, population = tuning.make_objective(job)
    pop = np.log(np.asarray([[5.0, 30.0, 7.0, 3.0], [2.0, 10.0, 4.0, 2.0]], np.float32))
    j, div = population(pop)
    assert j.dtype == np.float32  # the job's float32 in this x64 process
    np.testing.assert_allclose(j, [single(pop[0]), single(pop[1])], rtol=1e-6)
    assert 0.0 <= float(div) <= 1.0


# --------------------------------------------------------------------------- job files


@pytest.mark.parametrize(
    "text, match",
    [
        ("colour = 1\n", r"^colour: unknown key"),
        ("laws = 3\n", r"^laws: accepted 1, 2 or \"both\""),
        ("[config]\ndt = 'fast'\n", r"config\.dt: must be a number"),
        ("[config]\nwingspan = 1.0\n", r"^config\.wingspan: unknown key"),
        ("[config]\nlaw = 2\n", r"^config\.law: set the job's laws"),
        ("[wind]\ngusts = 1\n", r"^wind\.gusts: unknown key"),
        ("[wind]\nmean_speeds = [1.0, -2.0]\n", r"^wind\.mean_speeds\[\]: must be >= 0"),
        (
            "[wind]\ntrain_seeds = [0]\nheldout_seeds = [0]\n",
            r"^wind\.heldout_seeds: must not overlap",
        ),
        ("[wind]\ntrain_seeds = '5-2'\n", r"^wind\.train_seeds: range 5-2 is descending"),
        (
            "[wind]\ntrain_seeds = 'a-b'\n",
            r"^wind\.train_seeds: expected e.g. 0-15 or 0,1,2, got 'a-b'",
        ),
        ("[wind]\nheldout_seeds = []\n", r"^wind\.heldout_seeds: expected a non-empty list"),
        ("[wind]\ntrain_seeds = [-1]\n", r"^wind\.train_seeds\[\]: must be >= 0"),
        ("[bounds]\nlam = [10.0, 1.0]\n", r"^bounds\.lam: need 0 < low < high"),
        ("[bounds]\nlam = [0.0, 1.0]\n", r"^bounds\.lam\[0\]: must be > 0"),
        ("laws = 1\n[bounds]\nmu_v = [1.0, 2.0]\n", r"^bounds\.mu_v: not a tuned gain"),
        ("[gains]\nkappa = 1.0\n", r"^gains\.kappa: unknown gain; accepted: lambda_v, "),
        ("[ga]\npopulation = 'many'\n", r"^ga\.population: expected an integer"),
        ("[ga]\nmutation_rate = 2.0\n", r"^ga\.mutation_rate: accepted range \[0, 1\]"),
        ("[ga]\nn_elite = 64\n", r"^ga\.n_elite: accepted range \[0, population\)"),
        ("[refine]\nsteps = -1\n", r"^refine\.steps: must be >= 0"),
        ("tune = ['lambda_v', 'speed']\n", r"^tune: expected a non-empty list of gain names"),
        ("x64 = 1\n", r"^x64: expected true or false"),
        ("laws = 1\n[ga\n", r"not valid TOML"),
    ],
)
def test_job_validation(tmp_path, text, match):
    with pytest.raises(tuning.JobError, match=match):
        make_job(tmp_path, text)


def test_seed_ranges_parse_like_lists(tmp_path):
    job = make_job(tmp_path, "[wind]\ntrain_seeds = '0-2, 7'\nheldout_seeds = '9'\n")
    assert job.train_seeds == (0, 1, 2, 7) and job.heldout_seeds == (9,)


def test_job_validation_cli_one_line_exit_2(tmp_path):
    path = write_job(tmp_path, "[config]\nwingspan = 1.0\n")
    out = run_cli("tune", path, "--out", str(tmp_path / "o"), timeout=120)
    assert_usage_error(out, "config.wingspan: unknown key")


def test_every_bundled_job_is_valid_and_is_the_repository_file():
    names = tuning.bundled_jobs()
    assert set(names) == {"flight", "law1", "law2", "paper", "smoke"}
    for name in names:
        bundled, file = tuning.find_job(name), tuning.load_job(os.path.join(JOBS, f"{name}.toml"))
        assert bundled == file  # same fields and source hash: a checkpoint fits either
    paper = tuning.find_job("paper")
    assert paper.laws == (1, 2) and len(paper.tune) == 6
    assert paper.mean_speeds == (0.0, 1.0, 5.0, 10.0) and len(paper.train_seeds) >= 2


def test_find_job_path_first_then_name_else_error_listing_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_job(tmp_path, 'name = "mine"\n', "smoke")  # a file called smoke wins over the job
    assert tuning.find_job("smoke").name == "mine"
    assert tuning.find_job(SMOKE).name == "smoke"
    with pytest.raises(tuning.JobError, match=r"^job: 'nosuch' is neither a file nor a bundled"):
        tuning.find_job("nosuch")
    with pytest.raises(tuning.JobError, match="bundled: flight, law1, law2, paper, smoke$"):
        tuning.find_job("missing.toml")


def test_unknown_job_cli_one_line_exit_2(tmp_path, capsys):
    assert main(["tune", "nosuch", "--out", str(tmp_path / "o")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "nosuch" in lines[0] and "paper, smoke" in lines[0]
    assert not (tmp_path / "o").exists()


def test_tune_help_shows_defaults_and_bundled_names(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["tune", "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "a TOML file or a bundled job name (flight, law1, law2, paper, smoke)" in text
    assert (
        "--out DIR output folder (default: runs/<job name>, ignored by git; pass "
        "results/tuning/<job name> to update the committed results)" in text
    )
    assert (
        "--resume continue from the folder's checkpoint (starts afresh when there is none)" in text
    )
    assert "(default: None)" not in text


# --------------------------------------------------------------------------- checkpoint

TINY = (
    '\nname = "tiny"\nlaws = 1\nseed = 5\n'
    + tiny_config()
    + TINY_WIND
    + """[ga]
population = 12
generations = 2
checkpoint_every = 1
[refine]
steps = 2
"""
)


def _job_and_folder(tmp_path, text=TINY):
    """A job file and an existing output folder for it."""
    (tmp_path / "out").mkdir()
    return write_job(tmp_path, text), tmp_path / "out"


def _ga_state(job):
    lower = jnp.log(jnp.asarray(job.lower, jnp.result_type(float)))
    upper = jnp.log(jnp.asarray(job.upper, jnp.result_type(float)))
    return ga_init(jax.random.PRNGKey(job.seed), lower, upper, job.ga)


def _refine_state(x):
    state = _refine.init(x, jnp.asarray(2.5, x.dtype), _refine.optimizer(0.1, 1.0))
    return state._replace(step=jnp.asarray(3, jnp.int32))


def test_checkpoint_saves_every_leaf_under_its_name_and_restores_it(tmp_path):
    job = make_job(tmp_path, TINY)
    state = _ga_state(job)
    refine = _refine_state(state.best_x)
    meta = {"source_hash": "h", "phase": "refine", "history": [], "refine": [{"step": 0}]}
    _checkpoint.save_checkpoint(str(tmp_path), meta, state, refine)
    with np.load(tmp_path / "checkpoint.npz") as z:
        names = set(z.files)
    assert {"meta", "ga.key", "ga.population", "ga.best_x", "ga.mutation_scale"} <= names
    assert {"refine.params", "refine.step", "refine.objective"} <= names
    assert {"refine.opt_state[1][0].mu", "refine.opt_state[1][0].nu"} <= names
    meta2, arrays = _checkpoint.load_checkpoint(str(tmp_path))
    assert meta2 == meta
    back = _checkpoint.restore(str(tmp_path), arrays, "refine", _refine_state(state.best_x * 0))
    for a, b in zip(jax.tree.leaves(back), jax.tree.leaves(refine), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(back.step) == 3
    assert _checkpoint.load_checkpoint(str(tmp_path / "none")) is None


def _folder(path):
    return {f: open(os.path.join(path, f), "rb").read() for f in sorted(os.listdir(path))}


@pytest.mark.parametrize("damage", ["truncated", "empty", "garbage", "flipped byte", "no arrays"])
def test_damaged_checkpoint_with_resume_one_line_exit_2_nothing_touched(tmp_path, capsys, damage):
    job_file = write_job(tmp_path, TINY)
    out = tmp_path / "out"
    job = tuning.load_job(job_file)
    meta = {"source_hash": job.source_hash, "phase": "ga", "history": [], "refine": []}
    _checkpoint.save_checkpoint(str(out), meta, _ga_state(job))
    path = out / "checkpoint.npz"
    good = path.read_bytes()
    if damage == "no arrays":
        np.savez(str(path), meta=np.asarray(json.dumps(meta)))
    elif damage == "flipped byte":  # inside an array's data: its CRC no longer matches
        data = bytearray(good)
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
    else:
        data = {"truncated": good[: len(good) // 2], "empty": b"", "garbage": b"\x00junk" * 99}
        path.write_bytes(data[damage])
    (out / "history.csv").write_text("generation\n")
    before = _folder(out)
    assert main(["tune", job_file, "--out", str(out), "--resume"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert str(path) in lines[0] and "damaged checkpoint" in lines[0]
    assert "rerun without --resume" in lines[0]
    assert _folder(out) == before  # nothing touched, the lock gone again


def test_checkpoint_of_another_job_file_is_refused(tmp_path, capsys):
    job_file = write_job(tmp_path, TINY)
    job = tuning.load_job(job_file)
    meta = {"source_hash": "another", "phase": "ga", "history": [], "refine": []}
    _checkpoint.save_checkpoint(str(tmp_path / "out"), meta, _ga_state(job))
    assert main(["tune", job_file, "--out", str(tmp_path / "out"), "--resume"]) == 2
    assert "belongs to a different job file" in capsys.readouterr().err


# --------------------------------------------------------------------------- lock


def test_busy_folder_one_line_naming_job_and_pid(tmp_path, capsys):
    job_file, out = _job_and_folder(tmp_path)
    lock = out / ".lock"
    lock.write_text(json.dumps({"pid": os.getpid(), "job": "paper"}))  # a live pid
    assert main(["tune", job_file, "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "job 'paper'" in lines[0] and f"pid {os.getpid()}" in lines[0]
    assert json.loads(lock.read_text())["job"] == "paper"  # the running job's lock stays


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_lock_taken_over_with_a_note_and_removed_on_error(tmp_path, capsys):
    job_file, out = _job_and_folder(tmp_path)
    (out / ".lock").write_text(json.dumps({"pid": _dead_pid(), "job": "old"}))
    (out / "checkpoint.npz").write_bytes(b"")  # damaged: the run stops after the lock
    assert main(["tune", job_file, "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "taking over the stale lock of job 'old'" in err and "damaged checkpoint" in err
    assert not (out / ".lock").exists()


def test_lock_holds_pid_and_job_and_goes_on_keyboard_interrupt(tmp_path):
    out = str(tmp_path / "out")
    with _lock.job_lock(out, "tiny", _log.Log()):
        info = json.loads(open(os.path.join(out, ".lock")).read())
        assert info == {"pid": os.getpid(), "job": "tiny"}
    assert os.listdir(out) == []
    job = make_job(tmp_path, TINY)
    with pytest.raises(KeyboardInterrupt):  # the first note ("starting afresh") interrupts
        tuning.run_job(job, out, resume=True, log=KillAt())
    assert os.listdir(out) == []


def test_log_stream_is_stderr_at_call_time(monkeypatch):
    log = _log.Log()
    later = io.StringIO()
    monkeypatch.setattr(sys, "stderr", later)  # replaced after the Log was made
    log.note("hello")
    log.progress("job GA", 2, 4, "J 1")
    assert later.getvalue() == "hello\njob GA [############------------] 2/4 J 1\n"


# --------------------------------------------------------------------------- report


def test_paper_objective_says_when_it_is_made_of_the_penalty(tmp_path):
    job = make_job(tmp_path, TINY)
    got = _objective.paper_objective(job, lambda p: (np.full(len(p), 5000.5), 0.5))
    assert got["objective_paper"] == 5000.5 and got["objective_paper_diverged"] == 0.5
    assert "diverge on 50% of the training flights" in got["objective_paper_note"]
    assert "config.penalty = 10000 m^2 (not a measured error)" in got["objective_paper_note"]
    assert got["objective_paper_note"].endswith("so 5000 of this J = 5000.5 is penalty")
    clean = _objective.paper_objective(job, lambda p: (np.full(len(p), 0.01), 0.0))
    assert clean["objective_paper_note"] is None and clean["objective_paper"] == 0.01
    other = make_job(tmp_path, TINY + "[gains]\nmu_v = 2.0\n", "other.toml")
    assert _objective.paper_objective(other, None)["objective_paper"] is None


def _row(law, w, mean, div, n=2):
    return {"law": law, "wind_speed": w, "ise_mean": mean, "n_seeds": n, "n_diverged": div}


@pytest.mark.parametrize("layout", ["paths", "before paths"])
def test_report_names_gains_symbols_heldout_table_and_penalty(tmp_path, layout):
    gains = {"lambda_v": 9.0, "alpha_v": 5.0, "mu_v": 0.5, "lam": 100.0, "k_v": 99.5, "k_q": 2.84}
    rows = {
        "tuned": [_row(1, 0.0, 0.0125, 0), _row(2, 10.0, 0.5, 1)],
        "paper": [_row(1, 0.0, 0.02, 0), _row(2, 10.0, None, 2)],
    }
    heldout = {"seeds": [1000, 1001], "turbulence": 0.2, "paper_gains": jq.Gains.paper().to_dict()}
    if layout == "paths":  # heldout.json as tune writes it: one block per held-out path
        heldout.update(train_paths=["helix"], heldout_paths=["helix"],
                       paths={"helix": {"trained": True, **rows}})  # fmt: skip
    else:  # a heldout.json written before jobs had several paths still reads
        heldout.update(rows)
    summary = {
        "tuned_fields": ["lambda_v", "lam", "k_v", "k_q"], "objective_search": 0.3,
        "objective_refined": 0.25, "kept": "refined", "objective_paper": 500.0,
        "objective_paper_note": "mostly penalty", "penalty": 1e4,
    }  # fmt: skip
    for name, data in (("best_gains", gains), ("heldout", heldout), ("summary", summary)):
        (tmp_path / f"{name}.json").write_text(json.dumps(data))
    lines = tuning.report(str(tmp_path)).splitlines()
    row = {line.split()[0]: line.split() for line in lines if line.startswith("  ")}
    assert row["lam"][:3] == ["lam", "lambda", "100"] and "tuned)" in row["lam"]
    assert row["k_v"][:3] == ["k_v", "kV", "99.5"] and row["k_q"][:3] == ["k_q", "kQ", "2.84"]
    assert row["alpha_v"][-1] == "fixed)"
    table = [line.split() for line in lines if line.startswith("    ")]
    assert table == [
        ["1", "0", "0.0125", "0/2", "0.02", "0/2"],
        ["2", "10", "0.5", "1/2", "-", "2/2"],
    ]
    text = "\n".join(lines)
    assert "gust seeds 1000-1001" in text and "paper's gains 500 (mostly penalty)" in text
    assert ("path helix (trained on):" in lines) == (layout == "paths")
    assert "objective J (training winds): GA 0.3" in text
    assert "divergence penalty config.penalty = 10000 m^2, not a measured error" in lines[-1]


def test_report_reads_summaries_before_and_after_the_search_names(tmp_path):
    """summary.json names J of the search's best ``objective_search`` and the kept search
    by its method; a summary from before (``objective_ga``, ``kept: "ga"`` for a CMA-ES
    run) reads the same. Fails if either layout is not read, or the old "ga" is shown for
    a CMA-ES search."""
    heldout = {"seeds": [1], "turbulence": 0.2, "paper_gains": jq.Gains.paper().to_dict(),
               "tuned": [], "paper": []}  # fmt: skip
    (tmp_path / "best_gains.json").write_text(json.dumps(jq.Gains.paper().to_dict()))
    (tmp_path / "heldout.json").write_text(json.dumps(heldout))
    common = {"tuned_fields": ["lam"], "objective_refined": 0.5,
              "search": {"method": "cmaes", "seed": 0, "sigma": 0.25}}  # fmt: skip
    for summary in ({**common, "objective_search": 0.25, "kept": "cmaes"},
                    {**common, "objective_ga": 0.25, "kept": "ga"}):  # fmt: skip
        (tmp_path / "summary.json").write_text(json.dumps(summary))
        text = tuning.report(str(tmp_path))
        assert "objective J (training winds): CMA-ES 0.25, refined 0.5, kept cmaes" in text


def test_convergence_plot_skipped_with_a_note_without_matplotlib(tmp_path, monkeypatch):
    from jaxquad import plots

    def missing():
        raise ImportError("no matplotlib")

    monkeypatch.setattr(plots, "pyplot", missing)
    notes = []
    log = _log.Log()
    monkeypatch.setattr(log, "note", notes.append)
    ctx = type("Ctx", (), {"log": log, "out": str(tmp_path), "job": None})()
    _finish._convergence_plot(ctx, {"history": [], "refine": []}, {"objective_paper": None})
    assert notes == [
        "convergence.png skipped: matplotlib not installed (pip install 'jaxquad[plot]')"
    ]
    assert not (tmp_path / "convergence.png").exists()


# --------------------------------------------------------------------------- whole runs


@pytest.mark.slow
def test_tune_prints_report_writes_timings_apart_and_reruns_identically(tmp_path, capsys):
    job_file, out = _job_and_folder(tmp_path)
    (out / ".history.csv.tmp-x1y2").write_text("half a file")  # left by a killed write
    assert main(["tune", job_file, "--out", str(out), "--resume"]) == 0
    cap = capsys.readouterr()
    assert f"--resume: no checkpoint in {out}; starting tiny afresh" in cap.err
    assert "removed .history.csv.tmp-x1y2" in cap.err
    assert not (out / ".history.csv.tmp-x1y2").exists() and not (out / ".lock").exists()
    assert "lam      lambda" in cap.out and "k_q      kQ" in cap.out
    assert "held-out winds" in cap.out and "config.penalty = 10000 m^2" in cap.out
    assert "tiny: J ga" in cap.out.splitlines()[-1]
    history = (out / "history.csv").read_text().splitlines()
    refine = (out / "refine.csv").read_text().splitlines()
    assert history[0] == "generation,best,median,worst_finite,frac_diverged,best_so_far"
    assert refine[0] == "step,objective,grad_norm,tries,accepted"
    assert len(history) == 3 and len(refine) == 3
    summary = json.loads((out / "summary.json").read_text())
    assert not [k for k in summary if "second" in k] and summary["penalty"] == 1e4
    assert summary["objective_paper_note"] is None and summary["objective_paper_diverged"] == 0
    timings = json.loads((out / "timings.json").read_text())
    assert len(timings["seconds_per_generation"]) == 2 and timings["seconds_this_run"] > 0
    assert len(timings["seconds_per_refine_step"]) == 2
    first = _folder(out)
    assert main(["tune", job_file, "--out", str(out)]) == 0  # a rerun from scratch
    again = _folder(out)
    changed = {f for f in first if first[f] != again[f]}
    assert changed <= {"timings.json", "checkpoint.npz"}  # both git-ignored
    assert "timings.json" in changed


def test_a_job_without_refinement_flies_no_single_genome_objective(tmp_path, monkeypatch):
    from jaxquad.tuning import _run

    def make_objective(job):
        single, population = _objective.make_objective(job)

        def refuse(genome):
            raise AssertionError("the single-genome objective ran in a job without refinement")

        return refuse, population

    monkeypatch.setattr(_run, "make_objective", make_objective)
    job = make_job(tmp_path, TINY.replace("steps = 2", "steps = 0"))
    out = str(tmp_path / "out")
    summary = tuning.run_job(job, out, log=io.StringIO())
    assert summary["objective_refined"] is None and summary["kept"] == "ga"
    assert summary["objective_final"] == summary["objective_search"]
    assert open(os.path.join(out, "refine.csv")).read().splitlines()[1:] == []
    assert "no refinement" in tuning.report(out)


def _linear_objective(job):
    """J(x) = sum(x), whose minimum over the log-bounds is their lower corner: (single,
    population) for a run_job whose refinement then walks to the corner, where every
    candidate clips to x, J cannot fall, and the refinement stops early."""

    def single(x):
        return jnp.sum(x)

    def population(xs):
        return jnp.sum(xs, axis=-1), jnp.asarray(0.0, xs.dtype)

    return jax.jit(single), jax.jit(population)


STOPS = TINY.replace("steps = 2", "steps = 12\nlearning_rate = 1.0\nbacktracks = 1")


@pytest.fixture
def linear_run(monkeypatch):
    """run_job on J = sum(x) with stub held-out tables (nothing flies the simulator)."""
    from jaxquad.tuning import _run

    monkeypatch.setattr(_run, "make_objective", _linear_objective)
    monkeypatch.setattr(_finish, "heldout_tables", lambda job, tuned, dtype: {})
    monkeypatch.setattr(_finish, "_convergence_plot", lambda ctx, meta, summary: None)
    return _run


def test_refinement_stops_early_and_a_resume_after_the_stop_flies_no_step(tmp_path, linear_run):
    """On J = sum(x) each accepted step strictly lowers J until every log-gain sits on its
    lower bound; the next step finds no lower J and ends the refinement before its 12
    steps. Killed right after the checkpoint of that stop, a resume flies no further step
    and gives the uninterrupted run's files. Fails if an equal J is accepted (no stop), if
    the stop is not kept in the checkpoint, or if the resume steps on."""
    job = make_job(tmp_path, STOPS)
    ref = str(tmp_path / "ref")
    summary = tuning.run_job(job, ref, log=KillAt("no such line"))
    rows = _checkpoint.load_checkpoint(ref)[0]["refine"]
    assert 2 <= len(rows) < 12 and not rows[-1]["accepted"]
    assert all(r["accepted"] for r in rows[:-1])
    js = [r["objective"] for r in rows]
    assert all(b < a for a, b in zip(js[:-2], js[1:-1], strict=True)) and js[-1] == js[-2]
    gains = json.loads(open(os.path.join(ref, "best_gains.json")).read())
    for name in job.tune:  # the lower corner of the bounds [0.1, 100]
        assert gains[name] == pytest.approx(0.1, rel=1e-6)
    assert summary["kept"] == "refined" and summary["objective_final"] == js[-1]

    original = linear_run.checkpoint

    def killed_after_the_stop(ctx, meta, state, refine=None):
        original(ctx, meta, state, refine)
        if meta["phase"] == "refine" and meta.get("refine_stopped"):
            raise KeyboardInterrupt

    out = str(tmp_path / "killed")
    with pytest.MonkeyPatch.context() as m:
        m.setattr(linear_run, "checkpoint", killed_after_the_stop)
        with pytest.raises(KeyboardInterrupt):
            tuning.run_job(job, out, log=KillAt("no such line"))
    meta = _checkpoint.load_checkpoint(out)[0]
    assert meta["phase"] == "refine" and meta["refine_stopped"] and meta["refine"] == rows
    log = KillAt("no such line")
    tuning.run_job(job, out, resume=True, log=log)
    assert "resuming tiny at phase refine" in log.lines
    assert not [line for line in log.lines if "tiny refine [" in line]  # no step flown
    for name in ("best_gains.json", "summary.json", "history.csv", "refine.csv"):
        assert open(os.path.join(out, name)).read() == open(os.path.join(ref, name)).read(), name


def _float_arrays(out):
    """{name: dtype} of the checkpoint's floating arrays."""
    with np.load(os.path.join(out, "checkpoint.npz")) as z:
        return {k: z[k].dtype for k in z.files if z[k].dtype.kind == "f"}


def _is_float32(v) -> bool:
    return float(np.float32(v)) == v


@pytest.mark.slow
def test_float32_job_flies_float32_in_an_x64_process(tmp_path):
    """x64 = false (the default) pins float32 although conftest turns x64 on: every array
    the job keeps is float32, and its J is a float32 evaluation of its gains."""
    assert jax.config.jax_enable_x64 and jnp.result_type(float) == np.float64
    job = make_job(tmp_path, TINY)
    assert not job.x64 and job.dtype == np.float32
    out = str(tmp_path / "out")
    summary = tuning.run_job(job, out, log=io.StringIO())
    assert jax.config.jax_enable_x64  # the process's flag is left as it was
    assert summary["dtype"] == "float32"
    arrays = _float_arrays(out)
    assert {"ga.population", "ga.fitness", "ga.best_x", "ga.mutation_scale"} <= set(arrays)
    assert set(arrays.values()) == {np.dtype(np.float32)}, arrays
    gains = json.loads(open(os.path.join(out, "best_gains.json")).read())
    meta = _checkpoint.load_checkpoint(out)[0]
    # a float64 run's gains and objectives would not all be float32 numbers
    assert all(_is_float32(v) for v in gains.values())
    assert all(_is_float32(r["best"]) and _is_float32(r["best_so_far"]) for r in meta["history"])
    assert all(_is_float32(r["objective"]) for r in meta["refine"])
    j = summary["objective_final"]
    assert _is_float32(j) and _is_float32(summary["objective_search"])

    def evaluate_j(dtype):  # J of the kept gains by hand: evaluate + flight_cost, mean
        g = jq.Gains(**{k: jnp.asarray(v, dtype) for k, v in gains.items()})
        winds = jq.wind_batch(job.mean_speeds, job.train_seeds, job.direction, job.turbulence)
        costs = jq.evaluate(g, job.config.replace(law=1), winds)
        assert costs.ise.dtype == dtype
        return float(_objective.flight_cost(costs, job).mean())

    with jax.enable_x64(False):  # a float32 process's evaluation
        j32 = evaluate_j(np.float32)
    j64 = evaluate_j(np.float64)
    assert abs(j - j32) <= 2 * np.spacing(np.float32(j32))  # float32 rounding of the mean
    assert not _is_float32(j64) and j != j64
    # the public objective honours the job's dtype too, called from this x64 process
    single, population = tuning.make_objective(job)
    genome = np.log(np.asarray([gains[n] for n in job.tune], np.float32))
    assert single(genome).dtype == np.float32
    assert float(single(genome)) == pytest.approx(j32, rel=1e-6)
    fit, _ = population(np.stack([genome] * job.ga.pop_size))
    assert fit.dtype == np.float32


@pytest.mark.slow
def test_x64_job_flies_float64_in_a_float32_process(tmp_path):
    """x64 = true runs in float64 although the process has x64 off, in a scoped
    jax.enable_x64 that leaves the process's flag as it was."""
    text = "x64 = true\n" + TINY.replace("generations = 2", "generations = 1")
    job = make_job(tmp_path, text.replace("steps = 2", "steps = 1"))
    assert job.dtype == np.float64
    out = str(tmp_path / "out")
    with jax.enable_x64(False):
        summary = tuning.run_job(job, out, log=io.StringIO())
        assert not jax.config.jax_enable_x64 and jnp.result_type(float) == np.float32
    assert summary["dtype"] == "float64"
    arrays = _float_arrays(out)
    assert "ga.population" in arrays and "ga.best_x" in arrays
    assert set(arrays.values()) == {np.dtype(np.float64)}, arrays
    gains = json.loads(open(os.path.join(out, "best_gains.json")).read())
    assert not all(_is_float32(gains[n]) for n in job.tune)


@pytest.mark.slow
def test_bundled_jobs_found_after_pip_install_anywhere(tmp_path):
    target = tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target)]
    res = subprocess.run([*pip, os.path.abspath(ROOT)], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)  # fmt: skip
    if res.returncode != 0:
        pytest.skip(f"pip install failed here (no build backend?): {res.stderr[-300:]}")
    code = (
        "import jaxquad, jaxquad.tuning as t; j = t.find_job('smoke'); "
        "print(jaxquad.__file__); print(','.join(t.bundled_jobs())); print(j.name, j.generations)"
    )
    env = dict(os.environ, PYTHONPATH=str(target))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path, env=env)  # fmt: skip
    assert res.returncode == 0, res.stderr
    where, names, smoke = res.stdout.strip().splitlines()
    assert where.startswith(str(target)) and names == "flight,law1,law2,paper,smoke"
    assert smoke == "smoke 6"


# --------------------------------------------------------------------------- kill + resume

KILL_JOB = TINY.replace('"tiny"', '"killme"').replace("generations = 2", "generations = 40")
KILL_JOB = KILL_JOB.replace("checkpoint_every = 1", "checkpoint_every = 3")
KILL_JOB = KILL_JOB.replace("steps = 2", "steps = 30")


def _tune(job, out, resume=False):
    cmd = [sys.executable, "-m", "jaxquad.cli", "tune", job, "--out", out]
    cache = os.path.join(os.path.dirname(out), "jax-cache")  # shared: later runs skip compiling
    env = dict(
        os.environ, JAX_COMPILATION_CACHE_DIR=cache, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0"
    )
    flags = ["--resume"] if resume else []
    # stderr to a file, not a pipe nobody reads: a job that writes more than the pipe
    # holds (XLA's log lines when it loads cached programs) would block on the write
    log = f"{out}.{'resume' if resume else 'start'}.{time.monotonic_ns()}.err"
    with open(log, "w") as err:
        proc = subprocess.Popen(cmd + flags, env=env, stdout=subprocess.DEVNULL, stderr=err)
    proc.log = log
    return proc


def _err(proc) -> str:
    with open(proc.log) as fh:
        return fh.read()


def _kill_when(proc, ready, timeout=180):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            return False
        if ready():
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            return True
        time.sleep(0.002)
    raise AssertionError("job never reached the kill point")


def _phase(out):
    try:
        with np.load(os.path.join(out, "checkpoint.npz")) as z:
            return json.loads(str(z["meta"]))
    except (OSError, ValueError, KeyError, EOFError):
        return None


@pytest.mark.slow
def test_kill_and_resume_is_bitwise_identical(tmp_path):
    job = write_job(tmp_path, KILL_JOB)
    ref_out, out = str(tmp_path / "ref"), str(tmp_path / "killed")
    ref = _tune(job, ref_out)
    assert ref.wait(timeout=300) == 0, _err(ref)

    p1 = _tune(job, out)  # killed in the GA phase, right after a checkpoint
    killed_ga = _kill_when(p1, lambda: (m := _phase(out)) is not None and m["phase"] == "ga")
    p2 = _tune(job, out, resume=True)  # killed in the refinement phase
    killed_rf = _kill_when(p2, lambda: (m := _phase(out)) is not None and len(m["refine"]) > 0)
    assert killed_ga and killed_rf, "the job finished before it could be killed"
    assert os.path.exists(os.path.join(out, ".lock"))  # a killed job leaves its lock
    p3 = _tune(job, out, resume=True)
    assert p3.wait(timeout=300) == 0, _err(p3)
    err = _err(p3)
    assert "resuming killme at phase refine" in err and "taking over the stale lock" in err

    for name in ("best_gains.json", "heldout.json", "summary.json", "history.csv", "refine.csv"):
        assert (
            open(os.path.join(out, name), "rb").read()
            == open(os.path.join(ref_out, name), "rb").read()
        ), name
    assert len(open(os.path.join(out, "history.csv")).read().splitlines()) == 41
    # no temporary files or lock left behind
    assert not [f for f in os.listdir(out) if ".tmp" in f or f == ".lock"]
