"""The tuning study (docs/tuning.md): the GA and CMA-ES compared at equal budget on the
bundled jobs, and variants of a job (budgets, objectives, refinement) against each other.

    python -m benchmarks search [--jobs smoke,law1,law2,paper,flight] [--seeds 0-2]
        [--seeds-for paper=0-1 --seeds-for flight=0-2] [--methods ga,cmaes]
        [--arm NAME:KEY=VALUE;... ...] [--runs runs/search_compare]
        [--out results/tuning/search_compare] [--table-only] [--keep]

Each (job, method, search seed) is one run of the job as the job file states it, with only
its ``[search] method`` and ``seed`` replaced (``jaxquad tune JOB --search M --search-seed
S --out RUNS/JOB/M-seedS``): the same population x generations, training batch (the
plants keep the job's seed), refinement and held-out table. After each run its tuned
gains go through :func:`jaxquad.robustness.assess` on the job's scenario preset over the
job's held-out winds (what ``jaxquad robustness --gains RUN/best_gains.json --scenario
SCENARIO --law LAWS --wind-speeds SPEEDS --seeds HELDOUT --turbulence I_h`` prints), in
the job's dtype, written to ``RUN/robustness.json``.

Runs are resumable: a run whose folder holds a finished job is read, not run again, and
one cut short resumes from its checkpoint; with ``--keep``, a run whose folder is gone
(the folders are git-ignored) keeps its record in ``OUT/compare.json`` and is not run
again. After every run the comparison is rewritten:
``OUT/compare.json`` (one record per run, and per job and method the aggregates) and
``OUT/compare.md`` (the tables). Between two methods, and between each arm and the
baseline, on the seeds both finished, the rule is :func:`jaxquad.tuning.decide` (its
docstring has the rules and their order): held-out flights lost, then the flights of the
four mass/drag corners lost (the robustness check's), then the held-out ISE paired per
flight (a tie within 1 %), then the smallest delay margin; else neither, and the job keeps
the GA (an arm, the baseline). ``--table-only --keep`` re-decides from the records of
``OUT/compare.json`` alone, flying nothing.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import NamedTuple

import numpy as np

from jaxquad.io import Parser, UsageError, atomic_write, parse_seeds, read_json, write_json

DEFAULT_JOBS = ("smoke", "law1", "law2", "paper", "flight")
DEFAULT_SEEDS = (0, 1, 2)
DEFAULT_SEEDS_FOR = {"paper": (0, 1), "flight": (0, 1, 2)}  # 5-42 and 6-14 min a run
METHODS = ("ga", "cmaes")
DEFAULT_RUNS = os.path.join("runs", "search_compare")
DEFAULT_OUT = os.path.join("results", "tuning", "search_compare")


def run_folder(runs, job_name, method, seed) -> str:
    return os.path.join(runs, job_name, f"{method}-seed{seed}")


class Arm(NamedTuple):
    """A variant of a job for a study: ``base`` (a bundled job or file) with dotted-key
    ``overrides``, run as the job ``<base name>-<name>``."""

    name: str
    base: str
    overrides: tuple  # ((dotted key, value), ...)


def parse_arm(text: str, base: str) -> Arm:
    """'NAME:key=value;key=value' (values as TOML would read them: numbers, quoted
    strings, lists) -> an :class:`Arm` of ``base``."""
    import tomllib

    name, sep, body = text.partition(":")
    if not sep or not name.strip():
        raise UsageError(f"search: --arm: expected NAME:key=value;key=value, got {text!r}")
    pairs = []
    for item in filter(None, (i.strip() for i in body.split(";"))):
        key, eq, value = item.partition("=")
        if not eq:
            raise UsageError(f"search: --arm {name}: expected key=value, got {item!r}")
        try:
            pairs.append((key.strip(), tomllib.loads(f"v = {value.strip()}")["v"]))
        except tomllib.TOMLDecodeError:
            why = f"{value.strip()!r} is not a TOML value"
            raise UsageError(f"search: --arm {name}: {why}") from None
    return Arm(name.strip(), base, tuple(pairs))


def _job(spec, method, seed):
    """The job (bundled name, file, or :class:`Arm`) with its search method and seed
    replaced."""
    from jaxquad import tuning

    if isinstance(spec, Arm):
        base = tuning.find_job(spec.base).name
        job = tuning.with_overrides(spec.base, f"{base}-{spec.name}", dict(spec.overrides))
    else:
        job = tuning.find_job(spec)
    return tuning.with_search(job, method, seed)


def _finished(out, job) -> bool:
    from jaxquad import tuning

    return tuning.is_finished(job, out)


def robustness_of(job, gains: dict) -> list:
    """:func:`jaxquad.robustness.assess` of ``gains`` ({field: value}) for the job's laws on
    its scenario preset over its held-out winds, in the job's dtype."""
    import jaxquad as jq
    from jaxquad import robustness

    with job.precision():
        # the job's own loop (its [config] options) at the scenario's delay, not the
        # training delay; the margin walk flies its own grid of delays
        delay = (jq.Config.flight() if job.scenario == "flight" else jq.Config()).delay
        config = job.config.replace(delay=delay, penalty=jq.Config().penalty)
        g = jq.Gains.from_dict(gains)
        winds = jq.wind_batch(job.mean_speeds, job.heldout_seeds, job.direction, job.turbulence)
        return robustness.assess(g, config, winds, job.laws)


