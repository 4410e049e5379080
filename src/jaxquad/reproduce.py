"""Reproduce the paper's Table II and Figures 7-11 (``jaxquad reproduce``).

:func:`run` regenerates, from the committed tuning-job outputs (running the job
``tuning/paper.toml`` only if they are missing, or with ``retune``):

* ``table2.md`` / ``table2.json``: ISE (paper eq. 42) for W = 0, 1, 5, 10 m/s, laws 1
  and 2, mean +- std over gust seeds (default turbulence) and the turbulence-free
  (deterministic mean wind) value, for the paper's gains and the tuned gains, beside
  the paper's Table II, for the default model and each model variant the spec names;
  plus the flight section (rows "flight" and "flight-robustness": the flight scenario's
  ISE, peak pitch, saturation, delay margins and mass/drag corners; see
  :mod:`jaxquad._reproduce_flight`);
* ``fig7`` ... ``fig11``: equivalents of the paper's figures, ``ga_convergence.png``,
  ``ise_vs_wind.png`` and ``rigid_body.png`` (where the rigid-body plant diverges);
* ``run.json``: what was run (command, machine, wall time, seeds, gains), the
  steady-state errors, divergence times and the paper's qualitative claims, each
  checked against the numbers.

Everything is computed in float64 (``run`` switches ``jax_enable_x64`` on: it is an
application). Evaluations are grouped by configuration: one ``jaxquad.evaluate`` call
per (configuration, gain set) flies every seed of every mean speed (plus the
turbulence-free winds) in one batch, so each configuration compiles once. Diverged
flights are counted per row, never averaged (:func:`jaxquad._summary.summarize`).
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

SPEEDS = (0.0, 1.0, 5.0, 10.0)
SEEDS_FULL = tuple(range(2000, 2016))
SEEDS_QUICK = (2000, 2001)
QUICK_DURATION = 15.0  # s: long enough for the paper's law-2 gains and the rigid body to diverge
TURBULENCE = 0.2  # I_h (I_v = I_h / 2): the spec's default
DIRECTION = math.pi / 2  # lateral wind along +Y
DEFAULT_TUNING_DIR = os.path.join("results", "tuning", "paper")
DEFAULT_JOB = os.path.join("tuning", "paper.toml")

# The paper's Table II (ISE, m^2), docs/model.md §11.
PAPER_TABLE2 = {
    1: {0.0: 0.00439, 1.0: 0.00476, 5.0: 0.01416, 10.0: 0.04379},
    2: {0.0: 0.00440, 1.0: 0.00447, 5.0: 0.00569, 10.0: 0.00946},
}
PAPER_GAINS_TEXT = "lambda_v = 5, alpha_v = 5, mu_v = 0.5, lambda = 30, kV = 7, kQ = 3"
# The paper's gains with only law 2's damping raised to a damping ratio of 0.7 for the
# designed error dynamics s^2 + mu_v s + alpha_v (the paper's mu_v = 0.5 gives 0.11).
DAMPING_RATIO = 0.7
DAMPED_MU_V = 2 * DAMPING_RATIO * math.sqrt(5.0)
GAIN_SETS = ("paper", "paper-damped", "tuned")
GAIN_LABELS = {
    "paper": "(a) paper's gains",
    "paper-damped": f"(a') paper's gains, law-2 damping mu_v = {DAMPED_MU_V:.3g} (ratio 0.7)",
    "tuned": "(b) tuned gains",
}


@dataclasses.dataclass(frozen=True)
class Variant:
    """One model variant: a base Config (law set per row), the laws it is flown with,
    and the laws whose whole batch is also flown with ``rollout`` (time series, for
    divergence times and figures)."""

    name: str
    title: str
    config_kw: tuple
    laws: tuple = (1, 2)
    rollout_laws: tuple = ()
    direction: float = DIRECTION

    def config(self, law, duration):
        import jaxquad as jq

        kw = dict(self.config_kw)
        if duration is not None:
            kw["duration"] = duration
        return jq.Config(law=law, **kw)


VARIANTS = (
    Variant(
        "default",
        "default model (spec): nonholonomic plant, along-heading wind coupling, derived I&I "
        "(eq. 40 re-derived), law 2 started at the reference (Delta0 = 0), helix R = 2 m",
        (),
        rollout_laws=(1, 2),
    ),
    Variant(
        "ii-paper-form",
        "I&I pitch law as printed (eq. 40: x1 coefficient without the factor lambda)",
        (("ii_form", "paper"),),
    ),
    Variant(
        "air-relative",
        "air-relative wind coupling (fixed-wing wind triangle: the vehicle drifts with the wind)",
        (("wind_coupling", "air-relative"),),
    ),
    Variant(
        "law2-bumpless",
        "law 2 with the paper's Delta(t0) (bumpless start, V_c(0) = v(0) = 0); law 1 is "
        "unaffected by this option (same as default)",
        (("law2_start", "bumpless"),),
        laws=(2,),
    ),
    Variant(
        "rigid-body",
        "rigid-body plant (eqs. 20-21, roll held at zero), default helix R = 2 m, w = 0.5 rad/s",
        (("plant", "rigid-body"),),
        rollout_laws=(1, 2),
    ),
    Variant(
        "rigid-body-gentle",
        "rigid-body plant on a gentle helix (R = 10 m, w = 0.1 rad/s: ground speed 1 m/s)",
        (("plant", "rigid-body"), ("path_params", (("omega", 0.1), ("radius", 10.0)))),
        rollout_laws=(1,),
    ),
    Variant(
        "line-headwind",
        "straight path along +X at 1 m/s with a head wind (beta_w = pi): a constant "
        "disturbance along the heading (added to locate where law 2's integral action pays)",
        (("path", "line"),),
        rollout_laws=(1, 2),
        direction=math.pi,
    ),
    Variant(
        "rigid-body-side-drag",
        "rigid-body plant, default helix, lateral drag dy = 3 1/s (acts as a fixed-wing's "
        "side force; unphysical for a quadrotor)",
        (("plant", "rigid-body"), ("drag_y", 3.0)),
    ),
)

ROW_KEYS = (
    "variant", "gains", "law", "wind_speed", "turbulence", "ise_mean", "ise_std", "n_seeds",
    "n_diverged", "paper_ise",
)  # fmt: skip

FIGURES = (
    "fig7.png",  # tracking errors, no wind, law 1
    "fig8.png",  # 3-D path, no wind
    "fig9.png",  # 3-D paths in wind of 1, 5, 10 m/s
    "fig10.png",  # tracking errors, law 1 vs law 2, 10 m/s
    "fig11.png",  # 3-D paths, law 1 vs law 2, 10 m/s
    "ga_convergence.png",
    "ise_vs_wind.png",
    "rigid_body.png",
    "headwind_line.png",  # law 1 vs law 2 on a straight path in head wind (full run only)
)
OUTPUTS = ("table2.md", "table2.json", "run.json", *FIGURES)
# --quick flies the variants the issue names (the extras add compile time, not checks).
QUICK_VARIANTS = ("ii-paper-form", "air-relative", "rigid-body", "rigid-body-gentle")


# --------------------------------------------------------------------------- helpers


class _Log:
    def __init__(self, stream):
        self.stream = stream
        self.t0 = time.perf_counter()

    def elapsed(self):
        return time.perf_counter() - self.t0

    def __call__(self, msg):
        print(f"reproduce [{self.elapsed():7.1f} s] {msg}", file=self.stream, flush=True)


def _repo_path(rel):
    """``rel`` relative to the working directory if it exists there, else to the repo."""
    if os.path.isabs(rel) or os.path.exists(rel):
        return rel
    root = Path(__file__).resolve().parents[2]
    cand = root / rel
    return str(cand) if cand.exists() else rel


def _atomic_write(path, text):
    from jaxquad.tuning import atomic_write

    atomic_write(path, text)


def _finite_or_none(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def machine_description() -> dict:
    """Cores, CPU model, accelerator and versions of the machine running this."""
    import jax

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        cores = os.cpu_count()
    model = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:  # pragma: no cover
        pass
    backend = jax.default_backend()
    accel = "no GPU" if backend == "cpu" else f"{backend}: {jax.devices()[0].device_kind}"
    return {
        "summary": f"{cores}-core CPU, {accel}",
        "cores": cores,
        "cpu": model,
        "jax_backend": backend,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "numpy": np.__version__,
    }


def table_winds(speeds, seeds, direction=DIRECTION):
    """The one wind batch every configuration flies: ``wind_batch(speeds, seeds)`` at the
    default turbulence (speed-major), then the turbulence-free winds (one per speed)."""
    import jax
    import jax.numpy as jnp

    import jaxquad as jq

    turb = jq.wind_batch(speeds, seeds, direction=direction, turbulence=TURBULENCE)
    calm = jq.wind_batch(speeds, seeds[:1], direction=direction, turbulence=0.0)
    return jax.tree.map(lambda a, b: jnp.concatenate([a, b]), turb, calm)


def _batch_rollout():
    import jax

    import jaxquad as jq

    @jax.jit
    def flights(gains, config, winds):
        return jax.vmap(lambda w: jq.rollout(gains, config, w))(winds)

    return flights


def _take(tree, i):
    import jax

    return jax.tree.map(lambda a: np.asarray(a[i]), tree)


def _trim(tr):
    """A flight cut at its divergence (the state is frozen after it)."""
    if not bool(tr.diverged):
        return tr
    keep = np.asarray(tr.t) <= float(tr.diverged_at) + 1e-12
    return tr._replace(**{f: np.asarray(getattr(tr, f))[keep] for f in _SERIES})


_SERIES = (
    "t", "position", "reference", "velocity", "attitude", "forward_speed", "velocity_command",
    "speed_command", "heading_command", "inputs", "error", "heading_error", "wind",
)  # fmt: skip


def steady_state_error(tr) -> float | None:
    """Mean planar position error ||p_xy - p_ref_xy|| [m] over the last third of a flight
    (None if it diverged)."""
    if bool(tr.diverged):
        return None
    t = np.asarray(tr.t)
    e = np.asarray(tr.error)[:, :2]
    late = t >= t[-1] * 2 / 3
    return float(np.linalg.norm(e[late], axis=1).mean())


# --------------------------------------------------------------------------- tuning outputs


def tuned_outputs(tuning_dir, job_file, retune, log) -> dict:
    """best_gains.json (+ history, refine, summary) of the tuning job; runs the job when
    they are missing or ``retune``. The job runs in its own precision (its ``x64`` key)."""
    import jax

    need = [os.path.join(tuning_dir, f) for f in ("best_gains.json", "history.csv")]
    if retune or not all(os.path.exists(p) for p in need):
        from jaxquad import tuning

        job = tuning.load_job(job_file)
        resume = not retune and os.path.exists(os.path.join(tuning_dir, "checkpoint.npz"))
        why = "--retune" if retune else "its outputs are missing"
        log(f"running tuning job {job_file} into {tuning_dir} ({why}; resume={resume})")
        prev = bool(jax.config.jax_enable_x64)
        jax.config.update("jax_enable_x64", job.x64)
        try:
            tuning.run_job(job, tuning_dir, resume=resume, log=log.stream)
        finally:
            jax.config.update("jax_enable_x64", prev)
        log("tuning job done")
    out = {"dir": tuning_dir}
    try:
        with open(need[0]) as fh:
            out["gains"] = json.load(fh)
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"tuned gains: cannot read {need[0]} ({e})") from None
    if not isinstance(out["gains"], dict):
        raise ValueError(f"tuned gains: {need[0]} must hold a JSON object of gains")
    out["history"] = _read_csv(need[1])
    refine = os.path.join(tuning_dir, "refine.csv")
    out["refine"] = _read_csv(refine) if os.path.exists(refine) else []
    summary = os.path.join(tuning_dir, "summary.json")
    out["summary"] = None
    if os.path.exists(summary):
        with open(summary) as fh:
            out["summary"] = json.load(fh)
    return out


def _read_csv(path):
    with open(path, newline="") as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


# --------------------------------------------------------------------------- the run


def run(
    out="results",
    quick=False,
    retune=False,
    log=sys.stderr,
    tuning_dir=None,
    job_file=None,
    command=None,
    variants=None,
    flight_tuning_dir=None,
) -> dict:
    """Regenerate Table II, the figures and run.json into ``out``; returns run.json's dict.

    ``quick``: 2 seeds and a 15 s flight (a smoke check, marked in every output);
    ``retune``: rerun the tuning job even if its outputs exist; ``tuning_dir``: where
    the job's outputs are (default results/tuning/paper); ``job_file``: the job
    (default tuning/paper.toml); ``variants``: names from :data:`VARIANTS` (default all;
    "default" is always included); ``flight_tuning_dir``: the flight tuning job's outputs
    (default results/tuning/flight) for the flight section (:mod:`jaxquad._reproduce_flight`).
    """
    import jax

    import jaxquad as jq

    say = _Log(log)
    tuning_dir = _repo_path(tuning_dir or DEFAULT_TUNING_DIR)
    job_file = _repo_path(job_file or DEFAULT_JOB)
    names = [v.name for v in VARIANTS]
    if variants is None:
        variants = QUICK_VARIANTS if quick else names
    wanted = ["default", *variants]
    unknown = sorted(set(wanted) - set(names))
    if unknown:
        raise ValueError(f"reproduce: unknown variant {unknown[0]!r}; accepted: {', '.join(names)}")
    chosen = [v for v in VARIANTS if v.name in wanted]
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise ValueError(f"--out: cannot create {out!r} ({e.strerror})") from None

    tuned_info = tuned_outputs(tuning_dir, job_file, retune, say)
    jax.config.update("jax_enable_x64", True)
    dtype = "float64"
    gain_sets = make_gain_sets(tuned_info["gains"])

    seeds = SEEDS_QUICK if quick else SEEDS_FULL
    duration = QUICK_DURATION if quick else None
    wind_sets = {d: table_winds(SPEEDS, seeds, d) for d in {v.direction for v in chosen}}
    n_turb = len(SPEEDS) * len(seeds)
    n_flights = n_turb + len(SPEEDS)
    base_cfg = jq.Config() if duration is None else jq.Config(duration=duration)
    say(
        f"{'QUICK smoke run: ' if quick else ''}{len(chosen)} variants, laws 1-2, gains "
        f"{', '.join(gain_sets)}, {n_flights} flights per batch ({len(SPEEDS)} speeds x "
        f"{len(seeds)} seeds + {len(SPEEDS)} turbulence-free), {base_cfg.duration:g} s at dt = "
        f"{base_cfg.dt:g} s, {dtype}; tuned gains from {tuning_dir}"
    )

    rows, flights, timings = [], {}, []
    batch_rollout = _batch_rollout()
    for var in chosen:
        winds = wind_sets[var.direction]
        for law in var.laws:
            cfg = var.config(law, duration)
            t0 = time.perf_counter()
            for gname, g in gain_sets.items():
                costs = jq.evaluate(g, cfg, winds)
                rows += _rows_of(costs, var, gname, law, seeds, cfg, quick, dtype)
            dt_eval = time.perf_counter() - t0
            n_eval = len(gain_sets) * n_flights
            msg = f"{var.name} law {law}: evaluate {n_eval} flights in {dt_eval:.1f} s"
            if law in var.rollout_laws:
                t1 = time.perf_counter()
                for gname, g in gain_sets.items():
                    trs = jax.block_until_ready(batch_rollout(g, cfg, winds))
                    flights[(var.name, gname, law)] = _keep_flights(trs, seeds)
                    _add_divergence_times(rows, var.name, gname, law, trs, n_turb)
                    del trs
                msg += f"; rollout (time series) in {time.perf_counter() - t1:.1f} s"
            timings.append({"variant": var.name, "law": law, "seconds": time.perf_counter() - t0})
            say(msg)
    from jaxquad import _reproduce_flight as flight

    flight_dir = _repo_path(flight_tuning_dir or flight.DEFAULT_TUNING_DIR)
    flight_rows, robust_rows, flight_meta = flight.run_section(
        gain_sets, seeds, quick, dtype, flight_dir, say
    )
    rows += flight_rows
    _add_ratios(rows)
    table = json.dumps(rows + robust_rows, indent=1, allow_nan=False) + "\n"
    _atomic_write(os.path.join(out, "table2.json"), table)
    say(f"wrote {os.path.join(out, 'table2.json')} ({len(rows) + len(robust_rows)} rows)")

    steady = _steady_states(flights)
    claims = check_claims(rows, steady)
    meta = {
        "command": command or f"reproduce.run(out={out!r}, quick={quick}, retune={retune})",
        "quick": quick,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": machine_description(),
        "dtype": dtype,
        "seeds": list(seeds),
        "speeds": list(SPEEDS),
        "turbulence": {"intensity_h": TURBULENCE, "intensity_v": TURBULENCE / 2},
        "wind_direction": DIRECTION,
        "wind_direction_note": "pi/2 (+Y, lateral) for every variant but line-headwind (pi)",
        "duration": base_cfg.duration,
        "dt": base_cfg.dt,
        "gains": {k: g.to_dict() for k, g in gain_sets.items()},
        "tuning": {
            "dir": tuning_dir,
            "job": job_file,
            "generations": len(tuned_info["history"]),
            "refine_steps": len(tuned_info["refine"]),
            "summary": tuned_info["summary"],
        },
        "variants": [
            {"name": v.name, "title": v.title, "laws": list(v.laws), "config": _settings(v)}
            for v in chosen
        ],
        "steady_state_error": steady,
        "claims": claims,
        "timings": timings,
        "flight": flight_meta,
    }
    md = table_markdown(rows, meta, chosen) + flight.markdown(
        flight_rows, robust_rows, flight_meta, DAMPED_MU_V
    )
    _atomic_write(os.path.join(out, "table2.md"), md)
    say(f"wrote {os.path.join(out, 'table2.md')}")

    figure_notes = make_figures(out, flights, rows, tuned_info, meta, say)
    meta["figures"] = figure_notes
    meta["outputs"] = ["table2.md", "table2.json", "run.json", *figure_notes]
    meta["wall_seconds"] = say.elapsed()
    _atomic_write(os.path.join(out, "run.json"), json.dumps(meta, indent=1, allow_nan=False) + "\n")
    for c in claims:
        say(f"claim {'REPRODUCED' if c['reproduced'] else 'not reproduced'}: {c['claim']}")
    say(
        f"done: outputs in {out}; total {meta['wall_seconds']:.1f} s on "
        f"{meta['machine']['summary']}"
    )
    return meta


def make_gain_sets(tuned: dict) -> dict:
    """{"paper", "paper-damped", "tuned"} -> Gains of (strongly typed) float64 scalars, so
    that every set shares one compiled evaluation per configuration."""
    import jax.numpy as jnp

    import jaxquad as jq
    from jaxquad._gains import check_gains

    def strong(g):
        return jq.Gains(*(jnp.asarray(v, jnp.float64) for v in g))

    paper = jq.Gains.paper()
    out = {
        "paper": strong(paper),
        "paper-damped": strong(paper._replace(mu_v=DAMPED_MU_V)),
        "tuned": strong(jq.Gains.from_dict(tuned)),
    }
    check_gains(out["tuned"])
    return out


def _settings(var):
    from jaxquad.cli import settings_of

    s = settings_of(var.config(var.laws[0], None))
    s.pop("law")
    return s


def _rows_of(costs, var, gname, law, seeds, cfg, quick, dtype):
    """Table rows of one evaluate batch: the turbulent part, then the turbulence-free."""
    import jax

    from jaxquad._summary import summarize

    n_turb = len(SPEEDS) * len(seeds)
    parts = [
        (TURBULENCE, jax.tree.map(lambda a: a[:n_turb], costs), list(seeds)),
        (0.0, jax.tree.map(lambda a: a[n_turb:], costs), list(seeds[:1])),
    ]
    rows = []
    for turb, c, sd in parts:
        planar = np.asarray(c.ise_planar, np.float64).reshape(len(SPEEDS), len(sd))
        div = np.asarray(c.diverged).reshape(len(SPEEDS), len(sd))
        for i, r in enumerate(summarize(c, law, SPEEDS, len(sd))):
            ok = planar[i][~div[i]]
            rows.append(
                {
                    "variant": var.name,
                    "gains": gname,
                    "law": law,
                    "wind_speed": r["wind_speed"],
                    "turbulence": turb,
                    "ise_mean": r["ise_mean"],
                    "ise_std": r["ise_std"],
                    "n_seeds": r["n_seeds"],
                    "n_diverged": r["n_diverged"],
                    "paper_ise": PAPER_TABLE2[law][r["wind_speed"]],
                    "wind_direction": var.direction,
                    "ise_planar_mean": float(ok.mean()) if ok.size else None,
                    "seeds": sd,
                    "diverged_at_median": None,
                    "diverged_at": None,
                    "quick": quick,
                    "dtype": dtype,
                    "plant": cfg.plant,
                    "wind_coupling": cfg.wind_coupling,
                    "ii_form": cfg.ii_form,
                    "law2_start": cfg.law2_start,
                    "path": cfg.path,
                    "path_params": dict(cfg.path_params),
                    "drag_y": cfg.drag_y,
                    "duration": cfg.duration,
                    "dt": cfg.dt,
                }
            )
    return rows


def _keep_flights(trs, seeds):
    """The flights the figures use, as NumPy: seed ``seeds[0]`` at each mean speed (default
    turbulence) and the turbulence-free flight at each speed; plus all divergence times."""
    n_turb = len(SPEEDS) * len(seeds)
    kept = {}
    for i, w in enumerate(SPEEDS):
        kept[("turb", w)] = _take(trs, i * len(seeds))
        kept[("calm", w)] = _take(trs, n_turb + i)
    return kept


def _add_divergence_times(rows, variant, gname, law, trs, n_turb):
    at = np.asarray(trs.diverged_at, np.float64)
    div = np.asarray(trs.diverged)
    parts = {TURBULENCE: (at[:n_turb], div[:n_turb]), 0.0: (at[n_turb:], div[n_turb:])}
    for r in rows:
        if (r["variant"], r["gains"], r["law"]) != (variant, gname, law):
            continue
        a, d = parts[r["turbulence"]]
        a = a.reshape(len(SPEEDS), -1)[SPEEDS.index(r["wind_speed"])]
        d = d.reshape(len(SPEEDS), -1)[SPEEDS.index(r["wind_speed"])]
        if int(d.sum()) != r["n_diverged"]:  # rollout and evaluate must agree
            raise RuntimeError(
                f"{variant}/{gname}/law {law}/W {r['wind_speed']}: rollout counts {int(d.sum())} "
                f"diverged flights, evaluate {r['n_diverged']}"
            )
        r["diverged_at"] = [_finite_or_none(v) for v in a]
        if d.any():
            r["diverged_at_median"] = float(np.median(a[d]))


def _add_ratios(rows):
    index = {
        (r["variant"], r["gains"], r["law"], r["wind_speed"], r["turbulence"]): r for r in rows
    }
    for r in rows:
        m = r["ise_mean"]
        r["ratio_ours_paper"] = None if m is None else m / r["paper_ise"]
        one = index.get((r["variant"], r["gains"], 1, r["wind_speed"], r["turbulence"]))
        two = index.get((r["variant"], r["gains"], 2, r["wind_speed"], r["turbulence"]))
        ok = one and two and one["ise_mean"] is not None and two["ise_mean"] is not None
        r["ratio_law1_law2"] = one["ise_mean"] / two["ise_mean"] if ok else None
        r["paper_ratio_law1_law2"] = (
            PAPER_TABLE2[1][r["wind_speed"]] / PAPER_TABLE2[2][r["wind_speed"]]
        )


def _steady_states(flights):
    """Steady-state planar error of the turbulence-free flights (default, line-headwind)."""
    out = []
    for (variant, gname, law), kept in sorted(flights.items()):
        if variant not in ("default", "line-headwind"):
            continue
        for w in SPEEDS:
            tr = kept[("calm", w)]
            out.append(
                {
                    "variant": variant,
                    "gains": gname,
                    "law": law,
                    "wind_speed": w,
                    "turbulence": 0.0,
                    "mean_planar_error_last_third": steady_state_error(tr),
                    "diverged_at": _finite_or_none(tr.diverged_at),
                }
            )
    return out


# --------------------------------------------------------------------------- claims


def _row(rows, variant="default", gains="paper", law=1, w=0.0, turb=TURBULENCE):
    for r in rows:
        key = (r["variant"], r["gains"], r["law"], r["wind_speed"], r["turbulence"])
        if key == (variant, gains, law, w, turb):
            return r
    return None


def _fmt(v, digits=3):
    return "diverged" if v is None else f"{v:.{digits}g}"


def _ise_text(r):
    if r is None:
        return "n/a"
    if r["ise_mean"] is None:
        return f"diverged ({r['n_diverged']}/{r['n_seeds']})"
    extra = f", {r['n_diverged']}/{r['n_seeds']} diverged" if r["n_diverged"] else ""
    return f"{r['ise_mean']:.3g}{extra}"


LAW2_CASES = (
    ("default", "paper-damped"),
    ("default", "tuned"),
    ("line-headwind", "paper-damped"),
    ("line-headwind", "tuned"),
)
CASE_TEXT = {
    "default": "on the default helix with lateral wind",
    "line-headwind": "on a straight path with head wind",
    "paper-damped": "the paper's gains with law 2's mu_v raised to a damping ratio of 0.7",
    "tuned": "the tuned gains (one set for both laws)",
}


def check_claims(rows, steady) -> list[dict]:
    """The paper's qualitative claims, each checked on the rows (default model and
    default turbulence unless stated; the criterion is stated in each entry)."""

    def ise(g, law, w, variant="default"):
        r = _row(rows, variant, g, law, w)
        return None if r is None else r["ise_mean"]

    def ss(g, law, w, variant="default"):
        for s in steady:
            if (s["variant"], s["gains"], s["law"], s["wind_speed"]) == (variant, g, law, w):
                return s["mean_planar_error_last_third"]
        return None

    def series(g, law, variant="default"):
        return ", ".join(f"W={w:g}: {_ise_text(_row(rows, variant, g, law, w))}" for w in SPEEDS)

    def ratio(a, b):
        return None if a is None or b is None else a / b

    def flies_all(g, law, variant="default"):
        rs = [_row(rows, variant, g, law, w) for w in SPEEDS]
        return all(r is not None and r["n_diverged"] == 0 for r in rs)

    def growth(v):
        return None if v[0] is None or v[3] is None else v[3] - v[0]

    claims = []

    def add(claim, source, criterion, ok, evidence):
        claims.append(
            {
                "claim": claim,
                "source": source,
                "criterion": criterion,
                "reproduced": bool(ok),
                "evidence": evidence,
            }
        )

    p1 = [ise("paper", 1, w) for w in SPEEDS]
    add(
        "Law 1 with the paper's gains tracks the reference well without wind",
        "Sec. V, Figs. 7-8",
        "law-1 ISE at W = 0 flies and is within a factor 3 of the paper's 0.00439 m^2",
        p1[0] is not None and 1 / 3 <= p1[0] / 0.00439 <= 3,
        f"law 1, paper gains, W = 0: ISE {_fmt(p1[0])} m^2 (paper 0.00439); steady-state "
        f"planar error {_fmt(ss('paper', 1, 0.0))} m",
    )
    mono = all(v is not None for v in p1) and all(a < b for a, b in zip(p1, p1[1:], strict=False))
    ss0, ss10 = ss("paper", 1, 0.0), ss("paper", 1, 10.0)
    add(
        "Law 1's deviation grows with the wind speed and leaves a clear steady-state error",
        "Sec. V, Fig. 9, Table II",
        "law-1 ISE (paper gains) increases strictly with W, and the turbulence-free "
        "steady-state planar error at 10 m/s exceeds 5x the one at 0 m/s",
        mono and ss0 is not None and ss10 is not None and ss10 > 5 * ss0,
        f"law 1, paper gains: {series('paper', 1)}; ISE(10)/ISE(0) = "
        f"{_fmt(ratio(p1[3], p1[0]))} (paper 9.97); steady-state planar error "
        f"{_fmt(ss0)} m at 0 m/s, {_fmt(ss10)} m at 10 m/s",
    )
    r10 = _row(rows, gains="paper", law=2, w=10.0) or {}
    add(
        "Law 2 with the same (paper's) gains flies and reduces the error in wind",
        "Sec. V, Figs. 10-11 ('the same controller and guidance law parameters are used')",
        "law 2 with the paper's gains flies every seed at every W, with a lower ISE than "
        "law 1 at 10 m/s",
        flies_all("paper", 2) and ise("paper", 2, 10.0) < p1[3],
        f"law 2, paper gains: {series('paper', 2)}; median divergence time at 10 m/s "
        f"{_fmt(r10.get('diverged_at_median'))} s",
    )
    cases = [(v, g) for v, g in LAW2_CASES if _row(rows, v, g, 2, 0.0) is not None]
    for v, g in cases:
        a = [ise(g, 1, w, v) for w in SPEEDS]
        b = [ise(g, 2, w, v) for w in SPEEDS]
        ok = flies_all(g, 1, v) and flies_all(g, 2, v) and all(b[i] < a[i] for i in (2, 3))
        add(
            f"Law 2 (integral action) beats law 1 in wind, {CASE_TEXT[v]}, with {CASE_TEXT[g]}",
            "Sec. V, Figs. 10-11, Table II, Conclusion",
            "every flight flies and law-2 ISE < law-1 ISE at W = 5 and 10 m/s",
            ok,
            f"variant {v}, {g} gains: law 1: {series(g, 1, v)}; law 2: {series(g, 2, v)}; "
            f"law 1 / law 2 at 10 m/s {_fmt(ratio(a[3], b[3]))} (paper 4.63)",
        )
    for v, g in cases:
        a = [ise(g, 1, w, v) for w in SPEEDS]
        b = [ise(g, 2, w, v) for w in SPEEDS]
        g1, g2 = growth(a), growth(b)
        add(
            f"Law 2 removes most of the wind's effect on the error, {CASE_TEXT[v]}, with "
            f"{CASE_TEXT[g]}",
            "Table II (ISE growth from 0 to 10 m/s: law 1 +0.0394, law 2 +0.00506 m^2)",
            "law 2's ISE growth from W = 0 to 10 m/s is below half of law 1's",
            g1 is not None and g2 is not None and g2 < 0.5 * g1,
            f"variant {v}, {g} gains: ISE growth law 1 {_fmt(g1)}, law 2 {_fmt(g2)} m^2",
        )
    flown = {(s["variant"], s["gains"]) for s in steady}
    for v, g in cases:
        if (v, g) not in flown:  # no time series for this variant
            continue
        s1, s2 = ss(g, 1, 10.0, v), ss(g, 2, 10.0, v)
        add(
            f"Law 2's integral action cancels the steady-state error, {CASE_TEXT[v]}, with "
            f"{CASE_TEXT[g]}",
            "Sec. III-B ('cancel the steady-state errors'), Figs. 10-11",
            "turbulence-free flight at 10 m/s: law 2's mean planar error over the last third "
            "is below 0.2x law 1's",
            s1 is not None and s2 is not None and s2 < 0.2 * s1,
            f"variant {v}, {g} gains, W = 10 m/s without gusts: law 1 {_fmt(s1)} m, law 2 "
            f"{_fmt(s2)} m",
        )
    t1 = [ise("tuned", 1, w) for w in SPEEDS]
    t2 = [ise("tuned", 2, w) for w in SPEEDS]
    r0 = ratio(t1[0], t2[0])
    add(
        "Without wind law 1 performs about as well as law 2",
        "Sec. V ('the first law leads to quite similar performance in the ideal case')",
        "with the tuned gains, law 1 / law 2 ISE at W = 0 lies in [0.8, 1.25] (paper 0.998)",
        r0 is not None and 0.8 <= r0 <= 1.25,
        f"tuned gains, W = 0: law 1 {_fmt(t1[0])}, law 2 {_fmt(t2[0])} m^2, ratio {_fmt(r0)}; "
        f"paper-damped gains: ratio "
        f"{_fmt(ratio(ise('paper-damped', 1, 0.0), ise('paper-damped', 2, 0.0)))}",
    )

    def within_factor_2(values, law):
        return all(
            v is not None and 0.5 <= v / PAPER_TABLE2[law][w] <= 2
            for v, w in zip(values, SPEEDS, strict=True)
        )

    add(
        "Table II's law-1 numbers",
        "Table II",
        "law-1 ISE with the paper's gains within a factor 2 of the paper at every W",
        within_factor_2(p1, 1),
        "ours / paper: "
        + ", ".join(
            f"W={w:g}: {_fmt(ratio(v, PAPER_TABLE2[1][w]))}"
            for v, w in zip(p1, SPEEDS, strict=True)
        ),
    )
    p2 = [ise("paper", 2, w) for w in SPEEDS]
    add(
        "Table II's law-2 numbers",
        "Table II",
        "law-2 ISE with the paper's gains within a factor 2 of the paper at every W",
        within_factor_2(p2, 2),
        f"law 2, paper gains: {series('paper', 2)}; ours / paper with the paper-damped gains: "
        + ", ".join(
            f"W={w:g}: {_fmt(ratio(ise('paper-damped', 2, w), PAPER_TABLE2[2][w]))}" for w in SPEEDS
        )
        + "; with the tuned gains: "
        + ", ".join(
            f"W={w:g}: {_fmt(ratio(v, PAPER_TABLE2[2][w]))}"
            for v, w in zip(t2, SPEEDS, strict=True)
        ),
    )
    if _row(rows, "ii-paper-form", "paper", 1, 0.0) is not None:
        q = ise("paper", 1, 0.0, "ii-paper-form")
        add(
            "The I&I flight controller as printed (eq. 40) tracks well",
            "Sec. IV-C eq. 40, Sec. VI ('globally exhibits good performance')",
            "law 1, paper's gains, printed eq. 40 (variant ii-paper-form): ISE at W = 0 within "
            "a factor 3 of the paper's 0.00439 m^2",
            q is not None and 1 / 3 <= q / 0.00439 <= 3,
            f"printed eq. 40: {series('paper', 1, 'ii-paper-form')}; derived form (default): "
            f"{series('paper', 1)}",
        )
    return claims


# --------------------------------------------------------------------------- Table II markdown


def _cell(r):
    if r is None:
        return "-"
    if r["ise_mean"] is None:
        t = f" (median t = {r['diverged_at_median']:.2f} s)" if r["diverged_at_median"] else ""
        return f"**diverged {r['n_diverged']}/{r['n_seeds']}**{t}"
    s = f"{r['ise_mean']:.4g}"
    if r["n_seeds"] > 1:
        s += f" ± {r['ise_std']:.2g}"
    if r["n_diverged"]:
        t = f", median t = {r['diverged_at_median']:.2f} s" if r["diverged_at_median"] else ""
        s += f" **[{r['n_diverged']}/{r['n_seeds']} diverged{t}]**"
    return s


def _ratio(a, b):
    if a is None or b is None or a["ise_mean"] is None or b["ise_mean"] is None:
        return "-"
    return f"{a['ise_mean'] / b['ise_mean']:.3g}"


def _paper_ratio(r, law, w):
    if r is None or r["ise_mean"] is None:
        return "-"
    return f"{r['ise_mean'] / PAPER_TABLE2[law][w]:.3g}"


def table_markdown(rows, meta, variants) -> str:
    quick = meta["quick"]
    n = len(meta["seeds"])
    g = meta["gains"]
    tuned_txt = ", ".join(f"{k} = {v:.4g}" for k, v in g["tuned"].items())
    lines = []
    if quick:
        lines += [
            f"> **QUICK SMOKE RUN** (`--quick`): {n} gust seeds, {meta['duration']:g} s flights, "
            "the issue's variants only. These numbers only check the pipeline; they are not "
            "the reproduction.",
            "",
        ]
    lines += [
        "# Table II: integral square tracking error (ISE, m^2)",
        "",
        f"Generated by `{meta['command']}` ({meta['date']}, {meta['machine']['summary']}, "
        f"{meta['dtype']}). ISE = (1/T) integral ||p - p_ref||^2 dt (paper eq. 42, 3-D position "
        f"error), helix reference, T = {meta['duration']:g} s, RK4 dt = {meta['dt'] * 1e3:g} ms.",
        "",
        f"Wind: mean speed W along +Y (lateral to the path's initial direction) plus "
        "Ornstein-Uhlenbeck (first-order Dryden) gusts, "
        f"I_h = {TURBULENCE}, I_v = {TURBULENCE / 2}; "
        f"cells are mean ± std over gust seeds {meta['seeds'][0]}-{meta['seeds'][-1]} "
        f"({n} seeds) of the flights that flew. A diverged flight (state non-finite, "
        "||p - p_ref|| > 50 m or |roll|, |pitch| > 1.4 rad) is **counted, never averaged**: "
        "'diverged k/n' with the median time of divergence where it was measured. "
        "Turbulence-free = the deterministic mean wind (one flight per speed).",
        "",
        f"Gains: **paper** = {PAPER_GAINS_TEXT}; **paper-damped** = the same with law 2's "
        f"mu_v = {DAMPED_MU_V:.4g} (damping ratio {DAMPING_RATIO} of s^2 + mu_v s + alpha_v "
        "instead of the paper's 0.11; law 1 does not use mu_v, so its column repeats (a)); "
        f"**tuned** = {tuned_txt} (one set for both laws, from `tuning/paper.toml`, "
        f"{meta['tuning']['dir']}/best_gains.json).",
        "",
        "Ratios: 'law 1 / law 2' compares our two laws; 'ours / paper' divides our mean by "
        "the paper's Table II value for the same law and W.",
        "",
    ]
    for var in variants:
        lines += [f"## {var.name}: {var.title}", ""]
        for gname, label in GAIN_LABELS.items():
            lines += [
                f"### {label}, default turbulence",
                "",
                "| W [m/s] | law 1 (ours) | law 2 (ours) | law 1 / law 2 | paper law 1 | "
                "paper law 2 | paper law 1 / law 2 | ours / paper, law 1 | ours / paper, law 2 |",
                "|---:|---|---|---:|---:|---:|---:|---:|---:|",
            ]
            for w in SPEEDS:
                r1 = _row(rows, var.name, gname, 1, w)
                r2 = _row(rows, var.name, gname, 2, w)
                if r1 is None and var.name != "default":
                    r1_text = "(= default)"
                else:
                    r1_text = _cell(r1)
                lines.append(
                    f"| {w:g} | {r1_text} | {_cell(r2)} | {_ratio(r1, r2)} | "
                    f"{PAPER_TABLE2[1][w]:.5f} | {PAPER_TABLE2[2][w]:.5f} | "
                    f"{PAPER_TABLE2[1][w] / PAPER_TABLE2[2][w]:.3g} | {_paper_ratio(r1, 1, w)} | "
                    f"{_paper_ratio(r2, 2, w)} |"
                )
            lines.append("")
        lines += [
            "### turbulence-free (deterministic mean wind)",
            "",
            "| W [m/s] | paper gains, law 1 | paper gains, law 2 | paper-damped, law 2 | "
            "tuned, law 1 | tuned, law 2 | tuned law 1 / law 2 | paper law 1 | paper law 2 |",
            "|---:|---|---|---|---|---|---:|---:|---:|",
        ]
        for w in SPEEDS:
            keys = (("paper", 1), ("paper", 2), ("paper-damped", 2), ("tuned", 1), ("tuned", 2))
            rs = [_row(rows, var.name, gn, law, w, 0.0) for gn, law in keys]
            cells = ["(= default)" if r is None else _cell(r) for r in rs]
            lines.append(
                f"| {w:g} | " + " | ".join(cells) + f" | {_ratio(rs[3], rs[4])} | "
                f"{PAPER_TABLE2[1][w]:.5f} | {PAPER_TABLE2[2][w]:.5f} |"
            )
        lines.append("")
    lines += ["## The paper's qualitative claims", ""]
    for c in meta["claims"]:
        mark = "reproduced" if c["reproduced"] else "**not reproduced**"
        lines.append(
            f"- {mark}: {c['claim']} ({c['source']}). Criterion: {c['criterion']}. {c['evidence']}."
        )
    lines += [
        "",
        "Steady-state planar error = mean ||p_xy - p_ref_xy|| over the last third of the "
        "turbulence-free flight (run.json: steady_state_error).",
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- figures


def _caption(fig, text):
    fig.text(0.01, -0.01, text, ha="left", va="top", fontsize=8, wrap=True)


def _errors_fig(flights, title, caption, path):
    from jaxquad import plots

    plt = plots._plt()
    fig, axes = plt.subplots(4, 1, figsize=(9, 8.5), sharex=True)
    plots.errors(list(axes), flights)
    fig.suptitle(title)
    _caption(fig, caption)
    plots.save(fig, path)


def _paths_fig(flights, title, caption, path):
    from jaxquad import plots

    plt = plots._plt()
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    plots.paths_3d(ax, flights)
    ax.set_title(title)
    _caption(fig, caption)
    plots.save(fig, path)


def make_figures(out, flights, rows, tuned_info, meta, say) -> dict:
    """Every PNG; returns {file: caption}."""
    from jaxquad import plots

    plots._plt()
    tag = " [QUICK smoke run]" if meta["quick"] else ""
    seed = meta["seeds"][0]
    notes = {}
    d1p = flights[("default", "paper", 1)]
    d2p = flights[("default", "paper", 2)]
    base = (
        f"Default model, helix R = 2 m, {meta['duration']:g} s. Errors are p - p_ref and "
        "wrap(psi - chi_ref)."
    )
    common = f"{base} Wind along +Y with gusts (I_h = {TURBULENCE}, gust seed {seed})."

    def ise_of(tr):
        return "diverged" if bool(tr.diverged) else f"ISE {float(tr.ise):.4g} m^2"

    def save_note(name, caption):
        notes[name] = caption
        say(f"wrote {os.path.join(out, name)}")

    tr = d1p[("turb", 0.0)]
    cap = f"Law 1 (eq. 8), paper's gains, no wind: {ise_of(tr)}. {base}"
    _errors_fig([("law 1, paper gains", tr)], f"Fig. 7: tracking errors without wind, law 1{tag}",
                cap, os.path.join(out, FIGURES[0]))  # fmt: skip
    save_note(FIGURES[0], cap)
    _paths_fig([("flown, law 1, paper gains", tr)], f"Fig. 8: 3-D trajectory without wind{tag}",
               cap, os.path.join(out, FIGURES[1]))  # fmt: skip
    save_note(FIGURES[1], cap)

    fl = [(f"W = {w:g} m/s, {ise_of(d1p[('turb', w)])}", d1p[("turb", w)]) for w in SPEEDS[1:]]
    cap = f"Law 1, paper's gains, lateral wind of mean 1, 5 and 10 m/s. {common}"
    _paths_fig(fl, f"Fig. 9: 3-D trajectories in wind, law 1{tag}", cap,
               os.path.join(out, FIGURES[2]))  # fmt: skip
    save_note(FIGURES[2], cap)

    w = 10.0
    p2 = d2p[("turb", w)]
    med = _row(rows, gains="paper", law=2, w=w)["diverged_at_median"]
    div_txt = (
        f"Law 2 with the paper's gains diverges (t = {float(p2.diverged_at):.2f} s on this "
        f"flight, median over seeds {_fmt(med)} s; its designed error dynamics have damping "
        "ratio 0.11), so law 2 is shown with the paper's gains but mu_v raised to "
        f"{DAMPED_MU_V:.3g} (damping ratio {DAMPING_RATIO}) and with the tuned gains (one set "
        "for both laws, law 1 shown with it too)."
        if bool(p2.diverged)
        else "Law 2 with the paper's gains flies here."
    )
    fl = [(f"law 1, paper gains, {ise_of(d1p[('turb', w)])}", d1p[("turb", w)])]
    if not bool(p2.diverged):
        fl.append((f"law 2, paper gains, {ise_of(p2)}", p2))
    for label, key in (
        ("law 2, paper gains + damping", ("default", "paper-damped", 2)),
        ("law 1, tuned gains", ("default", "tuned", 1)),
        ("law 2, tuned gains", ("default", "tuned", 2)),
    ):
        tr = flights[key][("turb", w)]
        fl.append((f"{label}, {ise_of(tr)}", _trim(tr)))
    cap = f"Wind of mean 10 m/s. {div_txt} {common}"
    _errors_fig(fl, f"Fig. 10: tracking errors, law 1 vs law 2, wind 10 m/s{tag}", cap,
                os.path.join(out, FIGURES[3]))  # fmt: skip
    save_note(FIGURES[3], cap)
    _paths_fig(fl, f"Fig. 11: 3-D trajectories, law 1 vs law 2, wind 10 m/s{tag}", cap,
               os.path.join(out, FIGURES[4]))  # fmt: skip
    save_note(FIGURES[4], cap)

    cap = _convergence_figure(tuned_info, os.path.join(out, FIGURES[5]), tag)
    save_note(FIGURES[5], cap)
    cap = _ise_figure(rows, meta, os.path.join(out, FIGURES[6]), tag)
    save_note(FIGURES[6], cap)
    if ("rigid-body", "paper", 1) in flights:
        cap = _rigid_figure(flights, rows, meta, os.path.join(out, FIGURES[7]), tag)
        save_note(FIGURES[7], cap)
    if ("line-headwind", "paper", 1) in flights:
        cap = _headwind_figure(flights, meta, os.path.join(out, FIGURES[8]), tag)
        save_note(FIGURES[8], cap)
    return notes


def _convergence_figure(info, path, tag):
    from jaxquad import plots

    plt = plots._plt()
    h = info["history"]
    fig, ax = plt.subplots(figsize=(8, 5))
    gens = [r["generation"] for r in h]
    ax.plot(gens, [r["best"] for r in h], "o-", ms=3, label="GA: best of generation")
    ax.plot(gens, [r["median"] for r in h], "s--", ms=3, label="GA: median of generation")
    ax.plot(gens, [r["best_so_far"] for r in h], "k-", label="GA: best so far")
    if info["refine"]:
        steps = [len(gens) + r["step"] + 1 for r in info["refine"]]
        ax.plot(steps, [r["objective"] for r in info["refine"]], "r.-", label="refinement (Adam)")
    s = info["summary"] or {}
    if s.get("objective_paper") is not None:
        ax.axhline(s["objective_paper"], color="gray", ls=":", label="paper's gains")
    ax.set_yscale("log")
    ax.set_xlabel("GA generation, then gradient-refinement step")
    ax.set_ylabel("J = mean ISE over training winds [m^2]")
    ax.set_title(f"GA convergence, tuning job 'paper' (one gain set, both laws){tag}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    kept = f" Kept: {s['kept']} (J = {s['objective_final']:.4g} m^2)." if "kept" in s else ""
    if s.get("objective_paper") is not None:
        kept += (
            f" The paper's gains score J = {s['objective_paper']:.4g} m^2 because law 2 diverges "
            "with them (penalty)."
        )
    cap = (
        f"J averages the ISE of laws 1 and 2 over mean speeds 0, 1, 5, 10 m/s x training gust "
        f"seeds; a diverged flight costs the penalty 1e3 m^2 (median curve jumps).{kept} "
        f"Data: {info['dir']}/history.csv, refine.csv."
    )
    _caption(fig, cap)
    plots.save(fig, path)
    return cap


def _ise_figure(rows, meta, path, tag):
    from jaxquad import plots

    plt = plots._plt()
    panels = [("default", "default helix, lateral wind")]
    if _row(rows, "line-headwind", "paper", 1, 0.0) is not None:
        panels.append(("line-headwind", "straight path, head wind"))
    fig, axes = plt.subplots(1, len(panels), figsize=(7.5 * len(panels), 5.5), squeeze=False)
    ws = np.asarray(SPEEDS)
    styles = {
        ("paper", 1): "C0o-",
        ("paper", 2): "C1s-",
        ("paper-damped", 2): "C4s-",
        ("tuned", 1): "C2o-",
        ("tuned", 2): "C3s-",
    }
    notes = []
    for ax, (variant, label) in zip(axes[0], panels, strict=True):
        for law, mk in ((1, "o"), (2, "s")):
            ys = [PAPER_TABLE2[law][w] for w in SPEEDS]
            ax.plot(ws, ys, f"k{mk}--", label=f"paper's Table II, law {law}")
        for (g, law), st in styles.items():
            rs = [_row(rows, variant, g, law, w) for w in SPEEDS]
            ok = [r is not None and r["ise_mean"] is not None for r in rs]
            if any(ok):
                y = np.asarray([r["ise_mean"] for r, k in zip(rs, ok, strict=True) if k])
                e = np.asarray([r["ise_std"] for r, k in zip(rs, ok, strict=True) if k])
                low = np.minimum(e, 0.9 * y)  # a log axis: clip the bar at 10% of the mean
                ax.errorbar(
                    ws[ok], y, yerr=[low, e], fmt=st, capsize=3, label=f"ours, law {law}, {g} gains"
                )
            bad = [f"{w:g}" for w, k in zip(SPEEDS, ok, strict=True) if not k]
            if bad:
                notes.append(
                    f"{variant}: law {law}, {g} gains diverged at W = {', '.join(bad)} m/s "
                    "(not drawn)"
                )
        ax.set_yscale("log")
        ax.set_xlabel("mean wind speed W [m/s]")
        ax.set_ylabel("ISE [m^2]")
        ax.set_title(f"{variant}: {label}")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle(f"ISE vs wind speed: the paper's Table II and ours{tag}")
    cap = (
        f"Ours: mean ± std over {len(meta['seeds'])} gust seeds of the flights that flew "
        f"(I_h = {TURBULENCE}; lower bars clipped at 10% of the mean on the log axis). The "
        "paper's trajectory and wind are unknown; its values are "
        "drawn on both panels for the pattern. " + ("; ".join(notes) + "." if notes else "")
    )
    _caption(fig, cap)
    plots.save(fig, path)
    return cap


def _headwind_figure(flights, meta, path, tag):
    """Law 1 vs law 2 on the straight path with a 10 m/s head wind, without gusts."""
    w = 10.0
    fl = []
    for label, key in (
        ("law 1, paper gains", ("line-headwind", "paper", 1)),
        ("law 2, paper gains + damping", ("line-headwind", "paper-damped", 2)),
        ("law 1, tuned gains", ("line-headwind", "tuned", 1)),
        ("law 2, tuned gains", ("line-headwind", "tuned", 2)),
    ):
        tr = flights[key][("calm", w)]
        ise = "diverged" if bool(tr.diverged) else f"ISE {float(tr.ise):.3g} m^2"
        fl.append((f"{label}, {ise}", _trim(tr)))
    cap = (
        "Straight path along +X at 1 m/s, head wind of 10 m/s (beta_w = pi) without gusts: a "
        "constant disturbance along the heading. Law 1 keeps a constant along-track lag; law "
        "2's integral of the error cancels it. Law 2 with the paper's own mu_v = 0.5 flies "
        "here but oscillates (see table2.md, variant line-headwind)."
    )
    _errors_fig(fl, f"Straight path, head wind 10 m/s: law 1 vs law 2{tag}", cap, path)
    return cap


def _rigid_figure(flights, rows, meta, path, tag):
    from jaxquad import plots

    plt = plots._plt()
    fig = plt.figure(figsize=(13, 5.5))
    ax = fig.add_subplot(1, 2, 1)
    for law, ls in ((1, "-"), (2, "--")):
        kept = flights.get(("rigid-body", "paper", law))
        if kept is None:
            continue
        for i, w in enumerate(SPEEDS):
            tr = _trim(kept[("turb", w)])
            err = np.linalg.norm(np.asarray(tr.error), axis=1)
            ax.plot(tr.t, err, ls, color=f"C{i}", lw=1.1, label=f"law {law}, W = {w:g} m/s")
            if bool(tr.diverged):
                ax.plot(tr.t[-1], err[-1], "x", color=f"C{i}", ms=8)
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position error ||p - p_ref|| [m]")
    ax.set_title("rigid-body plant, default helix, paper's gains: x = divergence")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    gentle = flights.get(("rigid-body-gentle", "paper", 1))
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    if gentle is not None:
        tr = gentle[("turb", 0.0)]
        lbl = "diverged" if bool(tr.diverged) else f"ISE {float(tr.ise):.3g} m^2"
        plots.paths_3d(ax3, [(f"flown, law 1, paper gains, no wind ({lbl})", _trim(tr))])
        ax3.set_title("rigid-body plant, gentle helix R = 10 m, w = 0.1 rad/s")
    fig.suptitle(f"Rigid-body plant (eqs. 20-21, roll held at zero){tag}")
    med = {
        law: _row(rows, "rigid-body", "paper", law, 0.0)
        for law in (1, 2)
        if _row(rows, "rigid-body", "paper", law, 0.0)
    }
    txt = "; ".join(f"law {law} at W = 0: {_cell(r).replace('**', '')}" for law, r in med.items())
    cap = (
        "With roll held at zero nothing removes side-slip, so every turn of the default helix "
        f"builds lateral velocity and the loop diverges ({txt}). Gust seed {meta['seeds'][0]}. "
        "Right: the gentle helix, which law 1 flies without wind. See table2.md for every gain "
        "set, law and wind speed."
    )
    _caption(fig, cap)
    plots.save(fig, path)
    return cap


# --------------------------------------------------------------------------- CLI
