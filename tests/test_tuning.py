"""Tuning: genome round trip, refinement, job validation, kill-and-resume."""

import json
import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad import tuning

SMOKE = os.path.join(os.path.dirname(__file__), "..", "tuning", "smoke.toml")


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


def test_refinement_lowers_objective_with_finite_gradients():
    job = tuning.load_job(SMOKE)
    single, _ = tuning.make_objective(job)
    x = tuning.gains_to_genome(jq.Gains.paper()._replace(lam=jnp.asarray(8.0)), job.tune)
    x = x.astype(jnp.result_type(float))
    vg = jax.jit(jax.value_and_grad(single))
    import optax

    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(0.05))
    state = opt.init(x)
    j0, g0 = vg(x)
    assert np.all(np.isfinite(np.asarray(g0))) and float(jnp.abs(g0).max()) > 0
    for _ in range(10):
        j, g = vg(x)
        upd, state = opt.update(g, state, x)
        x = optax.apply_updates(x, upd)
    assert float(single(x)) < 0.95 * float(j0)


def test_population_objective_matches_single():
    job = tuning.load_job(SMOKE)
    single, population = tuning.make_objective(job)
    pop = jnp.log(jnp.asarray([[5.0, 30.0, 7.0, 3.0], [2.0, 10.0, 4.0, 2.0]]))
    j, div = population(pop)
    np.testing.assert_allclose(j, [single(pop[0]), single(pop[1])], rtol=1e-12)
    assert 0.0 <= float(div) <= 1.0


def _write(tmp_path, text, name="job.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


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
        ("[bounds]\nlam = [10.0, 1.0]\n", r"^bounds\.lam: need 0 < low < high"),
        ("[bounds]\nlam = [0.0, 1.0]\n", r"^bounds\.lam\[0\]: must be > 0"),
        ("laws = 1\n[bounds]\nmu_v = [1.0, 2.0]\n", r"^bounds\.mu_v: not a tuned gain"),
        ("[ga]\npopulation = 'many'\n", r"^ga\.population: expected an integer"),
        ("[ga]\nmutation_rate = 2.0\n", r"^ga\.mutation_rate: accepted range \[0, 1\]"),
        ("[refine]\nsteps = -1\n", r"^refine\.steps: must be >= 0"),
        ("tune = ['lambda_v', 'speed']\n", r"^tune: expected a non-empty list of gain names"),
        ("laws = 1\n[ga\n", r"not valid TOML"),
    ],
)
def test_job_validation(tmp_path, text, match):
    with pytest.raises(tuning.JobError, match=match):
        tuning.load_job(_write(tmp_path, text))


def test_job_validation_cli_one_line_exit_2(tmp_path):
    path = _write(tmp_path, "[config]\nwingspan = 1.0\n")
    out = subprocess.run(
        [sys.executable, "-m", "jaxquad.cli", "tune", path, "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "config.wingspan: unknown key" in lines[0]
    assert "Traceback" not in out.stderr


def test_every_repository_job_is_valid():
    folder = os.path.dirname(SMOKE)
    jobs = [tuning.load_job(os.path.join(folder, f)) for f in sorted(os.listdir(folder))]
    names = {j.name for j in jobs}
    assert {"smoke", "law1", "law2", "paper"} <= names
    paper = next(j for j in jobs if j.name == "paper")
    assert paper.laws == (1, 2) and len(paper.tune) == 6
    assert paper.mean_speeds == (0.0, 1.0, 5.0, 10.0) and len(paper.train_seeds) >= 2


KILL_JOB = """
name = "killme"
laws = 1
seed = 5
[config]
duration = 1.0
dt = 0.01
[wind]
mean_speeds = [0.0, 5.0]
train_seeds = [0, 1]
heldout_seeds = [50]
[ga]
population = 12
generations = 40
checkpoint_every = 3
[refine]
steps = 30
"""


def _tune(job, out, resume=False):
    cmd = [sys.executable, "-m", "jaxquad.cli", "tune", job, "--out", out]
    cache = os.path.join(os.path.dirname(out), "jax-cache")  # shared: later runs skip compiling
    env = dict(
        os.environ, JAX_COMPILATION_CACHE_DIR=cache, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0"
    )
    flags = ["--resume"] if resume else []
    return subprocess.Popen(
        cmd + flags, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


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


def _strip_seconds(path):
    rows = open(path).read().strip().splitlines()
    return [",".join(r.split(",")[:-1]) for r in rows]  # seconds is the last column


def test_kill_and_resume_is_bitwise_identical(tmp_path):
    job = _write(tmp_path, KILL_JOB)
    ref_out, out = str(tmp_path / "ref"), str(tmp_path / "killed")
    ref = _tune(job, ref_out)
    assert ref.wait(timeout=300) == 0, ref.stderr.read()

    p1 = _tune(job, out)  # killed in the GA phase, right after a checkpoint
    killed_ga = _kill_when(p1, lambda: (m := _phase(out)) is not None and m["phase"] == "ga")
    p2 = _tune(job, out, resume=True)  # killed in the refinement phase
    killed_rf = _kill_when(p2, lambda: (m := _phase(out)) is not None and len(m["refine"]) > 0)
    assert killed_ga and killed_rf, "the job finished before it could be killed"
    p3 = _tune(job, out, resume=True)
    assert p3.wait(timeout=300) == 0, p3.stderr.read()
    assert "resuming killme at phase refine" in p3.stderr.read()

    for name in ("best_gains.json", "heldout.json"):
        assert (
            open(os.path.join(out, name), "rb").read()
            == open(os.path.join(ref_out, name), "rb").read()
        )
    for name in ("history.csv", "refine.csv"):
        assert _strip_seconds(os.path.join(out, name)) == _strip_seconds(
            os.path.join(ref_out, name)
        )
    assert len(_strip_seconds(os.path.join(out, "history.csv"))) == 41
    # no temporary files left behind
    assert not [f for f in os.listdir(out) if ".tmp" in f]