def robustness_command(job, out) -> str:
    """The ``jaxquad robustness`` command line that prints :func:`robustness_of`."""
    law = "both" if len(job.laws) == 2 else str(job.laws[0])
    speeds = ",".join(f"{s:g}" for s in job.mean_speeds)
    seeds = ",".join(str(s) for s in job.heldout_seeds)
    return (
        f"jaxquad robustness --gains {os.path.join(out, 'best_gains.json')} --scenario "
        f"{job.scenario} --law {law} --wind-speeds {speeds} --seeds {seeds} --turbulence "
        f"{job.turbulence:g} --json"
    )


def one_run(job_name, method, seed, runs, log=None) -> dict:
    """Run (or read) one (job, method, seed) and its robustness; its record."""
    from jaxquad import tuning

    job = _job(job_name, method, seed)
    out = run_folder(runs, job.name, method, seed)
    if not _finished(out, job):
        resume = os.path.exists(os.path.join(out, "checkpoint.npz"))
        tuning.run_job(job, out, resume=resume, log=log)
    rob_file = os.path.join(out, "robustness.json")
    gains = read_json(os.path.join(out, "best_gains.json"), "tuned gains")
    if not os.path.exists(rob_file):
        t0 = time.perf_counter()
        report = robustness_of(job, gains)
        write_json(rob_file, {"command": robustness_command(job, out), "laws": report,
                              "seconds": time.perf_counter() - t0})  # fmt: skip
    return record(job, out)


def record(job, out) -> dict:
    """One run's record from its folder: objectives, held-out flights (each flight's ISE
    on the job's plant at every held-out delay), robustness, time."""
    from jaxquad import tuning

    summary = read_json(os.path.join(out, "summary.json"), "tuning summary")
    heldout = read_json(os.path.join(out, "heldout.json"), "held-out table")
    held = tuning.heldout_flights(heldout)
    rob = read_json(os.path.join(out, "robustness.json"), "robustness")
    timings = read_json(os.path.join(out, "timings.json"), "timings")
    return {
        "job": job.name,
        "method": job.search,
        "seed": job.search_key,
        "folder": out,
        "population": job.ga.pop_size,
        "generations": job.generations,
        "objective_search": tuning.search_objective(summary),
        "objective_final": summary["objective_final"],
        "kept": tuning.kept_name(summary),
        "heldout": {
            "lost": sum(v is None for f in held.values() for v in f),
            "flights": sum(len(f) for f in held.values()),
        },
        "flights": held,
        "delay_margin": {str(e["law"]): e["delay_margin"] for e in rob["laws"]},
        "corners_diverged": sum(c["n_diverged"] for e in rob["laws"] for c in e["corners"]),
        "nominal_diverged": sum(e["nominal"]["n_diverged"] for e in rob["laws"]),
        "robustness_command": rob["command"],
        "seconds": float(timings["seconds_this_run"]),
        "gains": read_json(os.path.join(out, "best_gains.json"), "tuned gains"),
    }


def _margin(v) -> float:
    return -math.inf if v is None else v


