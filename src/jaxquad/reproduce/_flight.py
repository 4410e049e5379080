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
"""

from __future__ import annotations

import time

import numpy as np

from jaxquad.reproduce._rows import rows_of, split_batch, table_winds
from jaxquad.reproduce._tuned import flight_tuned
from jaxquad.reproduce._variants import DIRECTION, SPEEDS, TURBULENCE, Variant, strong_gains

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
