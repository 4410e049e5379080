"""The report ``jaxquad tune`` prints at the end, read back from the job folder's files:
the tuned gains (file names beside the paper's symbols, docs/model.md §9), the objective,
and the held-out tables of tuned vs paper gains per law and mean wind speed, one block per
held-out path, each marked as a training path or a held-out one. A heldout.json written
before jobs had several paths (its rows at the top level) reads as one block."""

from __future__ import annotations

import os

from jaxquad._io import read_json
from jaxquad.tuning._finish import kept_name, search_objective
from jaxquad.tuning._search import LABELS

# Gains field (the name in gains files) -> the paper's symbol (docs/model.md §9)
SYMBOLS = {
    "lambda_v": "lambda_v",
    "alpha_v": "alpha_v",
    "mu_v": "mu_v",
    "lam": "lambda",
    "k_v": "kV",
    "k_q": "kQ",
}


def _seed_ranges(seeds) -> str:
    """[0, 1, 2, 5] -> '0-2,5'."""
    parts, start = [], None
    for i, s in enumerate(seeds):
        if start is None:
            start = s
        if i + 1 == len(seeds) or seeds[i + 1] != s + 1:
            parts.append(str(s) if s == start else f"{start}-{s}")
            start = None
    return ",".join(parts)


def _gains_lines(gains, paper, tuned_fields) -> list[str]:
    lines = ["tuned gains (best_gains.json; file name, the paper's symbol):"]
    for name, value in gains.items():
        what = "tuned" if name in tuned_fields else "fixed"
        lines.append(
            f"  {name:<8} {SYMBOLS.get(name, name):<8} {value:>12.6g}   "
            f"(paper {paper[name]:g}, {what})"
        )
    return lines


def refinement_text(summary) -> str:
    """'refined J, kept refined|ga|cmaes', or 'no refinement' for a job without one."""
    refined = summary.get("objective_refined")
    if refined is None:
        return "no refinement"
    return f"refined {refined:.6g}, kept {kept_name(summary)}"


def _objective_line(s) -> str:
    paths = s.get("train_paths") or []
    where = "training winds" + (f" on paths {', '.join(paths)}" if len(paths) > 1 else "")
    method = (s.get("search") or {}).get("method", "ga")  # summaries before [search]: GA
    line = f"objective J ({where}): {LABELS[method]} {search_objective(s):.6g}, "
    line += refinement_text(s)
    if s.get("objective_paper") is not None:
        line += f"; paper's gains {s['objective_paper']:.6g}"
        if s.get("objective_paper_note"):
            line += f" ({s['objective_paper_note']})"
    return line


def _cell(row) -> tuple[str, str]:
    mean = "-" if row["ise_mean"] is None else f"{row['ise_mean']:.4g}"
    return mean, f"{row['n_diverged']}/{row['n_seeds']}"


def _path_blocks(heldout) -> list[tuple[str | None, dict]]:
    """[(path name or None, {"trained", "tuned", "paper"})] of heldout.json, in its order;
    the old single-path layout (rows at the top level) as one unnamed block."""
    if "paths" not in heldout:
        return [(None, heldout)]
    return list(heldout["paths"].items())


def _table_lines(tuned_rows, paper_rows) -> list[str]:
    lines = [
        f"  {'law':>3} {'W [m/s]':>8} {'tuned ISE':>11} {'diverged':>9} {'paper ISE':>11} "
        f"{'diverged':>9}",
    ]
    for tuned, paper in zip(tuned_rows, paper_rows, strict=True):
        (t_mean, t_div), (p_mean, p_div) = _cell(tuned), _cell(paper)
        lines.append(
            f"  {tuned['law']:>3} {tuned['wind_speed']:>8g} {t_mean:>11} {t_div:>9} "
            f"{p_mean:>11} {p_div:>9}"
        )
    return lines


def _heldout_lines(heldout) -> list[str]:
    seeds = heldout["seeds"]
    lines = [
        f"held-out winds (heldout.json; gust seeds {_seed_ranges(seeds)}, turbulence "
        f"{heldout['turbulence']:g}): mean ISE [m^2] over the flights that flew, diverged "
        "of seeds",
    ]
    if "paths" in heldout:
        held = [n for n in heldout["heldout_paths"] if n not in heldout["train_paths"]]
        lines.append(
            f"trained on paths: {', '.join(heldout['train_paths'])}; held-out paths (not "
            f"trained on): {', '.join(held) if held else 'none'}"
        )
    for name, block in _path_blocks(heldout):
        if name is not None:
            what = "trained on" if block["trained"] else "held out, not trained on"
            lines.append(f"path {name} ({what}):")
        lines += _table_lines(block["tuned"], block["paper"])
    return lines


def report(out) -> str:
    """The report ``jaxquad tune`` prints, read back from a job folder.

    Args:
        out: the job folder (best_gains.json, heldout.json and summary.json).

    Returns:
        The text: the tuned gains beside the paper's, the objective J, and the held-out
        tables of tuned vs paper gains per law and mean wind speed, one block per
        held-out path.

    Raises:
        ValueError: for a missing or unreadable file (``jaxquad._io.read_json``).
    """
    gains = read_json(os.path.join(out, "best_gains.json"), "tuned gains")
    heldout = read_json(os.path.join(out, "heldout.json"), "held-out table")
    summary = read_json(os.path.join(out, "summary.json"), "tuning summary")
    penalty = summary.get("penalty")
    value = f" = {penalty:g} m^2" if penalty is not None else ""
    lines = [
        *_gains_lines(gains, heldout["paper_gains"], summary["tuned_fields"]),
        _objective_line(summary),
        *_heldout_lines(heldout),
        "a diverged flight left the flight envelope (docs/model.md §8): it has no ISE; the "
        f"objective J counts it as the divergence penalty config.penalty{value}, not a "
        "measured error",
    ]
    return "\n".join(lines)
