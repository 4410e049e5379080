"""The flight envelope of a gain set (``jaxquad envelope``; docs/model.md §21).

For each path and law, every mean wind speed of a grid is flown over a batch of gust
seeds, the speeds folded into one wind batch (one :func:`jaxquad.evaluate` call, one
compiled loop, per path and law). Per speed the report gives the fraction of flights that
diverged, the median ISE of those that flew, the peak pitch and roll (maximum over the
flights that flew) and the mean rotor saturation. Two limits are read off the grid,
walked upward from its first speed:

* ``limit_diverged``: the largest grid speed up to which (inclusive) no flight diverges;
* ``limit_attitude``: the largest grid speed up to which, besides, the peak pitch stays at
  or below ``pitch_limit`` (0.6 rad) and the peak roll at or below ``roll_limit``
  (0.65 rad).

A limit is None when the grid's first speed already fails; a limit equal to the grid's
top means that nothing failed on the grid (the true limit lies at or above it). The report
is plain JSON (:func:`check_report` validates one read back);
:func:`jaxquad.plots.envelope_figure` draws it as a path x wind-speed heatmap.
"""

from __future__ import annotations

import math

import numpy as np

from jaxquad._config import LAWS
from jaxquad.robustness import check_laws, first_failure

PITCH_LIMIT = 0.6  # rad: the attitude envelope of a small quadrotor (docs/model.md §21)
ROLL_LIMIT = 0.65  # rad
ROW_FIELDS = (
    "wind_speed", "n_flights", "n_diverged", "frac_diverged", "ise_median", "peak_pitch_max",
    "peak_roll_max", "saturation_mean",
)  # fmt: skip
CELL_FIELDS = ("path", "law", "limit_diverged", "limit_attitude", "rows")
REPORT_FIELDS = (
    "wind_speeds", "seeds", "turbulence", "direction", "pitch_limit", "roll_limit", "cells",
)  # fmt: skip


def parse_speeds(text: str) -> list[float]:
    """Parse a grid of mean wind speeds: '0:15:0.5' or '0,1,5,10'.

    Args:
        text: start:stop:step (stop included, step > 0, stop >= start) or a
            comma-separated list.

    Returns:
        The speeds [m/s], finite, >= 0 and strictly ascending.

    Raises:
        ValueError: on anything else (without a field name: the caller adds its own).
    """
    text = text.strip()
    try:
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
            if not step > 0 or not stop >= start:
                raise ValueError
            n = math.floor((stop - start) / step + 1e-9)
            speeds = [round(start + k * step, 12) for k in range(n + 1)]
        else:
            speeds = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(
            f"expected start:stop:step (e.g. 0:15:0.5) or a comma-separated list, got {text!r}"
        ) from None
    check_speeds(speeds)
    return speeds


def check_speeds(speeds) -> None:
    """Finite, >= 0 and strictly ascending: the grid the limits are walked on."""
    if not speeds or any(not math.isfinite(v) or v < 0 for v in speeds):
        raise ValueError(f"expected finite speeds >= 0 m/s, got {list(speeds)}")
    if any(b <= a for a, b in zip(speeds, speeds[1:], strict=False)):
        raise ValueError(f"expected strictly ascending speeds, got {list(speeds)}")


def waypoint_paths(job) -> dict:
    """The paths of a tuning job's ``[waypoints.NAME]`` tables, to fly as ``paths``.

    Args:
        job: a :class:`jaxquad.tuning.Job` (e.g. from :func:`jaxquad.tuning.find_job`).

    Returns:
        {name: :class:`jaxquad._paths.WaypointPath`}, in the job's order (empty if it
        has none).
    """
    from jaxquad.tuning._job import waypoint

    return {name: waypoint(times, points) for name, times, points in job.waypoints}