def evidence(rec):
    """A run's record as :class:`jaxquad.tuning.RunEvidence`: its held-out flights, its
    smallest delay margin over its laws (None where a law has none), its corner flights
    lost."""
    from jaxquad import tuning

    margins = list(rec["delay_margin"].values())
    margin = None if any(m is None for m in margins) else min(margins, default=None)
    return tuning.RunEvidence(rec["flights"], margin, rec["corners_diverged"])


def decide(runs_a, runs_b) -> dict:
    """:func:`jaxquad.tuning.decide` between two lists of run records."""
    from jaxquad import tuning

    return tuning.decide([evidence(r) for r in runs_a], [evidence(r) for r in runs_b])


def aggregate(records) -> dict:
    """Per job and method: means over the seeds that every method of the job finished
    (paired seeds), totals of diverged flights, the smallest delay margin; and per job
    :func:`decide` between the two methods."""
    out = {}
    for job in dict.fromkeys(r["job"] for r in records):
        mine = [r for r in records if r["job"] == job]
        methods = [m for m in METHODS if any(r["method"] == m for r in mine)]
        paired = sorted(
            set.intersection(*({r["seed"] for r in mine if r["method"] == m} for m in methods))
        )
        per, runs = {}, {}
        for method in methods:
            rs = [next(r for r in mine if r["method"] == method and r["seed"] == s)
                  for s in paired]  # fmt: skip
            if not rs:
                continue
            runs[method] = rs
            margins = [_margin(m) for r in rs for m in r["delay_margin"].values()]
            per[method] = {
                "seeds": paired,
                "objective_search_mean": float(np.mean([r["objective_search"] for r in rs])),
                "objective_final_mean": float(np.mean([r["objective_final"] for r in rs])),
                "heldout_diverged": sum(r["heldout"]["lost"] for r in rs),
                "heldout_flights": sum(r["heldout"]["flights"] for r in rs),
                "delay_margin_min": None if min(margins) == -math.inf else min(margins),
                "corners_diverged": sum(r["corners_diverged"] for r in rs),
                "seconds_mean": float(np.mean([r["seconds"] for r in rs])),
            }
        verdict = None
        if set(runs) == set(METHODS):
            a, b = (runs[m] for m in METHODS)
            d = decide(a, b)
            winner = {"a": METHODS[0], "b": METHODS[1]}.get(d["winner"])
            verdict = {**d, "winner": winner}
        out[job] = {"methods": per, "decision": verdict}
    return out


def _runs_of(records, job, method) -> dict:
    return {r["seed"]: r for r in records if r["job"] == job and r["method"] == method}


def arm_decisions(records, baseline: str) -> dict:
    """{job: {method: :func:`decide` of the job's runs (a) against the baseline job's (b)
    with the same method, on the seeds both finished}} for every job but ``baseline``."""
    out = {}
    for job in dict.fromkeys(r["job"] for r in records):
        if job == baseline:
            continue
        for method in METHODS:
            mine, base = _runs_of(records, job, method), _runs_of(records, baseline, method)
            seeds = sorted(set(mine) & set(base))
            if not seeds:
                continue
            a, b = [mine[s] for s in seeds], [base[s] for s in seeds]
            d = decide(a, b)
            out.setdefault(job, {})[method] = {"seeds": seeds, **d}
    return out


def _num(v, fmt=".4g") -> str:
    return "-" if v is None else format(v, fmt)


def _ms(v) -> str:
    return "none" if v is None else f"{v * 1e3:g}"


def _corners(d) -> str:
    return f"{d['corners_lost'][0]} / {d['corners_lost'][1]}"


def _decision_text(d) -> str:
    if d is None:
        return "not decided (a method not run on the same seeds)"
    gm = "-" if d["geomean"] is None else f"{d['geomean']:.4f}"
    facts = (
        f"flights lost {d['lost'][0]} / {d['lost'][1]} of {d['flights'][0]}, corner flights "
        f"lost {_corners(d)}, paired ISE ratio {METHODS[0]}/{METHODS[1]} {gm}, smallest delay "
        f"margin {_ms(d['margin'][0])} / {_ms(d['margin'][1])} ms"
    )
    if d["winner"] is None:
        return f"neither ({facts})"
    return f"**{d['winner']}**, by {d['by']} ({facts})"


