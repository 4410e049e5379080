"""The flight section of the reproduction (docs/model.md §7, §17, §18, §20, §21).

It flies the flight scenario on two plants, on the same wind batch as the paper's Table II
(:func:`jaxquad.reproduce.table_winds`: W = 0, 1, 5, 10 m/s x gust seeds at the default
turbulence, plus the turbulence-free winds):

* the rigid body with the air side-slip loop, ``Config.flight()`` (it banks to cancel the
  air side-slip l . (v - w)_xy, a coordinated turn; air-relative wind, trimmed crabbed
  start, law 2 bumpless, rotors, sampled control with 20 ms delay, altitude integral):
  Table II rows with ``"variant": "flight"`` (the main rows);
* the nonholonomic idealisation, ``Config.flight(plant="nonholonomic")`` (the same preset
  on the plant that cannot side-slip): rows with ``"variant": "flight-nonholonomic"``;

each for the gain sets paper, paper-damped and flight-tuned
(``results/tuning/flight/best_gains.json``; skipped, and said so, when missing), laws 1
and 2, with ``peak_pitch_max``, ``peak_roll_max`` (0 on the nonholonomic plant),
``saturation_mean`` and ``effort_mean`` beside the ISE (over the seeds that flew); and

* robustness rows (``"variant": "flight-robustness"``, ``"plant": "rigid-body"``,
  :mod:`jaxquad.robustness`) of the rigid body for the gain sets paper, tuned (the paper
  loop's tuning) and flight-tuned: the delay margin and the four mass/drag corners (ISE,
  diverged, peak pitch and peak roll), separately over the gusty flights at W <= 5 m/s
  and at W = 10 m/s (docs/model.md §21: W = 10 is the edge of the envelope).

Every evaluation of one law and plant shares one compiled loop (the corners pass the
scaled plant as ``phys``), and the delay walk adds one compile for its whole grid (the
delay a traced argument of the loop, docs/model.md §14, §20).
``--quick`` flies :data:`QUICK_DURATION` s and walks the delay grid only up to
:data:`QUICK_MAX_DELAY`.

The second half writes the section of ``table2.md`` (:func:`flight_markdown`): the flight
scenario's Table II on the rigid body with the side-slip loop beside the nonholonomic
idealisation (ISE, peak pitch, peak roll, saturation, diverged), the turbulence-free table,
and the rigid body's robustness table (docs/model.md §20).
"""

from __future__ import annotations

import time

import numpy as np

from jaxquad.reproduce._rows import find_row, rows_of, split_batch, table_winds
from jaxquad.reproduce._tuned import flight_tuned
from jaxquad.reproduce._variants import (
    DIRECTION,
    SPEEDS,
    TURBULENCE,
    Variant,
    damped_mu_v,
    strong_gains,
)

VARIANT = "flight"  # the rigid body with the side-slip loop: Config.flight()
NONHOLONOMIC_VARIANT = "flight-nonholonomic"  # Config.flight(plant="nonholonomic")
ROBUST_VARIANT = "flight-robustness"  # robustness of the rigid body
PLANTS = {VARIANT: "rigid-body", NONHOLONOMIC_VARIANT: "nonholonomic"}
ROBUST_PLANT = "rigid-body"
TABLE_GAIN_SETS = ("paper", "paper-damped", "flight-tuned")
ROBUST_GAIN_SETS = ("paper", "tuned", "flight-tuned")
WIND_GROUPS = (("W<=5", (0.0, 1.0, 5.0)), ("W=10", (10.0,)))
QUICK_DURATION = 5.0  # s
QUICK_MAX_DELAY = 0.005  # s: --quick walks 0 and 5 ms only
EXTRA_KEYS = ("peak_pitch_max", "peak_roll_max", "saturation_mean", "effort_mean")
CONFIG_KEYS = (
    "start", "actuators", "control", "delay", "altitude_ki", "mass_scale", "drag_scale",
    "thrust_to_weight", "arm_length", "yaw_moment_ratio", "motor_time_constant",
    "lateral_gain", "lateral_drag_ff", "lateral_rate", "kp_phi", "kd_phi",
)  # fmt: skip
TITLE = (
    "the flight scenario on the rigid body with the side-slip loop (`Config.flight()`), "
    'beside the nonholonomic idealisation (`Config.flight(plant="nonholonomic")`)'
)


def config(law, quick, plant=ROBUST_PLANT):
    """``Config.flight`` for ``law`` on ``plant`` ("rigid-body": the preset itself,
    "nonholonomic": the idealisation), :data:`QUICK_DURATION` s under ``quick``."""
    import jaxquad as jq

    kw = {"duration": QUICK_DURATION} if quick else {}
    return jq.Config.flight(law=law, plant=plant, **kw)


def group_masks(seeds, speeds) -> dict:
    """{group: mask over the table_winds batch}: the gusty flights of the group's speeds."""
    n_turb = len(speeds) * len(seeds)
    out = {}
    for name, ws in WIND_GROUPS:
        m = np.zeros(n_turb + len(speeds), bool)
        for i, w in enumerate(speeds):
            if w in ws:
                m[i * len(seeds) : (i + 1) * len(seeds)] = True
        out[name] = m
    return out


