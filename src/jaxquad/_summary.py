"""Per-mean-speed summaries of a batch of costs (used by the CLI, tuning and results)."""

from __future__ import annotations

import math

import numpy as np

import jaxquad as jq


def summarize(costs, law, speeds, n_seeds) -> list[dict]:
    """Rows {law, wind_speed, ise_mean, ise_std, n_seeds, n_diverged, peak_pitch_max,
    peak_roll_max, saturation_mean, effort_mean} from costs of a ``wind_batch(speeds, seeds)`` batch
    (speed-major). Means, std and the peak-pitch maximum are over the seeds that flew;
    diverged seeds are counted, never averaged (None if none flew)."""
    shape = (len(speeds), n_seeds)
    ise = np.asarray(costs.ise, dtype=np.float64).reshape(shape)
    div = np.asarray(costs.diverged).reshape(shape)
    pitch = np.asarray(costs.peak_pitch, dtype=np.float64).reshape(shape)
    roll = np.asarray(costs.peak_roll, dtype=np.float64).reshape(shape)
    sat = np.asarray(costs.saturation, dtype=np.float64).reshape(shape)
    effort = np.asarray(costs.effort, dtype=np.float64).reshape(shape)
    rows = []
    for i, w in enumerate(speeds):
        flew = ~div[i]
        ok = ise[i][flew]
        rows.append(
            {
                "law": law,
                "wind_speed": float(w),
                "ise_mean": float(ok.mean()) if ok.size else None,
                "ise_std": float(ok.std()) if ok.size else None,
                "n_seeds": int(n_seeds),
                "n_diverged": int(div[i].sum()),
                "peak_pitch_max": float(pitch[i][flew].max()) if ok.size else None,
                "peak_roll_max": float(roll[i][flew].max()) if ok.size else None,
                "saturation_mean": float(sat[i][flew].mean()) if ok.size else None,
                "effort_mean": float(effort[i][flew].mean()) if ok.size else None,
            }
        )
    return rows


def evaluate_table(gains, config, laws, speeds, seeds, turbulence, direction=math.pi / 2):
    """Evaluate ``gains`` for each law on wind_batch(speeds, seeds): summary rows."""
    winds = jq.wind_batch(speeds, seeds, direction=direction, turbulence=turbulence)
    rows = []
    for law in laws:
        costs = jq.evaluate(gains, config.replace(law=law), winds)
        rows += summarize(costs, law, speeds, len(seeds))
    return rows


def format_rows(rows) -> str:
    """A small fixed-width table of summary rows."""
    lines = [
        f"{'law':>4} {'W [m/s]':>8} {'ISE mean':>12} {'ISE std':>11} {'seeds':>6} {'diverged':>9} "
        f"{'pitch [rad]':>11} {'roll [rad]':>10} {'saturated':>10}"
    ]
    for r in rows:
        mean = "diverged" if r["ise_mean"] is None else f"{r['ise_mean']:.5g}"
        std = "-" if r["ise_std"] is None else f"{r['ise_std']:.3g}"
        pitch = "-" if r.get("peak_pitch_max") is None else f"{r['peak_pitch_max']:.3f}"
        roll = "-" if r.get("peak_roll_max") is None else f"{r['peak_roll_max']:.3f}"
        sat = "-" if r.get("saturation_mean") is None else f"{100 * r['saturation_mean']:.2f}%"
        lines.append(
            f"{r['law']:>4} {r['wind_speed']:>8g} {mean:>12} {std:>11} {r['n_seeds']:>6} "
            f"{r['n_diverged']:>9} {pitch:>11} {roll:>10} {sat:>10}"
        )
    return "\n".join(lines)
