"""The rigid body's figures (docs/model.md §7): ``rigid_body.png`` (roll held at zero
diverges, the side-slip loop flies the same helix) and ``rigid_body_flight.png`` (one
rigid-body flight under ``Config.flight()`` with the flight-tuned gains). Each drawing
takes the file to write and returns its caption."""

from __future__ import annotations

import numpy as np

from jaxquad import plots
from jaxquad.reproduce import _flight
from jaxquad.reproduce._rows import find_row, trim
from jaxquad.reproduce._tables import cell, ratio_cell
from jaxquad.reproduce._variants import (
    DIRECTION,
    LATERAL_BANK_LIMIT,
    SPEEDS,
    TURBULENCE,
    strong_gains,
)

RIGID_HELD, RIGID_LATERAL = "rigid-body", "rigid-body-lateral"  # the variants of rigid_body.png
FLIGHT_FIGURE_WIND = 10.0  # m/s: the mean wind of rigid_body_flight.png
ROTORS = ("FL", "FR", "RL", "RR")
TURN_RATE = {"command": "chi_d_dot", "measured": "psi_dot"}  # the lateral_rate options


def _ise(tr, digits=4) -> str:
    return "diverged" if bool(tr.diverged) else f"ISE {float(tr.ise):.{digits}g} m^2"


def _rigid_series(flights) -> list:
    """||p - p_ref|| of law 1 with the paper's gains, roll held at zero (dashed, x at
    divergence) and with the side-slip loop (solid), one colour per W."""
    series = []
    for i, w in enumerate(SPEEDS):
        for variant, ls, what in ((RIGID_HELD, "--", "roll at 0"),
                                  (RIGID_LATERAL, "-", "side-slip loop")):  # fmt: skip
            kept = flights.get((variant, "paper", 1))
            if kept is None:
                continue
            tr = trim(kept[("turb", w)])
            err = np.linalg.norm(np.asarray(tr.error), axis=1)
            series.append((f"{what}, W = {w:g} m/s", tr.t, err, f"C{i}{ls}"))
            if bool(tr.diverged):
                series.append((None, tr.t[-1:], err[-1:], f"C{i}x"))
    return series


def _limit_lines(t, limit, label, style="k:") -> list:
    """Two horizontal series at +-``limit`` over ``t`` (one legend entry)."""
    span = [float(t[0]), float(t[-1])]
    return [(label, span, [limit, limit], style), (None, span, [-limit, -limit], style)]


def _bank_series(kept) -> list:
    """phi(t) of the side-slip loop at each W, and the bank limit."""
    series = []
    for i, w in enumerate(SPEEDS):
        tr = trim(kept[("turb", w)])
        series.append((f"W = {w:g} m/s", tr.t, np.asarray(tr.attitude)[:, 0], f"C{i}-"))
    t = kept[("turb", 0.0)].t
    return series + _limit_lines(t, LATERAL_BANK_LIMIT, f"bank limit ±{LATERAL_BANK_LIMIT:g} rad")


def _plan_panel(held, lateral) -> plots.Panel:
    """The helix seen from above in calm air: reference, side-slip loop, roll held at 0
    (until it diverges, the axes kept to the reference's extent)."""
    ref = np.asarray(lateral.reference)
    series = [("reference", ref[:, 0], ref[:, 1], "k--")]
    series.append((f"side-slip loop ({_ise(lateral, 3)})", *_xy(lateral), "C0-"))
    if held is not None:
        tr = trim(held)
        x, y = _xy(tr)
        series.append((f"roll at 0 ({_ise(held, 3)})", x, y, "C4-"))
        if bool(held.diverged):
            series.append((None, x[-1:], y[-1:], "C4x"))
    pad = 1.5
    lo, hi = ref[:, :2].min(axis=0) - pad, ref[:, :2].max(axis=0) + pad
    return plots.Panel(
        "law 1, paper's gains, no wind: the path from above", series, "x [m]", "y [m]",
        xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), equal=True,
    )  # fmt: skip


def _xy(tr):
    p = np.asarray(tr.position)
    return p[:, 0], p[:, 1]


