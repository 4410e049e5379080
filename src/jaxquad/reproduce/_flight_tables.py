"""The flight section of ``table2.md``: the flight scenario's Table II on the rigid body
with the side-slip loop beside the nonholonomic idealisation (ISE, peak pitch, peak roll,
saturation, diverged), the turbulence-free table, and the rigid body's robustness table
(docs/model.md §20)."""

from __future__ import annotations

from jaxquad.reproduce._flight import (
    NONHOLONOMIC_VARIANT,
    ROBUST_GAIN_SETS,
    TITLE,
    VARIANT,
    WIND_GROUPS,
)
from jaxquad.reproduce._rows import find_row
from jaxquad.reproduce._variants import SPEEDS, TURBULENCE, damped_mu_v

GAIN_LABELS = {
    "paper": "(a) paper's gains",
    "paper-damped": "(a') paper's gains, law-2 damping raised (mu_v = {mu:.3g})",
    "tuned": "(b) tuned gains (paper loop, tuning/paper.toml)",
    "flight-tuned": "(c) flight-tuned gains (tuning/flight.toml)",
}
PLANT_LABELS = {VARIANT: "rigid body + side-slip loop", NONHOLONOMIC_VARIANT: "nonholonomic"}
_CORNERS = ((0.8, 0.6), (0.8, 1.6), (1.2, 0.6), (1.2, 1.6))


def _num(r, key, digits=3) -> str:
    return "-" if r is None or r.get(key) is None else f"{r[key]:.{digits}f}"


def _sat(r) -> str:
    if r is None or r.get("saturation_mean") is None:
        return "-"
    return f"{100 * r['saturation_mean']:.2f}%"


def _ise(r) -> str:
    """ISE mean ± std over the flights that flew; 'diverged' when none flew."""
    if r is None:
        return "-"
    if r["ise_mean"] is None:
        return "**diverged**"
    s = f"{r['ise_mean']:.4g}"
    return s + (f" ± {r['ise_std']:.2g}" if r["n_seeds"] > 1 else "")


def _div(r) -> str:
    if r is None:
        return "-"
    s = f"{r['n_diverged']}/{r['n_seeds']}"
    return f"**{s}**" if r["n_diverged"] else s


def _plant_ratio(a, b) -> str:
    if a is None or b is None or a["ise_mean"] is None or b["ise_mean"] is None:
        return "-"
    return f"{a['ise_mean'] / b['ise_mean']:.3g}"


def _corner_cell(r) -> str:
    if r["ise_mean"] is None:
        return f"**diverged {r['n_diverged']}**"
    s = f"{r['ise_mean']:.4g}"
    if r["ratio_to_nominal"] is not None:
        s += f" (x{r['ratio_to_nominal']:.3g})"
    if r["n_diverged"]:
        s += f" **[{r['n_diverged']} diverged]**"
    roll = "" if r.get("peak_roll_max") is None else f", {r['peak_roll_max']:.2f}"
    return s + f"; {r['peak_pitch_max']:.2f}{roll} rad"


def _margin_cell(r) -> str:
    from jaxquad.robustness import margin_text

    return margin_text(
        r["delay_margin"], r["first_diverged_delay"], r["delay_grid_max"],
        r["n_diverged_at_first"], r["n_flights"],
    )  # fmt: skip


_TURN_RATE = {"command": "the heading filter's chi_d_dot", "measured": "psi_dot"}