def _arm_text(d) -> str:
    gm = "-" if d["geomean"] is None else f"{d['geomean']:.4f}"
    who = {"a": "the arm", "b": "the baseline", None: "neither"}[d["winner"]]
    by = f", by {d['by']}" if d["by"] else ""
    return (
        f"{who}{by} (seeds {','.join(map(str, d['seeds']))}: flights lost {d['lost'][0]} / "
        f"{d['lost'][1]} of {d['flights'][0]}, corner flights lost {_corners(d)}, paired ISE "
        f"arm/baseline {gm}, smallest delay margin {_ms(d['margin'][0])} / "
        f"{_ms(d['margin'][1])} ms)"
    )


def markdown(records, agg, arms=None, baseline=None) -> str:
    """The per-run table and the per-job decision."""
    lines = [
        "# GA vs CMA-ES at equal budget",
        "",
        "Written by the search comparison (its raw records are in compare.json). J: the",
        "training objective (search best, then after the refinement). Held-out: the tuned",
        "gains on the job's held-out gust seeds and paths, on the job's plant at every",
        "held-out delay; diverged of all. Delay margin per law [ms] and diverged flights of",
        "the four mass/drag corners: `jaxquad robustness` on the job's scenario preset over",
        "the held-out winds.",
        "",
        "| job | search | seed | pop x gens | J search | J final | held-out diverged | "
        "delay margin [ms] | corners diverged | run [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        h = r["heldout"]
        margins = ", ".join(f"law {k}: {_ms(v)}" for k, v in r["delay_margin"].items())
        lines.append(
            f"| {r['job']} | {r['method']} | {r['seed']} | {r['population']} x "
            f"{r['generations']} | {_num(r['objective_search'])} | {_num(r['objective_final'])} "
            f"| {h['lost']}/{h['flights']} | {margins} | {r['corners_diverged']} | "
            f"{r['seconds']:.0f} |"
        )
    lines += [
        "",
        "Decision per job over the seeds both searches finished (the",
        "rules of jaxquad.tuning.decide: held-out flights lost, then corner flights lost,",
        "then paired ISE, then delay margin):",
        "",
    ]
    for job, a in agg.items():
        lines.append(f"- {job}: {_decision_text(a['decision'])}")
    if arms:
        lines += ["", f"Each arm against the baseline {baseline}, same search and seeds:", ""]
        for job, per in arms.items():
            for method, d in per.items():
                lines.append(f"- {job} ({method}): {_arm_text(d)}")
    return "\n".join(lines) + "\n"


def write(out, records, baseline=None) -> dict:
    agg = aggregate(records)
    arms = arm_decisions(records, baseline) if baseline else {}
    os.makedirs(out, exist_ok=True)
    write_json(os.path.join(out, "compare.json"), {"runs": records, "jobs": agg, "arms": arms})
    atomic_write(os.path.join(out, "compare.md"), markdown(records, agg, arms, baseline).encode())
    return agg


def kept_records(out) -> dict:
    """The records of ``OUT/compare.json`` by (job, method, seed); {} without the file."""
    path = os.path.join(out, "compare.json")
    if not os.path.exists(path):
        return {}
    return {(r["job"], r["method"], r["seed"]): r for r in read_json(path, "comparison")["runs"]}


def collect(todo, runs, kept=None) -> list[dict]:
    """The records of the finished runs of ``todo`` (robustness included), in the order
    of DEFAULT_JOBS (others after), then seed and method. A run without a finished
    folder takes its record from ``kept`` (:func:`kept_records`) where that has one."""
    order = {name: i for i, name in enumerate(DEFAULT_JOBS)}
    records = []
    for job_name, method, seed in todo:
        job = _job(job_name, method, seed)
        out = run_folder(runs, job.name, method, seed)
        if _finished(out, job) and os.path.exists(os.path.join(out, "robustness.json")):
            records.append(record(job, out))
        elif kept and (job.name, method, seed) in kept:
            records.append(kept[job.name, method, seed])
    return sorted(records, key=lambda r: (order.get(r["job"], len(order)), r["seed"],
                                          METHODS.index(r["method"])))  # fmt: skip


def plan(jobs, seeds, seeds_for, methods) -> list[tuple[str, str, int]]:
    """(job, method, seed) in run order: job by job, seed by seed, each method (an
    :class:`Arm` takes ``seeds``)."""
    return [(j, m, s) for j in jobs for s in (seeds if isinstance(j, Arm) else
            seeds_for.get(j, seeds)) for m in methods]  # fmt: skip


def _seeds(text, flag) -> tuple:
    try:
        return tuple(parse_seeds(text))
    except ValueError as e:
        raise UsageError(f"search: {flag}: {e}") from None


def _seeds_for(items) -> dict:
    out = dict(DEFAULT_SEEDS_FOR)
    for item in items:
        job, sep, spec = item.partition("=")
        if not sep:
            raise UsageError(f"search: --seeds-for: expected JOB=SEEDS, got {item!r}")
        out[job.strip()] = _seeds(spec, "--seeds-for")
    return out


def main(argv=None) -> int:
    p = Parser(
        prog="python -m benchmarks search", root="python -m benchmarks",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )  # fmt: skip
    p.add_argument("--jobs", default=",".join(DEFAULT_JOBS), help="bundled jobs or files")
    p.add_argument("--seeds", default="0-2", help="search seeds of every job")
    p.add_argument("--seeds-for", action="append", default=[], metavar="JOB=SEEDS",
                   help="a job's own seeds (default paper=0-1, flight=0-2)")  # fmt: skip
    p.add_argument("--methods", default=",".join(METHODS))
    p.add_argument("--arm", action="append", default=[], metavar="NAME:KEY=VALUE;...",
                   help="a variant of the first job (dotted keys, TOML values), e.g. "
                        "'b8:ga.generations=12;wind.train_seeds=\"0-7\"'; the first --arm is the "
                        "baseline the others are compared with")  # fmt: skip
    p.add_argument("--runs", default=DEFAULT_RUNS, help="the runs' folders (git-ignored)")
    p.add_argument("--out", default=DEFAULT_OUT, help="compare.json and compare.md")
    p.add_argument("--table-only", action="store_true",
                   help="rewrite the tables from the finished runs; run nothing")  # fmt: skip
    p.add_argument("--keep", action="store_true",
                   help="runs whose folders are gone keep their records in OUT/compare.json "
                        "and are not run again")  # fmt: skip
    args = p.parse_args(argv)

    import jax

    import jaxquad as jq

    jq.use_cpu_cores()  # as the jaxquad command does
    cache = os.environ.get("JAX_COMPILATION_CACHE_DIR") or os.path.join(
        os.path.expanduser("~"), ".cache", "jaxquad", "jax-compilation"
    )
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

    methods = tuple(m.strip() for m in args.methods.split(","))
    for m in methods:
        if m not in METHODS:
            raise UsageError(f"search: --methods: accepted {', '.join(METHODS)}, got {m!r}")
    jobs = [j.strip() for j in args.jobs.split(",")]
    baseline = None
    if args.arm:  # variants of the first job; the first variant is the baseline
        jobs = [parse_arm(a, jobs[0]) for a in args.arm]
        baseline = _job(jobs[0], methods[0], 0).name
    todo = plan(jobs, _seeds(args.seeds, "--seeds"), _seeds_for(args.seeds_for), methods)
    kept = kept_records(args.out) if args.keep else {}
    for job_name, method, seed in [] if args.table_only else todo:
        if (_job(job_name, method, seed).name, method, seed) in kept:
            continue  # keyed by the job's name, as collect() reads it
        t0 = time.perf_counter()
        print(f"compare: {job_name} {method} seed {seed}", file=sys.stderr, flush=True)
        one_run(job_name, method, seed, args.runs)
        print(f"compare: done in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
        write(args.out, collect(todo, args.runs, kept), baseline)
    agg = write(args.out, collect(todo, args.runs, kept), baseline)
    print(open(os.path.join(args.out, "compare.md")).read())
    for job, a in agg.items():
        print(f"{job}: {_decision_text(a['decision'])}")
    return 0


if __name__ == "__main__":
    from benchmarks.__main__ import main as benchmarks_main  # its one-line errors

    sys.exit(benchmarks_main(["search", *sys.argv[1:]]))