def speed_rows(costs, speeds, n_seeds) -> list[dict]:
    """:data:`ROW_FIELDS` per speed of the costs of ``wind_batch(speeds, seeds)``
    (speed-major); statistics over the flights that flew (None where none flew)."""
    shape = (len(speeds), n_seeds)
    div = np.asarray(costs.diverged).reshape(shape)
    stats = {
        k: np.asarray(getattr(costs, k), np.float64).reshape(shape)
        for k in ("ise", "peak_pitch", "peak_roll", "saturation")
    }
    rows = []
    for i, w in enumerate(speeds):
        flew = ~div[i]
        any_flew = bool(flew.any())

        def stat(name, fn, i=i, flew=flew, any_flew=any_flew):
            return float(fn(stats[name][i][flew])) if any_flew else None

        rows.append(
            {
                "wind_speed": float(w),
                "n_flights": int(n_seeds),
                "n_diverged": int(div[i].sum()),
                "frac_diverged": float(div[i].mean()),
                "ise_median": stat("ise", np.median),
                "peak_pitch_max": stat("peak_pitch", np.max),
                "peak_roll_max": stat("peak_roll", np.max),
                "saturation_mean": stat("saturation", np.mean),
            }
        )
    return rows


def limits(rows, pitch_limit: float = PITCH_LIMIT, roll_limit: float = ROLL_LIMIT) -> dict:
    """The two limits of one cell's speed rows, walked upward from the first speed.

    Args:
        rows: the speed rows (:data:`ROW_FIELDS`, as :func:`envelope` writes them),
            ascending in ``wind_speed``.
        pitch_limit: the peak pitch ``limit_attitude`` allows [rad].
        roll_limit: the peak roll ``limit_attitude`` allows [rad].

    Returns:
        {"limit_diverged", "limit_attitude"}: each the last speed [m/s] before the first
        failing row (None if the first fails). A row fails ``limit_diverged`` when a
        flight diverged, and ``limit_attitude`` when, besides, its peak pitch or roll
        exceeds its limit.
    """

    def walk(ok):
        last, _ = first_failure(rows, ok)
        return None if last is None else last["wind_speed"]

    def flies(r):
        return r["n_diverged"] == 0

    def holds(r):
        return flies(r) and r["peak_pitch_max"] <= pitch_limit and r["peak_roll_max"] <= roll_limit

    return {"limit_diverged": walk(flies), "limit_attitude": walk(holds)}


def envelope(
    gains, config, paths, laws=LAWS, wind_speeds=(0.0, 5.0, 10.0), seeds=range(16),
    turbulence: float = 0.2, direction: float = math.pi / 2,
    pitch_limit: float = PITCH_LIMIT, roll_limit: float = ROLL_LIMIT,
) -> dict:  # fmt: skip
    """The envelope report of a gain set: per path and law, the largest mean wind it flies.

    ``config``'s law is replaced by each of ``laws`` and its path by each of ``paths``;
    the speeds x seeds fly as one :func:`jaxquad.evaluate` batch per path and law.

    Args:
        gains: a scalar :class:`jaxquad.Gains`.
        config: the scenario; its ``path`` and ``law`` are replaced per cell.
        paths: {name: path}, a built-in path name or a callable (e.g. a
            :func:`jaxquad.waypoint_path`).
        laws: the guidance laws, each one of :data:`jaxquad._config.LAWS` (1, 2).
        wind_speeds: the grid of mean wind speeds [m/s], strictly ascending, >= 0.
        seeds: the gust seeds flown at every speed.
        turbulence: the winds' I_h.
        direction: the winds' direction beta_w [rad].
        pitch_limit: the peak pitch limit of ``limit_attitude`` [rad], > 0.
        roll_limit: the peak roll limit of ``limit_attitude`` [rad], > 0.

    Returns:
        A JSON-able dict of :data:`REPORT_FIELDS`; ``cells`` holds one dict of
        :data:`CELL_FIELDS` per (path, law), path-major, each with its speed ``rows``.

    Raises:
        ValueError: on an empty path set, a law not in ``LAWS``, a bad speed grid, no
            seeds or bad limits (and as :func:`jaxquad.evaluate` does for bad gains).
    """
    import jaxquad as jq

    wind_speeds, seeds = [float(w) for w in wind_speeds], list(seeds)
    if not paths:
        raise ValueError("envelope.paths: name at least one path")
    laws = check_laws(laws, "envelope")
    try:
        check_speeds(wind_speeds)
    except ValueError as e:
        raise ValueError(f"envelope.wind_speeds: {e}") from None
    if not seeds:
        raise ValueError("envelope.seeds: name at least one gust seed")
    for name, v in (("pitch_limit", pitch_limit), ("roll_limit", roll_limit)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"envelope.{name}: must be a finite angle > 0 rad, got {v!r}")
    winds = jq.wind_batch(wind_speeds, seeds, direction=direction, turbulence=turbulence)
    cells = []
    for name, path in paths.items():
        for law in laws:
            costs = jq.evaluate(gains, config.replace(path=path, law=law), winds)
            rows = speed_rows(costs, wind_speeds, len(seeds))
            lim = limits(rows, pitch_limit, roll_limit)
            cells.append({"path": name, "law": law, **lim, "rows": rows})
    return {
        "wind_speeds": wind_speeds,
        "seeds": seeds,
        "turbulence": float(turbulence),
        "direction": float(direction),
        "pitch_limit": float(pitch_limit),
        "roll_limit": float(roll_limit),
        "cells": cells,
    }