def _intro(meta) -> list[str]:
    c = meta["config"]
    return [
        "",
        f"## {VARIANT}: {TITLE}",
        "",
        f"Flown: the rigid body (eqs. 20-21) under `Config.flight()` (rows `{VARIANT}`), "
        "whose side-slip loop banks to cancel the air side-slip l . (v - w)_xy with "
        "l = (-sin psi, cos psi) (a coordinated turn, docs/model.md §7: k_y = "
        f"{c['lateral_gain']:g} 1/s, turn rate r = {_TURN_RATE.get(c['lateral_rate'])}, bank "
        f"limit {c['bank_limit']:g} rad, lateral-drag feed-forward {c['lateral_drag_ff']:g}, "
        f"roll PD {c['kp_phi']:g} / {c['kd_phi']:g}), beside the nonholonomic idealisation "
        f'`Config.flight(plant="nonholonomic")` (rows `{NONHOLONOMIC_VARIANT}`: the same '
        "preset on the plant that cannot side-slip, so its peak roll is 0). Both: "
        "air-relative wind, trimmed start, law 2 bumpless (Delta(t0)), altitude integral "
        f"{c['altitude_ki']:g} s^-3, T = {meta['duration']:g} s, RK4 dt = "
        f"{meta['dt'] * 1e3:g} ms, control sampled at 1/dt with a delay "
        f"{c['delay'] * 1e3:g} ms, rotors: arm {c['arm_length']:g} m, thrust-to-weight "
        f"{c['thrust_to_weight']:g}, yaw moment ratio {c['yaw_moment_ratio']:g} m, motor "
        f"time constant {c['motor_time_constant'] * 1e3:g} ms; the same winds and "
        f"{len(meta['seeds'])} gust seeds as above. Beside the ISE (mean ± std over the "
        "seeds that flew): the peak pitch and peak roll (max |theta|, |phi| over the flight, "
        "the max over the seeds that flew), the saturation (fraction of steps in which the "
        "rotor demand did not fit, mean over the seeds that flew) and the diverged count. "
        f"Flight-tuned gains: {meta['flight_tuned']['note']}.",
        "",
    ]


def _gusty_table(rows, g) -> list[str]:
    rb, nh = (PLANT_LABELS[v] for v in (VARIANT, NONHOLONOMIC_VARIANT))
    lines = [
        f"### {GAIN_LABELS[g].format(mu=damped_mu_v())}, default turbulence (I_h = {TURBULENCE})",
        "",
        f"| law | W [m/s] | {rb}: ISE | peak pitch [rad] | peak roll [rad] | saturation | "
        f"diverged | {nh}: ISE | peak pitch [rad] | peak roll [rad] | saturation | diverged "
        "| ISE rigid / nonholonomic |",
        "|---:|---:|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|",
    ]
    for law in (1, 2):
        for w in SPEEDS:
            a = find_row(rows, VARIANT, g, law, w, TURBULENCE)
            b = find_row(rows, NONHOLONOMIC_VARIANT, g, law, w, TURBULENCE)
            cells = [
                f"{_ise(r)} | {_num(r, 'peak_pitch_max')} | {_num(r, 'peak_roll_max')} | "
                f"{_sat(r)} | {_div(r)}"
                for r in (a, b)
            ]
            lines.append(f"| {law} | {w:g} | {cells[0]} | {cells[1]} | {_plant_ratio(a, b)} |")
    return lines + [""]


def _calm_table(rows, gain_sets) -> list[str]:
    lines = [
        "### turbulence-free (deterministic mean wind): ISE; peak pitch; peak roll [rad]",
        "",
        "| gains | law | plant | " + " | ".join(f"W = {w:g} m/s" for w in SPEEDS) + " |",
        "|---|---:|---|" + "---|" * len(SPEEDS),
    ]
    for g in gain_sets:
        for law in (1, 2):
            for v in (VARIANT, NONHOLONOMIC_VARIANT):
                rs = [find_row(rows, v, g, law, w, 0.0) for w in SPEEDS]
                cells = [
                    f"{_ise(r)}; {_num(r, 'peak_pitch_max')}; {_num(r, 'peak_roll_max')}"
                    if r is not None and r["ise_mean"] is not None
                    else _ise(r)
                    for r in rs
                ]
                lines.append(f"| {g} | {law} | {PLANT_LABELS[v]} | " + " | ".join(cells) + " |")
    return lines


def _robust_table(robust, meta, quick) -> list[str]:
    n, grid = len(meta["seeds"]), meta["delay_grid_max"] * 1e3
    lines = [
        "",
        "### robustness of the rigid body (`Config.flight()`, `jaxquad robustness`, "
        "docs/model.md §20)",
        "",
        f"Delay margin: the largest delay d on the grid 0, 5, ..., {grid:g} ms such that no "
        "gusty flight of the group diverges at d or at any smaller grid delay (sampled "
        "control); 'none' = flights diverge already at 0 ms, '>= d' = none diverged on the "
        "walked grid"
        + (f" (**--quick walks the grid only up to {grid:g} ms**)" if quick else "")
        + ". Corners: the plant's mass (and inertias) and drag scaled, the controller "
        "keeping the nominal model (20 ms delay); cells: ISE mean over the flights that flew "
        "(x ratio to the nominal plant) [diverged count]; peak pitch, peak roll. Groups: the gusty "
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
