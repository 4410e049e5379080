""":func:`run`: the checks made before any computing, then the variants, the flight
section, the tables, the claims, the figures and ``run.json``."""

from __future__ import annotations

import datetime
import os
import sys
import tempfile
import time

from jaxquad._io import atomic_write, machine_info, read_json, write_json
from jaxquad.reproduce import _envelope, _flight, _tuned
from jaxquad.reproduce._claims import check_claims
from jaxquad.reproduce._figures import FIGURES, make_figures
from jaxquad.reproduce._flight import flight_markdown
from jaxquad.reproduce._rows import add_ratios, fly_variants, steady_states
from jaxquad.reproduce._tables import table_markdown
from jaxquad.reproduce._variants import (
    DIRECTION,
    QUICK_DURATION,
    SEEDS_FULL,
    SEEDS_QUICK,
    SPEEDS,
    TURBULENCE,
    choose_variants,
    make_gain_sets,
)

DTYPE = "float64"  # of every number the reproduction writes
DEFAULT_OUT = "results"
QUICK_PREFIX = "jaxquad-reproduce-quick-"
OUTPUTS = ("table2.md", "table2.json", "run.json", *FIGURES)
X64_ERROR = (
    "reproduce computes in float64: call jax.config.update('jax_enable_x64', True) first "
    "(the jaxquad command does)"
)


