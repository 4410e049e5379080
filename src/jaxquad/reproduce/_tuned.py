"""The tuned gains: a tuning job's outputs (``best_gains.json``, ``history.csv``,
``refine.csv``, ``summary.json``; docs/model.md §12), run when they are missing.

Folders are relative to the working directory; the job files are the bundled ones
(:func:`jaxquad.tuning.find_job`). A job runs in its own dtype (its ``x64``, docs/model.md
§19), whatever the process's: the paper job in float32 under ``reproduce``'s float64.
"""

from __future__ import annotations

import os

from jaxquad._io import read_csv, read_json

DEFAULT_TUNING_DIR = os.path.join("results", "tuning", "paper")
DEFAULT_FLIGHT_TUNING_DIR = os.path.join("results", "tuning", "flight")
FULL_JOB = "paper"  # the bundled job behind the tuned gains
QUICK_JOB = "smoke"  # --quick, when the tuned gains are missing: small, not the paper's
_NEEDED = ("best_gains.json", "history.csv")


def has_outputs(folder) -> bool:
    return all(os.path.exists(os.path.join(folder, f)) for f in _NEEDED)


def ensure_tuned(tuning_dir, job, retune, quick, out, log) -> str:
    """The folder to read the tuned gains from: ``tuning_dir`` when its outputs are there
    (and not ``retune``), else a job's folder ``<out>/tuning/<job name>`` after running
    the job there (``job``, default the bundled ``paper`` job, or ``smoke`` under
    ``quick``, which is said). Resumes from that folder's checkpoint unless ``retune``."""
    if not retune and has_outputs(tuning_dir):
        return tuning_dir
    from jaxquad import tuning

    spec = job or (QUICK_JOB if quick else FULL_JOB)
    loaded = tuning.find_job(spec)
    dest = os.path.join(out, "tuning", loaded.name)
    why = "--retune" if retune else f"{tuning_dir} lacks {' and '.join(_NEEDED)}"
    if quick and job is None:
        why += f"; --quick runs the bundled {QUICK_JOB!r} job (small: not the paper's tuning)"
    resume = not retune and os.path.exists(os.path.join(dest, "checkpoint.npz"))
    log(f"running tuning job {spec} into {dest} ({why}; resume={resume})")
    tuning.run_job(loaded, dest, resume=resume, log=log.stream)
    log("tuning job done")
    return dest


def read_tuned(folder) -> dict:
    """{"dir", "gains" {field: value}, "history", "refine" (rows), "summary" (or None)}."""
    gains_file = os.path.join(folder, "best_gains.json")
    gains = read_json(gains_file, "tuned gains")
    if not isinstance(gains, dict):
        raise ValueError(f"tuned gains: {gains_file} must hold a JSON object of gains")
    refine = os.path.join(folder, "refine.csv")
    summary = os.path.join(folder, "summary.json")
    return {
        "dir": folder,
        "gains": gains,
        "history": read_csv(os.path.join(folder, "history.csv")),
        "refine": read_csv(refine) if os.path.exists(refine) else [],
        "summary": read_json(summary, "tuning summary") if os.path.exists(summary) else None,
    }


def flight_tuned(tuning_dir) -> tuple[dict | None, str]:
    """The flight-tuned gains {field: value} from ``tuning_dir``/best_gains.json, or None
    when the file is missing; and a note saying which."""
    path = os.path.join(tuning_dir, "best_gains.json")
    if not os.path.exists(path):
        return None, f"{path} not found: the flight-tuned rows are skipped"
    values = read_json(path, "flight-tuned gains")
    if not isinstance(values, dict):
        raise ValueError(f"flight-tuned gains: {path} must hold a JSON object of gains")
    return values, f"from {path}"