def _table_rows(costs, variant, gname, law, seeds, cfg, quick, dtype) -> list[dict]:
    """Table II rows of one flight batch of ``variant`` (a key of :data:`PLANTS`), with
    the flight metrics and settings."""
    from jaxquad._summary import summarize

    var = Variant(variant, TITLE, ())
    rows = rows_of(costs, var, gname, law, seeds, cfg, quick, dtype)
    extra = [s for _, c, n in split_batch(costs, len(seeds)) for s in summarize(c, law, SPEEDS, n)]
    for r, s in zip(rows, extra, strict=True):
        r.update({k: s[k] for k in EXTRA_KEYS})
        r.update({k: getattr(cfg, k) for k in CONFIG_KEYS})
    return rows


def _robust_rows(g, gname, cfg, costs, winds, seeds, max_delay, quick, dtype) -> list[dict]:
    """The robustness rows of one gain set and law, one per wind group."""
    from jaxquad import robustness

    masks = group_masks(seeds, SPEEDS)
    known = {cfg: costs}  # the grid delay of 20 ms is the nominal flight
    walk = robustness.delay_margins(g, cfg, winds, masks, max_delay, known=known)
    corner = robustness.corner_costs(g, cfg, winds, nominal_costs=costs)
    out = []
    for name, ws in WIND_GROUPS:
        nominal, corners = robustness.corner_rows(corner, cfg.law, masks[name])
        w = walk["groups"][name]
        out.append(
            {
                "variant": ROBUST_VARIANT, "plant": cfg.plant, "lateral": cfg.lateral,
                "gains": gname, "law": cfg.law, "wind_group": name,
                "wind_speed": None,  # a group of speeds: wind_speeds
                "wind_speeds": list(ws), "turbulence": TURBULENCE, "seeds": list(seeds),
                "n_flights": w["n_flights"], "delay_margin": w["delay_margin"],
                "first_diverged_delay": w["first_diverged_delay"],
                "n_diverged_at_first": w["n_diverged"], "delays_flown": walk["delays_flown"],
                "delay_grid_max": walk["max_delay"], "nominal": nominal, "corners": corners,
                "quick": quick, "dtype": dtype, "duration": cfg.duration, "dt": cfg.dt,
            }
        )  # fmt: skip
    return out


def flight_gain_sets(gain_sets, tuning_dir):
    """(gains by name incl. flight-tuned where found, table sets, robustness sets, values,
    note)."""
    import jaxquad as jq

    values, note = flight_tuned(tuning_dir)
    gains = dict(gain_sets)
    if values is not None:
        gains["flight-tuned"] = strong_gains(jq.Gains.from_dict(values))
    table = [g for g in TABLE_GAIN_SETS if g in gains]
    robust = [g for g in ROBUST_GAIN_SETS if g in gains]
    return gains, table, robust, values, note


def run_section(gain_sets, seeds, quick, dtype, tuning_dir, say):
    """(table rows, robustness rows, meta) of the flight section. ``gain_sets``:
    the reproduction's {"paper", "paper-damped", "tuned"} Gains."""
    import jaxquad as jq
    from jaxquad import robustness
    from jaxquad._io import config_settings

    gains, table_sets, robust_sets, values, note = flight_gain_sets(gain_sets, tuning_dir)
    winds = table_winds(SPEEDS, seeds, DIRECTION)
    max_delay = QUICK_MAX_DELAY if quick else robustness.DELAY_MAX
    rows, robust, timings = [], [], []
    say(
        f"flight section: rigid body (Config.flight()) and nonholonomic plant; gains "
        f"{', '.join(table_sets)} (table), {', '.join(robust_sets)} (robustness, rigid "
        f"body); flight-tuned gains {note}"
    )
    for law in (1, 2):
        for variant, plant in PLANTS.items():
            cfg = config(law, quick, plant)
            robust_here = robust_sets if plant == ROBUST_PLANT else []
            t0 = time.perf_counter()
            for gname in dict.fromkeys([*table_sets, *robust_here]):
                g = gains[gname]
                costs = jq.evaluate(g, cfg, winds)
                if gname in table_sets:
                    rows += _table_rows(costs, variant, gname, law, seeds, cfg, quick, dtype)
                if gname in robust_here:
                    robust += _robust_rows(
                        g, gname, cfg, costs, winds, seeds, max_delay, quick, dtype
                    )
            seconds = time.perf_counter() - t0
            timings.append({"variant": variant, "law": law, "seconds": seconds})
            what = "table and robustness" if robust_here else "table"
            say(f"flight law {law}, {plant} plant: {what} in {seconds:.1f} s")
    settings = {
        v: {k: x for k, x in config_settings(config(1, quick, p)).items() if k != "law"}
        for v, p in PLANTS.items()
    }
    cfg = config(1, quick)
    meta = {
        "config": settings[VARIANT], "nonholonomic_config": settings[NONHOLONOMIC_VARIANT],
        "plants": dict(PLANTS), "robustness_plant": ROBUST_PLANT,
        "duration": cfg.duration, "dt": cfg.dt, "seeds": list(seeds),
        "table_gain_sets": table_sets, "robustness_gain_sets": robust_sets,
        "flight_tuned": {"dir": tuning_dir, "note": note, "gains": values},
        "delay_grid_max": max_delay,
        "wind_groups": {name: list(ws) for name, ws in WIND_GROUPS}, "timings": timings,
    }  # fmt: skip
    return rows, robust, meta


# --------------------------------------------------------------------------- table2.md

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