class _Log:
    """'reproduce [  12.3 s] message' lines on ``stream`` (default: sys.stderr, looked up
    when the log is made)."""

    def __init__(self, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.t0 = time.perf_counter()

    def elapsed(self):
        return time.perf_counter() - self.t0

    def __call__(self, msg):
        print(f"reproduce [{self.elapsed():7.1f} s] {msg}", file=self.stream, flush=True)


def require_x64() -> None:
    import jax

    if not jax.config.jax_enable_x64:
        raise ValueError(X64_ERROR)


def output_folder(out, quick) -> str:
    """The folder to write into, created: ``out`` (default results/); under ``quick``
    without ``out`` a new temporary folder, and never a full reproduction's folder."""
    if out is None:
        out = tempfile.mkdtemp(prefix=QUICK_PREFIX) if quick else DEFAULT_OUT
    out = os.fspath(out)
    previous = os.path.join(out, "run.json")
    if quick and os.path.exists(previous):
        meta = read_json(previous, "reproduce --out")
        if not isinstance(meta, dict) or meta.get("quick") is not True:
            raise ValueError(
                f"--out: {out!r} holds a full reproduction (run.json); --quick does not "
                "write over it: choose another folder"
            )
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise ValueError(f"--out: cannot create {out!r} ({e.strerror})") from None
    return out


def _plan_text(quick, variants, gain_sets, seeds, cfg, tuning_dir) -> str:
    n = len(SPEEDS)
    return (
        f"{'QUICK smoke run: ' if quick else ''}{len(variants)} variants, laws 1-2, gains "
        f"{', '.join(gain_sets)}, {n * len(seeds) + n} flights per batch ({n} speeds x "
        f"{len(seeds)} seeds + {n} turbulence-free), {cfg.duration:g} s at dt = "
        f"{cfg.dt:g} s, {DTYPE}; tuned gains from {tuning_dir}"
    )


def _meta(command, out, quick, seeds, cfg, gain_sets, tuned, job, variants) -> dict:
    summary = tuned["summary"] or {}
    return {
        "command": command,
        "out": out,
        "quick": quick,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": machine_info(),
        "dtype": DTYPE,
        "seeds": list(seeds),
        "speeds": list(SPEEDS),
        "turbulence": {"intensity_h": TURBULENCE, "intensity_v": TURBULENCE / 2},
        "wind_direction": DIRECTION,
        "wind_direction_note": "pi/2 (+Y, lateral) for every variant but line-headwind (pi)",
        "duration": cfg.duration,
        "dt": cfg.dt,
        "gains": {k: g.to_dict() for k, g in gain_sets.items()},
        "tuning": {
            "dir": tuned["dir"],
            "job": summary.get("job", job or _tuned.FULL_JOB),
            "generations": len(tuned["history"]),
            "refine_steps": len(tuned["refine"]),
            "summary": tuned["summary"],
        },
        "variants": [
            {"name": v.name, "title": v.title, "laws": list(v.laws), "config": v.settings()}
            for v in variants
        ],
    }


def run(
    out=None, quick=False, retune=False, log=None, tuning_dir=None, job=None, command=None,
    variants=None, flight_tuning_dir=None,
) -> dict:  # fmt: skip
    """Regenerate Table II, the figures and run.json into ``out``; returns run.json's dict.

    Needs float64 (``jax_enable_x64`` on; a ValueError otherwise). ``out``: default
    ``results``; under ``quick`` (2 seeds, 15 s flights, the quick variants: a smoke
    check, marked in every output) a new temporary folder, and never a folder holding a
    full reproduction. ``tuning_dir``: the tuning job's outputs (default
    ``results/tuning/paper``); where they are missing, or with ``retune``, the tuning job
    ``job`` (a bundled job's name or a job file; default ``paper``, or ``smoke`` under
    ``quick``) runs into ``<out>/tuning/<job name>`` first. ``variants``: names from
    :data:`VARIANTS` (default all; "default" is always included). ``flight_tuning_dir``:
    the flight tuning job's outputs (default ``results/tuning/flight``; the flight-tuned
    rows are skipped, and said so, where missing). ``log``: a text stream (default stderr).
    """
    require_x64()
    say = _Log(log)
    chosen = choose_variants(variants, quick)
    out = output_folder(out, quick)
    say(f"writing into {out}")
    command = command or f"reproduce.run(out={out!r}, quick={quick}, retune={retune})"
    folder = _tuned.ensure_tuned(
        tuning_dir or _tuned.DEFAULT_TUNING_DIR, job, retune, quick, out, say
    )
    tuned = _tuned.read_tuned(folder)
    gain_sets = make_gain_sets(tuned["gains"])
    seeds = SEEDS_QUICK if quick else SEEDS_FULL
    duration = QUICK_DURATION if quick else None
    cfg = chosen[0].config(1, duration)
    say(_plan_text(quick, chosen, gain_sets, seeds, cfg, folder))
    rows, flights, timings = fly_variants(chosen, gain_sets, seeds, duration, quick, DTYPE, say)
    flight_dir = flight_tuning_dir or _tuned.DEFAULT_FLIGHT_TUNING_DIR
    flight_rows, robust_rows, flight_meta = _flight.run_section(
        gain_sets, seeds, quick, DTYPE, flight_dir, say
    )
    rows += flight_rows
    envelope = _envelope.run_section(_flight.flight_gain_sets(gain_sets, flight_dir)[0], quick, say)
    add_ratios(rows)
    write_json(os.path.join(out, "table2.json"), rows + robust_rows, indent=1)
    say(f"wrote {os.path.join(out, 'table2.json')} ({len(rows) + len(robust_rows)} rows)")
    meta = _meta(command, out, quick, seeds, cfg, gain_sets, tuned, job, chosen)
    steady = steady_states(flights)
    meta.update(steady_state_error=steady, claims=check_claims(rows, steady), timings=timings)
    meta["flight"] = flight_meta
    meta["envelope"] = envelope
    md = table_markdown(rows, meta, chosen) + flight_markdown(flight_rows, robust_rows, flight_meta)
    atomic_write(os.path.join(out, "table2.md"), md)
    say(f"wrote {os.path.join(out, 'table2.md')}")
    return _finish(out, meta, make_figures(out, flights, rows, tuned, meta, say), say)


def _finish(out, meta, figures, say) -> dict:
    meta["figures"] = figures
    meta["outputs"] = ["table2.md", "table2.json", "run.json", *figures]
    meta["wall_seconds"] = say.elapsed()
    write_json(os.path.join(out, "run.json"), meta, indent=1)
    for c in meta["claims"]:
        say(f"claim {'REPRODUCED' if c['reproduced'] else 'not reproduced'}: {c['claim']}")
    seconds, machine = meta["wall_seconds"], meta["machine"]["summary"]
    say(f"done: outputs in {out}; total {seconds:.1f} s on {machine}")
    return meta
