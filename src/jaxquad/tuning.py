"""Batch gain tuning (paper section V): a GA over population x winds, then optax
refinement through the differentiable rollout, as resumable jobs defined in TOML.

J(gains) = mean over a training batch of winds (mean speeds x gust seeds) of the
flight cost, averaged over the job's laws. The flight cost is the ISE, plus (optional
``[objective]`` section, docs/model.md §19) ``effort`` x the flight's
control effort and ``pitch_weight`` x max(0, peak_pitch - pitch_limit)^2; a diverged
flight costs the core's finite penalty alone. With a ``[randomize]`` section each
training flight flies its own plant, mass and drag scaled by factors drawn uniformly
once from the job's seed. The genome is the log of the tuned subset of :class:`Gains`
(the others stay fixed), searched within per-gain bounds; every individual flies the
same gusts and the same plants (common random numbers). Held-out evaluation flies the
nominal plant.

A job runs in phases (ga -> refine -> heldout -> done) and checkpoints atomically
(write, then rename) every few generations / steps, so a killed job resumed with
``--resume`` produces bitwise the same results as an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import time
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import optax

import jaxquad as jq
from jaxquad._config import FIELDS as CONFIG_FIELDS
from jaxquad._ga import GAParams, GAState, ga_ask, ga_init, ga_tell
from jaxquad._summary import evaluate_table

LAW_GAINS = {
    1: ("lambda_v", "lam", "k_v", "k_q"),
    2: ("alpha_v", "mu_v", "lam", "k_v", "k_q"),
    "both": ("lambda_v", "alpha_v", "mu_v", "lam", "k_v", "k_q"),
}
DEFAULT_BOUNDS = (0.1, 100.0)


# --------------------------------------------------------------------------- genome


def gains_to_genome(gains: jq.Gains, names) -> jax.Array:
    """The tuned subset of ``gains`` as log-gains, (D,)."""
    return jnp.log(jnp.stack([jnp.asarray(getattr(gains, n)) for n in names]))


def genome_to_gains(genome, names, base: jq.Gains) -> jq.Gains:
    """Gains with the tuned fields exp(genome) and the rest from ``base``. Works on a
    (D,) genome or a (P, D) population (leaves then carry the leading P axis)."""
    genome = jnp.asarray(genome)
    values = {n: jnp.exp(genome[..., i]) for i, n in enumerate(names)}
    batch = genome.shape[:-1]
    rest = {
        n: jnp.broadcast_to(jnp.asarray(getattr(base, n), genome.dtype), batch)
        for n in jq.Gains._fields
        if n not in values
    }
    return jq.Gains(**values, **rest)


# --------------------------------------------------------------------------- jobs


@dataclasses.dataclass(frozen=True)
class Job:
    """A validated tuning job (see ``tuning/*.toml``)."""

    name: str
    laws: tuple
    tune: tuple
    seed: int
    x64: bool
    config: jq.Config
    base_gains: jq.Gains
    mean_speeds: tuple
    train_seeds: tuple
    heldout_seeds: tuple
    turbulence: float
    direction: float
    lower: tuple
    upper: tuple
    ga: GAParams
    generations: int
    checkpoint_every: int
    refine_steps: int
    learning_rate: float
    clip_norm: float
    source_hash: str
    scenario: str = "paper"
    effort_weight: float = 0.0
    pitch_limit: float = 0.6
    pitch_weight: float = 0.0
    mass_scale_range: tuple | None = None
    drag_scale_range: tuple | None = None


class JobError(ValueError):
    """A bad job file: the message names the key."""


_SECTIONS = {
    "": {
        "name",
        "laws",
        "tune",
        "seed",
        "x64",
        "config",
        "wind",
        "bounds",
        "ga",
        "refine",
        "gains",
        "scenario",
        "objective",
        "randomize",
    },
    "wind": {"mean_speeds", "train_seeds", "heldout_seeds", "turbulence", "direction"},
    "ga": {"population", "generations", "checkpoint_every", *GAParams._fields} - {"pop_size"},
    "refine": {"steps", "learning_rate", "clip_norm"},
    "objective": {"effort", "pitch_limit", "pitch_weight"},
    "randomize": {"mass_scale", "drag_scale"},
}
SCENARIOS = ("paper", "flight")


def _num(key, v, lo=None, hi=None, integer=False, open_lo=False):
    ok_type = isinstance(v, int) if integer else isinstance(v, int | float)
    if isinstance(v, bool) or not ok_type or (not integer and not math.isfinite(v)):
        raise JobError(
            f"{key}: expected {'an integer' if integer else 'a finite number'}, got {v!r}"
        )
    if lo is not None and (v <= lo if open_lo else v < lo):
        raise JobError(f"{key}: must be {'>' if open_lo else '>='} {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise JobError(f"{key}: must be <= {hi}, got {v!r}")
    return v


def _seeds(key, v):
    if isinstance(v, str):
        from jaxquad.cli import UsageError, parse_seeds

        try:
            return tuple(parse_seeds(v))
        except UsageError:
            raise JobError(f"{key}: expected a list of integers or a range like '0-15'") from None
    if not isinstance(v, list) or not v:
        raise JobError(f"{key}: expected a non-empty list of integers or a range like '0-15'")
    return tuple(_num(f"{key}[]", s, lo=0, integer=True) for s in v)


def _table(raw, key, what):
    """raw[key] (default empty) if it is a TOML table; else a JobError naming the key."""
    value = raw.get(key, {})
    if not isinstance(value, dict):
        raise JobError(f"{key}: expected {what}")
    return value


def _scale_range(key, v):
    """A [low, high] range of plant scale factors, 0 < low <= high; None if absent."""
    if v is None:
        return None
    if not isinstance(v, list) or len(v) != 2:
        raise JobError(f"{key}: expected [low, high] with 0 < low <= high, got {v!r}")
    lo = float(_num(f"{key}[0]", v[0], lo=0, open_lo=True))
    hi = float(_num(f"{key}[1]", v[1], lo=0, open_lo=True))
    if not lo <= hi:
        raise JobError(f"{key}: need 0 < low <= high, got [{lo}, {hi}]")
    return (lo, hi)


def _check_keys(section, table):
    if not isinstance(table, dict):
        raise JobError(f"{section}: expected a table")
    allowed = _SECTIONS[section]
    for k in table:
        if k not in allowed:
            where = f"{section}.{k}" if section else k
            raise JobError(f"{where}: unknown key; accepted: {', '.join(sorted(allowed))}")


def load_job(path: str) -> Job:
    """Parse and validate a TOML job file; raises :class:`JobError` naming the key."""
    try:
        with open(path, "rb") as fh:
            raw_bytes = fh.read()
    except OSError as e:
        raise JobError(f"{path}: cannot read ({e.strerror})") from None
    try:
        raw = tomllib.loads(raw_bytes.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise JobError(f"{path}: not valid TOML ({e})") from None
    return parse_job(raw, os.path.splitext(os.path.basename(path))[0], raw_bytes)


def parse_job(raw: dict, default_name: str, raw_bytes: bytes = b"") -> Job:
    _check_keys("", raw)
    for s in ("wind", "ga", "refine", "objective", "randomize"):
        _check_keys(s, raw.get(s, {}))
    name = raw.get("name", default_name)
    if not isinstance(name, str) or not name or "/" in name:
        raise JobError(f"name: expected a non-empty string without '/', got {name!r}")
    laws_raw = raw.get("laws", "both")
    if laws_raw not in (1, 2, "both") or isinstance(laws_raw, bool):
        raise JobError(f'laws: accepted 1, 2 or "both", got {laws_raw!r}')
    laws = (1, 2) if laws_raw == "both" else (laws_raw,)
    tune = raw.get("tune", list(LAW_GAINS[laws_raw]))
    if not isinstance(tune, list) or not tune or any(t not in jq.Gains._fields for t in tune):
        raise JobError(f"tune: expected a non-empty list of gain names from {jq.Gains._fields}")
    if len(set(tune)) != len(tune):
        raise JobError("tune: gain names must be unique")
    seed = _num("seed", raw.get("seed", 0), lo=0, integer=True)
    x64 = raw.get("x64", False)
    if not isinstance(x64, bool):
        raise JobError(f"x64: expected true or false, got {x64!r}")

    cfg_raw = _table(raw, "config", "a table of Config fields")
    for k in cfg_raw:
        if k not in CONFIG_FIELDS:
            raise JobError(f"config.{k}: unknown key; accepted: {', '.join(CONFIG_FIELDS)}")
    if "law" in cfg_raw:
        raise JobError("config.law: set the job's laws with the top-level key 'laws'")
    scenario = raw.get("scenario", "paper")
    if scenario not in SCENARIOS:
        raise JobError(f'scenario: accepted "paper" or "flight", got {scenario!r}')
    try:
        config = (jq.Config.flight if scenario == "flight" else jq.Config)(**cfg_raw)
    except (ValueError, TypeError) as e:
        raise JobError(str(e)) from None

    obj = raw.get("objective", {})
    effort_w = float(_num("objective.effort", obj.get("effort", 0.0), lo=0))
    pitch_limit = float(
        _num("objective.pitch_limit", obj.get("pitch_limit", 0.6), lo=0, open_lo=True)
    )
    pitch_w = float(_num("objective.pitch_weight", obj.get("pitch_weight", 0.0), lo=0))
    rnd = raw.get("randomize", {})
    mass_range = _scale_range("randomize.mass_scale", rnd.get("mass_scale"))
    drag_range = _scale_range("randomize.drag_scale", rnd.get("drag_scale"))

    gains_raw = _table(raw, "gains", "a table of fixed gain values")
    for k, v in gains_raw.items():
        if k not in jq.Gains._fields:
            raise JobError(f"gains.{k}: unknown gain; accepted: {', '.join(jq.Gains._fields)}")
        _num(f"gains.{k}", v, lo=0, open_lo=True)
    base = jq.Gains.from_dict(gains_raw)

    wind = raw.get("wind", {})
    speeds = wind.get("mean_speeds", [0.0, 1.0, 5.0, 10.0])
    if not isinstance(speeds, list) or not speeds:
        raise JobError("wind.mean_speeds: expected a non-empty list of speeds [m/s]")
    speeds = tuple(float(_num("wind.mean_speeds[]", s, lo=0)) for s in speeds)
    train = _seeds("wind.train_seeds", wind.get("train_seeds", [0, 1, 2, 3]))
    held = _seeds("wind.heldout_seeds", wind.get("heldout_seeds", "1000-1015"))
    if set(train) & set(held):
        raise JobError("wind.heldout_seeds: must not overlap wind.train_seeds")
    turb = float(_num("wind.turbulence", wind.get("turbulence", 0.2), lo=0))
    direction = float(_num("wind.direction", wind.get("direction", math.pi / 2)))

    bounds_raw = _table(raw, "bounds", "a table of [low, high] per gain")
    for k in bounds_raw:
        if k not in tune:
            raise JobError(f"bounds.{k}: not a tuned gain; tuned: {', '.join(tune)}")
    lower, upper = [], []
    for n in tune:
        b = bounds_raw.get(n, list(DEFAULT_BOUNDS))
        if not isinstance(b, list) or len(b) != 2:
            raise JobError(f"bounds.{n}: expected [low, high]")
        lo = float(_num(f"bounds.{n}[0]", b[0], lo=0, open_lo=True))
        hi = float(_num(f"bounds.{n}[1]", b[1], lo=0, open_lo=True))
        if not lo < hi:
            raise JobError(f"bounds.{n}: need 0 < low < high, got [{lo}, {hi}]")
        lower.append(lo)
        upper.append(hi)

    ga_raw = dict(raw.get("ga", {}))
    pop = _num("ga.population", ga_raw.pop("population", 64), lo=4, integer=True)
    gens = _num("ga.generations", ga_raw.pop("generations", 30), lo=1, integer=True)
    every = _num("ga.checkpoint_every", ga_raw.pop("checkpoint_every", 5), lo=1, integer=True)
    ga_kw = {}
    for k, v in ga_raw.items():
        default = getattr(GAParams(), k)
        is_int = isinstance(default, int)
        ga_kw[k] = _num(f"ga.{k}", v, lo=0, integer=is_int)
        if k in ("crossover_rate", "mutation_rate", "mutation_decay") and v > 1:
            raise JobError(f"ga.{k}: accepted range [0, 1], got {v!r}")
    ga = GAParams(pop_size=pop, **ga_kw)
    if not 0 <= ga.n_elite < pop:
        raise JobError(f"ga.n_elite: accepted range [0, population), got {ga.n_elite}")
    if not 1 <= ga.tournament_size <= pop:
        raise JobError(
            f"ga.tournament_size: accepted range [1, population], got {ga.tournament_size}"
        )

    ref = raw.get("refine", {})
    steps = _num("refine.steps", ref.get("steps", 40), lo=0, integer=True)
    lr = float(_num("refine.learning_rate", ref.get("learning_rate", 0.02), lo=0, open_lo=True))
    clip = float(_num("refine.clip_norm", ref.get("clip_norm", 1.0), lo=0, open_lo=True))
    return Job(
        name, laws, tuple(tune), seed, x64, config, base, speeds, train, held, turb, direction,
        tuple(lower), tuple(upper), ga, gens, every, steps, lr, clip,
        hashlib.sha256(raw_bytes).hexdigest(), scenario, effort_w, pitch_limit, pitch_w,
        mass_range, drag_range,
    )  # fmt: skip


# --------------------------------------------------------------------------- objective


# fold_in constant of the plant draws' key (the GA uses PRNGKey(seed) itself)
_PLANT_STREAM = 0x504C414E  # "PLAN"


def plant_draws(job: Job, n_flights: int, dtype=None):
    """The training plants' scale factors: (mass_scale, drag_scale), each (n_flights,)
    drawn uniformly from the job's ranges with a key from the job's seed (the same
    draws every call: common random numbers); a factor the job does not randomise is
    all ones. None when the job randomises nothing."""
    if job.mass_scale_range is None and job.drag_scale_range is None:
        return None
    dtype = jnp.result_type(float) if dtype is None else dtype
    key = jax.random.fold_in(jax.random.PRNGKey(job.seed), _PLANT_STREAM)
    out = []
    ranges = (job.mass_scale_range, job.drag_scale_range)
    for k, rng in zip(jax.random.split(key), ranges, strict=True):
        if rng is None:
            out.append(jnp.ones((n_flights,), dtype))
        else:
            out.append(jax.random.uniform(k, (n_flights,), dtype, rng[0], rng[1]))
    return tuple(out)


def flight_cost(costs: jq.Costs, job: Job):
    """Per-flight cost: ISE + effort x effort + pitch_weight x max(0, peak_pitch -
    pitch_limit)^2, the penalty alone (``costs.ise``) for a diverged flight. With both
    weights 0 it is ``costs.ise`` itself (the paper's objective, bit for bit)."""
    extra = None
    if job.effort_weight:
        extra = job.effort_weight * costs.effort
    if job.pitch_weight:
        over = jnp.maximum(costs.peak_pitch - job.pitch_limit, 0.0)
        term = job.pitch_weight * over**2
        extra = term if extra is None else extra + term
    if extra is None:
        return costs.ise
    return jnp.where(costs.diverged, costs.ise, costs.ise + extra)


def make_objective(job: Job, seeds=None):
    """J(genome) for a (D,) genome and the population version (P, D) -> (P,), plus the
    diverged fraction, all jit-compiled. Common random numbers: one wind batch and, for
    a randomised job, one plant per flight (:func:`plant_draws`)."""
    seeds = job.train_seeds if seeds is None else seeds
    winds = jq.wind_batch(job.mean_speeds, seeds, job.direction, job.turbulence)
    configs = [job.config.replace(law=law) for law in job.laws]
    dtype = jnp.result_type(float)
    draws = plant_draws(job, int(winds.speed.shape[0]), dtype)
    phys = None
    if draws is not None:  # one plant per flight (scaled_physical broadcasts every leaf)
        phys = jq.scaled_physical(job.config.physical(dtype), *draws)

    def costs(gains):
        return [jq.evaluate(gains, c, winds, phys) for c in configs]

    def population(genomes):
        gains = genome_to_gains(genomes, job.tune, job.base_gains)
        cs = costs(gains)
        j = sum(flight_cost(c, job).mean(axis=-1) for c in cs) / len(cs)
        div = sum(c.diverged.mean() for c in cs) / len(cs)
        return j, div

    def single(genome):
        gains = genome_to_gains(genome, job.tune, job.base_gains)
        return sum(flight_cost(c, job).mean() for c in costs(gains)) / len(configs)

    return jax.jit(single), jax.jit(population)


def objective_settings(job: Job) -> dict:
    """The job's objective and plant randomisation, JSON-able (for summary.json)."""
    draws = plant_draws(job, len(job.mean_speeds) * len(job.train_seeds))
    return {
        "scenario": job.scenario,
        "objective": {
            "effort": job.effort_weight,
            "pitch_limit": job.pitch_limit,
            "pitch_weight": job.pitch_weight,
        },
        "randomize": {
            "mass_scale": None if job.mass_scale_range is None else list(job.mass_scale_range),
            "drag_scale": None if job.drag_scale_range is None else list(job.drag_scale_range),
            "seed": job.seed if draws is not None else None,
            "train_mass_scale": None if draws is None else np.asarray(draws[0]).tolist(),
            "train_drag_scale": None if draws is None else np.asarray(draws[1]).tolist(),
        },
    }


# --------------------------------------------------------------------------- files


def atomic_write(path: str, data: str | bytes) -> None:
    """Write to a temporary file in the same folder, fsync, then rename over ``path``."""
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb" if isinstance(data, bytes) else "w") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _csv(rows, columns) -> str:
    lines = [",".join(columns)]
    for r in rows:
        lines.append(
            ",".join(repr(r[c]) if isinstance(r[c], float) else str(r[c]) for c in columns)
        )
    return "\n".join(lines) + "\n"


HISTORY_COLUMNS = (
    "generation",
    "best",
    "median",
    "worst_finite",
    "frac_diverged",
    "best_so_far",
    "seconds",
)
REFINE_COLUMNS = ("step", "objective", "grad_norm", "seconds")


def _save_checkpoint(out, ck: dict) -> None:
    import io

    buf = io.BytesIO()
    arrays = {k: np.asarray(v) for k, v in ck.items() if k != "meta"}
    np.savez(buf, meta=np.asarray(json.dumps(ck["meta"])), **arrays)
    atomic_write(os.path.join(out, "checkpoint.npz"), buf.getvalue())


def _load_checkpoint(out) -> dict | None:
    path = os.path.join(out, "checkpoint.npz")
    if not os.path.exists(path):
        return None
    with np.load(path) as z:
        ck = {k: z[k] for k in z.files}
    ck["meta"] = json.loads(str(ck["meta"]))
    return ck


# --------------------------------------------------------------------------- the job


class _Progress:
    def __init__(self, total, label, stream=sys.stderr):
        self.total, self.label, self.stream = total, label, stream
        self.tty = stream.isatty()

    def update(self, i, text):
        width = 24
        filled = int(width * i / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        line = f"{self.label} [{bar}] {i}/{self.total} {text}"
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        if self.tty and i == self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_job(job: Job, out: str, resume: bool = False, log=sys.stderr) -> dict:
    """Run (or resume) a job into folder ``out``; returns its summary dict."""
    os.makedirs(out, exist_ok=True)
    for f in os.listdir(out):  # temporary files of a run killed inside atomic_write
        if ".tmp-" in f:
            os.remove(os.path.join(out, f))
    dtype = jnp.result_type(float)
    if job.x64 and dtype != jnp.float64:
        raise JobError("x64: the job asks for float64; enable jax_enable_x64 before running it")
    lower = jnp.log(jnp.asarray(job.lower, dtype))
    upper = jnp.log(jnp.asarray(job.upper, dtype))
    single, population = make_objective(job)
    t_start = time.perf_counter()

    ck = _load_checkpoint(out) if resume else None
    if ck is not None and ck["meta"]["source_hash"] != job.source_hash:
        raise JobError(f"--resume: the checkpoint in {out} belongs to a different job file")
    ga_template = ga_init(jax.random.PRNGKey(job.seed), lower, upper, job.ga)
    if ck is None:
        meta = {"source_hash": job.source_hash, "phase": "ga", "history": [], "refine": []}
        state = ga_template
    else:
        meta = ck["meta"]
        state = jax.tree.unflatten(
            jax.tree.structure(ga_template),
            [jnp.asarray(ck[f"ga_{i}"]) for i in range(len(GAState._fields))],
        )
        print(f"resuming {job.name} at phase {meta['phase']}", file=log)

    def checkpoint(extra=None):
        arrays = {f"ga_{i}": leaf for i, leaf in enumerate(jax.tree.leaves(state))}
        arrays.update(extra or {})
        _save_checkpoint(out, {"meta": meta, **arrays})
        atomic_write(os.path.join(out, "history.csv"), _csv(meta["history"], HISTORY_COLUMNS))

    @jax.jit
    def generation(state):
        pop, state = ga_ask(state, lower, upper, job.ga)
        fit, div = population(pop)
        return ga_tell(state, pop, fit, job.ga), fit, div

    # ---- GA
    if meta["phase"] == "ga":
        bar = _Progress(job.generations, f"{job.name} GA", log)
        while len(meta["history"]) < job.generations:
            t0 = time.perf_counter()
            state, fit, div = jax.block_until_ready(generation(state))
            fit = np.asarray(fit, dtype=np.float64)
            finite = fit[np.isfinite(fit)]
            meta["history"].append(
                {
                    "generation": len(meta["history"]) + 1,
                    "best": float(finite.min()) if finite.size else math.inf,
                    "median": float(np.median(finite)) if finite.size else math.inf,
                    "worst_finite": float(finite.max()) if finite.size else math.inf,
                    "frac_diverged": float(div),
                    "best_so_far": float(state.best_f),
                    "seconds": time.perf_counter() - t0,
                }
            )
            h = meta["history"][-1]
            bar.update(
                len(meta["history"]), f"best J {h['best_so_far']:.5g} ({h['seconds']:.2f} s/gen)"
            )
            g = len(meta["history"])
            if g % job.checkpoint_every == 0 or g == job.generations:
                if g == job.generations:
                    meta["phase"] = "refine"
                checkpoint()

    # ---- gradient refinement (Adam with clipping, on log-gains)
    opt = optax.chain(optax.clip_by_global_norm(job.clip_norm), optax.adam(job.learning_rate))
    x0 = jnp.asarray(state.best_x, dtype)
    refine_template = (x0, opt.init(x0), x0, jnp.asarray(math.inf, dtype))
    if meta["phase"] == "refine":
        tree = jax.tree.structure(refine_template)
        n = len(jax.tree.leaves(refine_template))
        carry = (
            jax.tree.unflatten(tree, [jnp.asarray(ck[f"rf_{i}"]) for i in range(n)])
            if ck is not None and "rf_0" in ck
            else refine_template
        )
        value_and_grad = jax.jit(jax.value_and_grad(single))

        @jax.jit
        def refine_step(carry):
            x, opt_state, best_x, best_j = carry
            j, g = value_and_grad(x)
            g = jnp.where(jnp.isfinite(g), g, 0.0)
            better = j < best_j
            best_x, best_j = jnp.where(better, x, best_x), jnp.where(better, j, best_j)
            upd, opt_state = opt.update(g, opt_state, x)
            x = jnp.clip(optax.apply_updates(x, upd), lower, upper)
            return (x, opt_state, best_x, best_j), j, optax.global_norm(g)

        bar = _Progress(job.refine_steps, f"{job.name} refine", log)
        while len(meta["refine"]) < job.refine_steps:
            t0 = time.perf_counter()
            carry, j, gn = jax.block_until_ready(refine_step(carry))
            meta["refine"].append(
                {
                    "step": len(meta["refine"]),
                    "objective": float(j),
                    "grad_norm": float(gn),
                    "seconds": time.perf_counter() - t0,
                }
            )
            bar.update(len(meta["refine"]), f"J {float(j):.5g}")
            k = len(meta["refine"])
            if k % job.checkpoint_every == 0 or k == job.refine_steps:
                _checkpoint_refine(meta, carry, checkpoint)
        # the last iterate is evaluated too
        j_last = float(single(carry[0]))
        x_best, j_best = (
            (carry[2], float(carry[3])) if float(carry[3]) < j_last else (carry[0], j_last)
        )
        meta["refine_best"] = {"objective": j_best, "genome": np.asarray(x_best).tolist()}
        meta["phase"] = "heldout"
        _checkpoint_refine(meta, carry, checkpoint)
        atomic_write(os.path.join(out, "refine.csv"), _csv(meta["refine"], REFINE_COLUMNS))

    # ---- choose, held-out evaluation, outputs
    ga_best_x = jnp.asarray(state.best_x, dtype)
    j_ga = float(single(ga_best_x))
    refined = meta.get("refine_best", {"objective": math.inf, "genome": None})
    keep_refined = refined["genome"] is not None and refined["objective"] < j_ga
    x_final = jnp.asarray(refined["genome"], dtype) if keep_refined else ga_best_x
    tuned = genome_to_gains(x_final, job.tune, job.base_gains)
    paper = jq.Gains.paper(dtype)
    heldout = {
        "mean_speeds": list(job.mean_speeds),
        "seeds": list(job.heldout_seeds),
        "turbulence": job.turbulence,
        "tuned_gains": tuned.to_dict(),
        "paper_gains": paper.to_dict(),
        "tuned": evaluate_table(
            tuned, job.config, job.laws, job.mean_speeds, job.heldout_seeds, job.turbulence,
            job.direction,
        ),
        "paper": evaluate_table(
            paper, job.config, job.laws, job.mean_speeds, job.heldout_seeds, job.turbulence,
            job.direction,
        ),
    }  # fmt: skip
    summary = {
        "job": job.name,
        "laws": list(job.laws),
        "tuned_fields": list(job.tune),
        "objective_ga": j_ga,
        "objective_refined": refined["objective"],
        "kept": "refined" if keep_refined else "ga",
        "objective_final": refined["objective"] if keep_refined else j_ga,
        "objective_paper": float(single(gains_to_genome(paper, job.tune).astype(dtype)))
        if all(getattr(job.base_gains, n) == getattr(paper, n) for n in jq.Gains._fields)
        else None,
        "generations": job.generations,
        "population": job.ga.pop_size,
        "refine_steps": job.refine_steps,
        "train_winds": len(job.mean_speeds) * len(job.train_seeds),
        **objective_settings(job),
        "dtype": str(np.dtype(dtype)),
        "seconds_per_generation_median": float(np.median([h["seconds"] for h in meta["history"]])),
        "seconds_this_run": time.perf_counter() - t_start,
    }
    atomic_write(os.path.join(out, "best_gains.json"), json.dumps(tuned.to_dict(), indent=2) + "\n")
    atomic_write(os.path.join(out, "heldout.json"), json.dumps(heldout, indent=2) + "\n")
    atomic_write(os.path.join(out, "summary.json"), json.dumps(summary, indent=2) + "\n")
    atomic_write(os.path.join(out, "history.csv"), _csv(meta["history"], HISTORY_COLUMNS))
    atomic_write(os.path.join(out, "refine.csv"), _csv(meta["refine"], REFINE_COLUMNS))
    _convergence_plot(meta, out, job, log)
    meta["phase"] = "done"
    checkpoint()
    return summary


def _objective_label(job):
    terms = "ISE"
    if job.effort_weight:
        terms += " + effort term"
    if job.pitch_weight:
        terms += " + pitch term"
    randomised = job.mass_scale_range is not None or job.drag_scale_range is not None
    where = "training flights (randomised plants)" if randomised else "training winds"
    return f"J = mean {terms} over {where}" + (" [m^2]" if terms == "ISE" else "")


def _checkpoint_refine(meta, carry, checkpoint):
    checkpoint({f"rf_{i}": leaf for i, leaf in enumerate(jax.tree.leaves(carry))})


def _convergence_plot(meta, out, job, log):
    try:
        from jaxquad import plots

        plots._plt()
    except ImportError:
        print(
            "convergence.png skipped: matplotlib not installed (pip install 'jaxquad[plot]')",
            file=log,
        )
        return
    h = meta["history"]
    gens = [r["generation"] for r in h]
    series = [
        ("GA best of generation", gens, [r["best"] for r in h], "o-"),
        ("GA median", gens, [r["median"] for r in h], "s--"),
        ("GA best so far", gens, [r["best_so_far"] for r in h], "k-"),
    ]
    if meta["refine"]:
        steps = [len(gens) + r["step"] + 1 for r in meta["refine"]]
        series.append(("refinement (Adam)", steps, [r["objective"] for r in meta["refine"]], "r.-"))
    plots.line_figure(
        series, "GA generation, then refinement step",
        _objective_label(job), f"tuning job '{job.name}': convergence",
        os.path.join(out, "convergence.png"), logy=True,
    )  # fmt: skip