def check_report(report) -> dict:
    """Check that a report read back (e.g. from ``--json``) has the envelope's fields.

    Args:
        report: the parsed JSON.

    Returns:
        ``report`` itself.

    Raises:
        ValueError: naming what is missing: a field of :data:`REPORT_FIELDS`, or of
            :data:`CELL_FIELDS` in a cell.
    """
    if not isinstance(report, dict):
        raise ValueError("envelope report: expected a JSON object")
    missing = [k for k in REPORT_FIELDS if k not in report]
    if missing:
        raise ValueError(f"envelope report: missing {', '.join(missing)}")
    for i, cell in enumerate(report["cells"]):
        gone = [k for k in CELL_FIELDS if k not in cell]
        if gone:
            raise ValueError(f"envelope report: cells[{i}] misses {', '.join(gone)}")
    return report


def _limit_text(v, top) -> str:
    if v is None:
        return "none"
    return f">= {v:g}" if v == top else f"{v:g}"


def format_report(report, header: str = "") -> str:
    """A readable table of an envelope report.

    Args:
        report: a report of :func:`envelope`.
        header: a first line (none if empty).

    Returns:
        The text: per path and law the two limits (">= v" where nothing failed on the
        grid, "none" where its first speed fails), then per speed the diverged count and
        the median ISE [m^2].
    """
    lines = [header] if header else []
    attitude = f"and pitch <= {report['pitch_limit']:g}, roll <= {report['roll_limit']:g} rad"
    lines.append(f"{'path':<10} {'law':>3} {'no divergence up to [m/s]':>26} {attitude:>36}")
    top = report["wind_speeds"][-1]
    for c in report["cells"]:
        lines.append(
            f"{c['path']:<10} {c['law']:>3} {_limit_text(c['limit_diverged'], top):>26} "
            f"{_limit_text(c['limit_attitude'], top):>36}"
        )
    lines.append("")
    lines.append("per wind speed: diverged / flights, median ISE [m^2] of the flights that flew")
    speeds = report["wind_speeds"]
    lines.append(f"{'path':<10} {'law':>3} " + " ".join(f"{w:>9g}" for w in speeds))
    for c in report["cells"]:
        cells = []
        for r in c["rows"]:
            ise = "-" if r["ise_median"] is None else f"{r['ise_median']:.3g}"
            cells.append(f"{r['n_diverged']}:{ise}".rjust(9))
        lines.append(f"{c['path']:<10} {c['law']:>3} " + " ".join(cells))
    return "\n".join(lines)
