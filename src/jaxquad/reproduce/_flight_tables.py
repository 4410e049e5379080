"""The flight section of ``table2.md``: the flight scenario's Table II with peak pitch and
saturation, the turbulence-free table, and the robustness table (docs/model.md §20)."""

from __future__ import annotations

from jaxquad.reproduce._flight import ROBUST_GAIN_SETS, TITLE, VARIANT, WIND_GROUPS
from jaxquad.reproduce._rows import find_row
from jaxquad.reproduce._tables import cell, ratio_cell
from jaxquad.reproduce._variants import SPEEDS, TURBULENCE, damped_mu_v

GAIN_LABELS = {
    "paper": "(a) paper's gains",
    "paper-damped": "(a') paper's gains, law-2 damping raised (mu_v = {mu:.3g})",
    "tuned": "(b) tuned gains (paper loop, tuning/paper.toml)",
    "flight-tuned": "(c) flight-tuned gains (tuning/flight.toml)",
}
_CORNERS = ((0.8, 0.6), (0.8, 1.6), (1.2, 0.6), (1.2, 1.6))


def _pitch(r) -> str:
    return "-" if r is None or r.get("peak_pitch_max") is None else f"{r['peak_pitch_max']:.3f}"


def _sat(r) -> str:
    if r is None or r.get("saturation_mean") is None:
        return "-"
    return f"{100 * r['saturation_mean']:.2f}%"


def _corner_cell(r) -> str:
    if r["ise_mean"] is None:
        return f"**diverged {r['n_diverged']}**"
    s = f"{r['ise_mean']:.4g}"
    if r["ratio_to_nominal"] is not None:
        s += f" (x{r['ratio_to_nominal']:.3g})"
    if r["n_diverged"]:
        s += f" **[{r['n_diverged']} diverged]**"
    return s + f"; {r['peak_pitch_max']:.2f} rad"


def _margin_cell(r) -> str:
    from jaxquad.robustness import margin_text

    return margin_text(
        r["delay_margin"], r["first_diverged_delay"], r["delay_grid_max"],
        r["n_diverged_at_first"], r["n_flights"],
    )  # fmt: skip


def _intro(meta) -> list[str]:
    c = meta["config"]
    return [
        f"## {VARIANT}: {TITLE}",
        "",
        f"T = {meta['duration']:g} s, RK4 dt = {meta['dt'] * 1e3:g} ms, delay "
        f"{c['delay'] * 1e3:g} ms, rotors: arm {c['arm_length']:g} m, thrust-to-weight "
        f"{c['thrust_to_weight']:g}, yaw moment ratio {c['yaw_moment_ratio']:g} m, motor "
        f"time constant {c['motor_time_constant'] * 1e3:g} ms; the same winds and "
        f"{len(meta['seeds'])} gust seeds as above. Beside the ISE: the peak pitch (max "
        "|theta| over the flight, the max over the seeds that flew) and the saturation "
        "(fraction of steps in which the rotor demand did not fit, mean over the seeds that "
        f"flew). Flight-tuned gains: {meta['flight_tuned']['note']}.",
        "",
    ]


def _gusty_table(rows, g) -> list[str]:
    lines = [
        f"### {GAIN_LABELS[g].format(mu=damped_mu_v())}, default turbulence (I_h = {TURBULENCE})",
        "",
        "| W [m/s] | law 1 ISE | law 1 peak pitch [rad] | law 1 saturation | law 2 ISE | "
        "law 2 peak pitch [rad] | law 2 saturation | law 1 / law 2 |",
        "|---:|---|---:|---:|---|---:|---:|---:|",
    ]
    for w in SPEEDS:
        r1 = find_row(rows, VARIANT, g, 1, w, TURBULENCE)
        r2 = find_row(rows, VARIANT, g, 2, w, TURBULENCE)
        lines.append(
            f"| {w:g} | {cell(r1)} | {_pitch(r1)} | {_sat(r1)} | {cell(r2)} | "
            f"{_pitch(r2)} | {_sat(r2)} | {ratio_cell(r1, r2)} |"
        )
    return lines + [""]


def _calm_table(rows, gain_sets) -> list[str]:
    keys = [(g, law) for g in gain_sets for law in (1, 2)]
    lines = [
        "### turbulence-free (deterministic mean wind): ISE; peak pitch [rad]",
        "",
        "| W [m/s] | " + " | ".join(f"{g}, law {law}" for g, law in keys) + " |",
        "|---:|" + "---|" * len(keys),
    ]
    for w in SPEEDS:
        rs = [find_row(rows, VARIANT, g, law, w, 0.0) for g, law in keys]
        lines.append(f"| {w:g} | " + " | ".join(f"{cell(r)}; {_pitch(r)}" for r in rs) + " |")
    return lines


def _robust_table(robust, meta, quick) -> list[str]:
    n, grid = len(meta["seeds"]), meta["delay_grid_max"] * 1e3
    lines = [
        "",
        "### robustness (`jaxquad robustness`, docs/model.md §20)",
        "",
        f"Delay margin: the largest delay d on the grid 0, 5, ..., {grid:g} ms such that no "
        "gusty flight of the group diverges at d or at any smaller grid delay (sampled "
        "control); 'none' = flights diverge already at 0 ms, '>= d' = none diverged on the "
        "walked grid"
        + (f" (**--quick walks the grid only up to {grid:g} ms**)" if quick else "")
        + ". Corners: the plant's mass (and inertias) and drag scaled, the controller "
        "keeping the nominal model (20 ms delay); cells: ISE mean over the flights that flew "
        "(x ratio to the nominal plant) [diverged count]; peak pitch. Groups: the gusty "
        f"flights at W <= 5 m/s (W = 0, 1, 5: {3 * n} flights) and at W = 10 m/s ({n}).",
        "",
        "| gains | law | winds | delay margin | nominal | mass x0.8, drag x0.6 | "
        "mass x0.8, drag x1.6 | mass x1.2, drag x0.6 | mass x1.2, drag x1.6 |",
        "|---|---:|---|---|---|---|---|---|---|",
    ]
    groups = [name for name, _ in WIND_GROUPS]
    for r in sorted(
        robust,
        key=lambda r: (ROBUST_GAIN_SETS.index(r["gains"]), r["law"], groups.index(r["wind_group"])),
    ):
        corners = {(c["mass_scale"], c["drag_scale"]): c for c in r["corners"]}
        lines.append(
            f"| {r['gains']} | {r['law']} | {r['wind_group']} | {_margin_cell(r)} | "
            f"{_corner_cell(r['nominal'])} | "
            + " | ".join(_corner_cell(corners[k]) for k in _CORNERS)
            + " |"
        )
    return lines


def flight_markdown(rows, robust, meta) -> str:
    """The flight section of table2.md."""
    skipped = [f"*Flight-tuned gains: {meta['flight_tuned']['note']}.*"]
    lines = _intro(meta)
    for g in meta["table_gain_sets"]:
        lines += _gusty_table(rows, g)
    if "flight-tuned" not in meta["table_gain_sets"]:
        lines += [*skipped, ""]
    lines += _calm_table(rows, meta["table_gain_sets"])
    lines += _robust_table(robust, meta, any(r["quick"] for r in rows))
    if "flight-tuned" not in meta["robustness_gain_sets"]:
        lines += ["", *skipped]
    return "\n".join(lines + [""])