def _rigid_caption(rows, meta) -> str:
    held, lat = [], []
    for w in SPEEDS:
        r = find_row(rows, RIGID_HELD, "paper", 1, w)
        if r is not None:
            held.append(f"W = {w:g}: {cell(r).replace('**', '')}")
        r = find_row(rows, RIGID_LATERAL, "paper", 1, w)
        if r is not None:
            q = ratio_cell(r, find_row(rows, "default", "paper", 1, w))
            extra = "" if q == "-" else f", x{q} the nonholonomic plant's"
            lat.append(f"W = {w:g}: {cell(r).replace('**', '')}{extra}")
    return (
        "Law 1 (eq. 8) with the paper's gains on the rigid-body plant (eqs. 20-21), default "
        "helix R = 2 m, the same gusts (seed "
        f"{meta['seeds'][0]}). Roll held at zero (dashed, variant {RIGID_HELD}): nothing "
        "removes side-slip, every turn builds lateral velocity and the loop diverges (x; "
        f"ISE over seeds: {'; '.join(held) or 'not flown'}). With the ground side-slip loop "
        f"(solid, variant {RIGID_LATERAL}: lateral = 'ground', bank limit "
        f"{LATERAL_BANK_LIMIT:g} rad, docs/model.md §7) the vehicle banks into each turn "
        f"and flies the same helix ({'; '.join(lat) or 'not flown'}). See table2.md for "
        "every gain set, law and wind speed."
    )


def rigid_body(flights, rows, meta, tag, path) -> str:
    """Roll held at zero diverges; the side-slip loop flies the same helix (law 1, paper's
    gains): position errors, the loop's bank angle, the path from above."""
    panels = [
        plots.Panel(
            "position error, paper's gains, law 1: x = divergence",
            _rigid_series(flights),
            "time [s]",
            "position error ||p - p_ref|| [m]",
            logy=True,
            legend_columns=2,
        )  # fmt: skip
    ]
    lateral = flights.get((RIGID_LATERAL, "paper", 1))
    held = flights.get((RIGID_HELD, "paper", 1))
    if lateral is not None:
        panels.append(
            plots.Panel(
                "side-slip loop: roll angle", _bank_series(lateral), "time [s]", "roll phi [rad]"
            )
        )
        panels.append(
            _plan_panel(None if held is None else held[("turb", 0.0)], lateral[("turb", 0.0)])
        )
    title = f"Rigid-body plant: roll held at zero vs the side-slip loop (coordinated turn){tag}"
    cap = _rigid_caption(rows, meta)
    plots.panels_figure(panels, title, path, cap, size=(6.5 * len(panels), 5.5))
    return cap


def _side_slip(tr):
    """(air, ground) side-slip [m/s]: l . (v - w)_xy and l . v_xy, l = (-sin psi, cos psi)."""
    psi = np.asarray(tr.attitude)[:, 2]
    lat = np.stack([-np.sin(psi), np.cos(psi)], axis=1)
    v = np.asarray(tr.velocity)[:, :2]
    air = v - np.asarray(tr.wind)[:, :2]
    return np.sum(lat * air, axis=1), np.sum(lat * v, axis=1)


def _flight_rollout(values, quick, seed):
    """One Config.flight() flight, law 2, at W = FLIGHT_FIGURE_WIND (gust ``seed``)."""
    import jax

    import jaxquad as jq

    cfg = _flight.config(2, quick)
    winds = jq.wind_batch([FLIGHT_FIGURE_WIND], [seed], direction=DIRECTION, turbulence=TURBULENCE)
    wind = jax.tree.map(lambda a: a[0], winds)
    tr = jq.rollout(strong_gains(jq.Gains.from_dict(values)), cfg, wind)
    return cfg, jax.tree.map(np.asarray, tr)


def _flight_panels(tr, cfg) -> list:
    from jaxquad._actuators import thrust_limit

    ref, p = np.asarray(tr.reference), np.asarray(tr.position)
    path = plots.Panel(
        "path from above", [("reference", ref[:, 0], ref[:, 1], "k--"),
                            ("flown", p[:, 0], p[:, 1], "C0-")],
        "x [m]", "y [m]", equal=True,
    )  # fmt: skip
    t, att = tr.t, np.asarray(tr.attitude)
    angles = plots.Panel(
        "attitude",
        [("roll phi", t, att[:, 0], "C0-"), ("pitch theta", t, att[:, 1], "C1-"),
         *_limit_lines(t, cfg.bank_limit, f"bank limit ±{cfg.bank_limit:g} rad")],
        "time [s]", "angle [rad]",
    )  # fmt: skip
    air, ground = _side_slip(tr)
    slip = plots.Panel(
        "side-slip",
        [("air: l . (v - w)_xy", t, air, "C0-"), ("ground: l . v_xy", t, ground, "C1-")],
        "time [s]", "side-slip [m/s]",
    )  # fmt: skip
    thrust = np.asarray(tr.rotor_thrust)
    t_max, hover = thrust_limit(cfg), cfg.mass * cfg.gravity / 4
    span = [float(t[0]), float(t[-1])]
    rotors = plots.Panel(
        "rotor thrusts",
        [(name, t, thrust[:, i], f"C{i}-") for i, name in enumerate(ROTORS)]
        + [(f"T_max = {t_max:.3g} N", span, [t_max, t_max], "k:"),
           (f"hover m g / 4 = {hover:.3g} N", span, [hover, hover], "0.5")],
        "time [s]", "thrust T [N]",
    )  # fmt: skip
    return [path, angles, slip, rotors]


def _flight_caption(tr, cfg, meta, seed) -> str:
    air, ground = _side_slip(tr)
    diverged = (
        f"It diverges at t = {float(tr.diverged_at):.2f} s (drawn until then)."
        if bool(tr.diverged)
        else f"ISE {float(tr.ise):.4g} m^2."
    )
    return (
        f"One flight of the flight scenario on the rigid body (Config.flight(): the air "
        f"side-slip loop, k_y = {cfg.lateral_gain:g} 1/s, r = {TURN_RATE[cfg.lateral_rate]}, "
        f"bank limit {cfg.bank_limit:g} rad; rotors, {cfg.delay * 1e3:g} ms delay), law 2, "
        f"flight-tuned gains ({meta['flight']['flight_tuned']['dir']}), default helix, mean wind "
        f"{FLIGHT_FIGURE_WIND:g} m/s along +Y with gusts (I_h = {TURBULENCE}, seed {seed}), "
        f"T = {cfg.duration:g} s. {diverged} Peak roll {float(tr.peak_roll):.3f} rad, peak "
        f"pitch {float(tr.peak_pitch):.3f} rad, saturation {100 * float(tr.saturation):.2f}% "
        f"of steps; max |air side-slip| {np.abs(air).max():.3g} m/s, max |ground side-slip| "
        f"{np.abs(ground).max():.3g} m/s. The loop feeds back the air side-slip "
        "l . (v - w)_xy (with the gusts in w), l = (-sin psi, cos psi); the ground side-slip "
        "is l . v_xy. T_max = thrust-to-weight x m g / 4 (the rotor limit)."
    )


def rigid_body_flight(meta, tag, path) -> str:
    """One rigid-body flight under Config.flight() at W = 10 m/s, law 2, flight-tuned
    gains: path, roll and pitch, side-slip (air and ground), rotor thrusts."""
    seed = meta["seeds"][0]
    values = meta["flight"]["flight_tuned"]["gains"]
    cfg, tr = _flight_rollout(values, meta["quick"], seed)
    cap = _flight_caption(tr, cfg, meta, seed)
    title = (
        f"Rigid body with the side-slip loop (Config.flight()), law 2, flight-tuned gains, "
        f"W = {FLIGHT_FIGURE_WIND:g} m/s{tag}"
    )
    plots.panels_figure(_flight_panels(trim(tr), cfg), title, path, cap, columns=2, size=(13, 10))
    return cap


def flight_figure_skip(meta) -> str | None:
    """Why rigid_body_flight.png is not drawn (the flight-tuned gains are missing), or
    None when it is."""
    flight_tuned = meta.get("flight", {}).get("flight_tuned", {})
    if flight_tuned.get("gains") is not None:
        return None
    return f"flight-tuned gains missing ({flight_tuned.get('note')})"
