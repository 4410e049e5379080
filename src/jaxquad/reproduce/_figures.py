"""The reproduction's figures: the data and caption of each, drawn through
:mod:`jaxquad.plots` (paper Figs. 7-11, the GA convergence, ISE vs wind speed, the straight
path in head wind, the flight envelope) and the rigid body's figures (docs/model.md §7):
``rigid_body.png`` (roll held at zero diverges, the side-slip loop flies the same helix)
and ``rigid_body_flight.png`` (one rigid-body flight under ``Config.flight()`` with the
flight-tuned gains). Each drawing writes its files into the folder ``out`` and returns
{file: caption}."""

from __future__ import annotations

import os

import numpy as np

from jaxquad import plots
from jaxquad.reproduce import _flight
from jaxquad.reproduce._claims import fmt
from jaxquad.reproduce._rows import find_row, trim
from jaxquad.reproduce._tables import cell, ratio_cell
from jaxquad.reproduce._variants import (
    DAMPING_RATIO,
    DIRECTION,
    LATERAL_BANK_LIMIT,
    PAPER_TABLE2,
    SPEEDS,
    TURBULENCE,
    damped_mu_v,
    strong_gains,
)

FIGURES = (
    "fig7.png",  # tracking errors, no wind, law 1
    "fig8.png",  # 3-D path, no wind
    "fig9.png",  # 3-D paths in wind of 1, 5, 10 m/s
    "fig10.png",  # tracking errors, law 1 vs law 2, 10 m/s
    "fig11.png",  # 3-D paths, law 1 vs law 2, 10 m/s
    "ga_convergence.png",
    "ise_vs_wind.png",
    "rigid_body.png",  # roll held at zero diverges, the side-slip loop flies the same helix
    "headwind_line.png",  # law 1 vs law 2 on a straight path in head wind (full run only)
    "rigid_body_flight.png",  # one flight under Config.flight(), W = 10, flight-tuned gains
    "envelope.png",  # path x wind speed: fraction diverged, median ISE (paper, flight gains)
)
_ISE_STYLES = {
    ("paper", 1): "C0o-",
    ("paper", 2): "C1s-",
    ("paper-damped", 2): "C4s-",
    ("tuned", 1): "C2o-",
    ("tuned", 2): "C3s-",
}
RIGID_HELD, RIGID_LATERAL = "rigid-body", "rigid-body-lateral"  # the variants of rigid_body.png
FLIGHT_FIGURE_WIND = 10.0  # m/s: the mean wind of rigid_body_flight.png
ROTORS = ("FL", "FR", "RL", "RR")
TURN_RATE = {"command": "chi_d_dot", "measured": "psi_dot"}  # the lateral_rate options


def _file(out, i) -> str:
    """The path of figure ``i`` (an index into :data:`FIGURES`, or its name)."""
    return os.path.join(out, i if isinstance(i, str) else FIGURES[i])


def _ise(tr, digits=4) -> str:
    return "diverged" if bool(tr.diverged) else f"ISE {float(tr.ise):.{digits}g} m^2"


def _base(meta) -> str:
    return (
        f"Default model, helix R = 2 m, {meta['duration']:g} s. Errors are p - p_ref and "
        "wrap(psi - chi_ref)."
    )


def _gusts(meta) -> str:
    seed = meta["seeds"][0]
    return f"{_base(meta)} Wind along +Y with gusts (I_h = {TURBULENCE}, gust seed {seed})."


def no_wind(flights, meta, tag, out) -> dict:
    """Figs. 7 and 8: law 1 with the paper's gains without wind."""
    tr = flights[("default", "paper", 1)][("turb", 0.0)]
    cap = f"Law 1 (eq. 8), paper's gains, no wind: {_ise(tr)}. {_base(meta)}"
    fl = [("law 1, paper gains", tr)]
    plots.errors_figure(fl, f"Fig. 7: tracking errors without wind, law 1{tag}", _file(out, 0), cap)
    fl = [("flown, law 1, paper gains", tr)]
    plots.paths_figure(fl, f"Fig. 8: 3-D trajectory without wind{tag}", _file(out, 1), cap)
    return {FIGURES[0]: cap, FIGURES[1]: cap}


def in_wind(flights, meta, tag, out) -> dict:
    """Fig. 9: law 1 with the paper's gains in wind of 1, 5 and 10 m/s."""
    d1p = flights[("default", "paper", 1)]
    fl = [(f"W = {w:g} m/s, {_ise(d1p[('turb', w)])}", d1p[("turb", w)]) for w in SPEEDS[1:]]
    cap = f"Law 1, paper's gains, lateral wind of mean 1, 5 and 10 m/s. {_gusts(meta)}"
    plots.paths_figure(fl, f"Fig. 9: 3-D trajectories in wind, law 1{tag}", _file(out, 2), cap)
    return {FIGURES[2]: cap}


def _divergence_text(p2, rows) -> str:
    if not bool(p2.diverged):
        return "Law 2 with the paper's gains flies here."
    med = find_row(rows, gains="paper", law=2, w=10.0)["diverged_at_median"]
    return (
        f"Law 2 with the paper's gains diverges (t = {float(p2.diverged_at):.2f} s on this "
        f"flight, median over seeds {fmt(med)} s; its designed error dynamics have damping "
        "ratio 0.11), so law 2 is shown with the paper's gains but mu_v raised to "
        f"{damped_mu_v():.3g} (damping ratio {DAMPING_RATIO}) and with the tuned gains (one set "
        "for both laws, law 1 shown with it too)."
    )


def law1_vs_law2(flights, rows, meta, tag, out) -> dict:
    """Figs. 10 and 11: law 1 vs law 2 in wind of 10 m/s."""
    w = 10.0
    law1 = flights[("default", "paper", 1)][("turb", w)]
    p2 = flights[("default", "paper", 2)][("turb", w)]
    fl = [(f"law 1, paper gains, {_ise(law1)}", law1)]
    if not bool(p2.diverged):
        fl.append((f"law 2, paper gains, {_ise(p2)}", p2))
    for label, key in (
        ("law 2, paper gains + damping", ("default", "paper-damped", 2)),
        ("law 1, tuned gains", ("default", "tuned", 1)),
        ("law 2, tuned gains", ("default", "tuned", 2)),
    ):
        tr = flights[key][("turb", w)]
        fl.append((f"{label}, {_ise(tr)}", trim(tr)))
    cap = f"Wind of mean 10 m/s. {_divergence_text(p2, rows)} {_gusts(meta)}"
    plots.errors_figure(
        fl, f"Fig. 10: tracking errors, law 1 vs law 2, wind 10 m/s{tag}", _file(out, 3), cap
    )
    plots.paths_figure(
        fl, f"Fig. 11: 3-D trajectories, law 1 vs law 2, wind 10 m/s{tag}", _file(out, 4), cap
    )
    return {FIGURES[3]: cap, FIGURES[4]: cap}


def _convergence_caption(info, laws) -> str:
    import jaxquad as jq

    s, penalty = info["summary"] or {}, jq.Config().penalty
    kept = f" Kept: {s['kept']} (J = {s['objective_final']:.4g} m^2)." if "kept" in s else ""
    paper = s.get("objective_paper")
    if paper is not None:
        n_flights = s.get("train_winds", 1) * len(s.get("laws", (1, 2)))
        why = ": flights diverge with them (penalty)" if paper * n_flights >= penalty else ""
        kept += f" The paper's gains score J = {paper:.4g} m^2{why}."
    return (
        f"J averages the ISE of {laws} over the job's training winds (mean speeds x training "
        f"gust seeds); a diverged flight costs the penalty {penalty:g} m^2 (median curve "
        f"jumps).{kept} Data: {info['dir']}/history.csv, refine.csv."
    )


def convergence(info, tag, out) -> dict:
    """The tuning job's GA convergence (``history.csv``, ``refine.csv``)."""
    s = info["summary"] or {}
    laws = s.get("laws", [1, 2])
    both = len(laws) == 2
    cap = _convergence_caption(info, "laws 1 and 2" if both else f"law {laws[0]}")
    title = (
        f"GA convergence, tuning job '{s.get('job', 'paper')}' "
        f"(one gain set, {'both laws' if both else f'law {laws[0]}'}){tag}"
    )
    paper = s.get("objective_paper")
    plots.convergence_figure(
        info["history"], info["refine"], _file(out, 5), title,
        "J = mean ISE over training winds [m^2]",
        reference=None if paper is None else ("paper's gains", paper), caption=cap,
    )  # fmt: skip
    return {FIGURES[5]: cap}


def _ise_series(rows, variant, notes) -> list:
    ws = np.asarray(SPEEDS)
    series = [
        (f"paper's Table II, law {law}", ws, [PAPER_TABLE2[law][w] for w in SPEEDS], f"k{mk}--")
        for law, mk in ((1, "o"), (2, "s"))
    ]
    for (g, law), style in _ISE_STYLES.items():
        rs = [find_row(rows, variant, g, law, w) for w in SPEEDS]
        ok = np.asarray([r is not None and r["ise_mean"] is not None for r in rs])
        if ok.any():
            y = np.asarray([r["ise_mean"] for r, k in zip(rs, ok, strict=True) if k])
            e = np.asarray([r["ise_std"] for r, k in zip(rs, ok, strict=True) if k])
            low = np.minimum(e, 0.9 * y)  # a log axis: clip the bar at 10% of the mean
            series.append((f"ours, law {law}, {g} gains", ws[ok], y, style, [low, e]))
        bad = [f"{w:g}" for w, k in zip(SPEEDS, ok, strict=True) if not k]
        if bad:
            notes.append(
                f"{variant}: law {law}, {g} gains diverged at W = {', '.join(bad)} m/s (not drawn)"
            )
    return series


def ise_vs_wind(rows, meta, tag, out) -> dict:
    """ISE vs mean wind speed: the paper's Table II and ours (helix; line in head wind)."""
    cases = [("default", "default helix, lateral wind")]
    if find_row(rows, "line-headwind", "paper", 1, 0.0) is not None:
        cases.append(("line-headwind", "straight path, head wind"))
    notes = []
    panels = [
        plots.Panel(f"{variant}: {label}", _ise_series(rows, variant, notes),
                    "mean wind speed W [m/s]", "ISE [m^2]", logy=True)
        for variant, label in cases
    ]  # fmt: skip
    cap = (
        f"Ours: mean ± std over {len(meta['seeds'])} gust seeds of the flights that flew "
        f"(I_h = {TURBULENCE}; lower bars clipped at 10% of the mean on the log axis). The "
        "paper's trajectory and wind are unknown; its values are "
        "drawn on both panels for the pattern. " + ("; ".join(notes) + "." if notes else "")
    )
    title = f"ISE vs wind speed: the paper's Table II and ours{tag}"
    size = (7.5 * len(panels), 5.5)
    plots.panels_figure(panels, title, _file(out, 6), cap, size=size)
    return {FIGURES[6]: cap}


def headwind(flights, tag, out) -> dict:
    """Law 1 vs law 2 on the straight path with a 10 m/s head wind, without gusts."""
    fl = []
    for label, key in (
        ("law 1, paper gains", ("line-headwind", "paper", 1)),
        ("law 2, paper gains + damping", ("line-headwind", "paper-damped", 2)),
        ("law 1, tuned gains", ("line-headwind", "tuned", 1)),
        ("law 2, tuned gains", ("line-headwind", "tuned", 2)),
    ):
        tr = flights[key][("calm", 10.0)]
        fl.append((f"{label}, {_ise(tr, 3)}", trim(tr)))
    cap = (
        "Straight path along +X at 1 m/s, head wind of 10 m/s (beta_w = pi) without gusts: a "
        "constant disturbance along the heading. Law 1 keeps a constant along-track lag; law "
        "2's integral of the error cancels it. Law 2 with the paper's own mu_v = 0.5 flies "
        "here but oscillates (see table2.md, variant line-headwind)."
    )
    plots.errors_figure(
        fl, f"Straight path, head wind 10 m/s: law 1 vs law 2{tag}", _file(out, 8), cap
    )
    return {FIGURES[8]: cap}


# --------------------------------------------------------------------------- rigid body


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


def rigid_body(flights, rows, meta, tag, out) -> dict:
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
    plots.panels_figure(panels, title, _file(out, 7), cap, size=(6.5 * len(panels), 5.5))
    return {FIGURES[7]: cap}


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


def rigid_body_flight(meta, tag, out) -> dict:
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
    plots.panels_figure(
        _flight_panels(trim(tr), cfg), title, _file(out, 9), cap, columns=2, size=(13, 10)
    )
    return {FIGURES[9]: cap}


def flight_figure_skip(meta) -> str | None:
    """Why rigid_body_flight.png is not drawn (the flight-tuned gains are missing), or
    None when it is."""
    flight_tuned = meta.get("flight", {}).get("flight_tuned", {})
    if flight_tuned.get("gains") is not None:
        return None
    return f"flight-tuned gains missing ({flight_tuned.get('note')})"


def envelope(meta, tag, out) -> dict:
    """envelope.png from ``meta["envelope"]`` (:mod:`jaxquad.reproduce._envelope`)."""
    env = meta["envelope"]
    reports = [(f"{r['title']}{tag}", r["report"]) for r in env["reports"]]
    caption = (
        f"The flight envelope (docs/model.md §21): {len(env['seeds'])} gust seeds "
        f"({env['seeds'][0]}-{env['seeds'][-1]}) per mean wind speed, I_h = {TURBULENCE:g}. "
        "Colour: fraction of flights diverged; numbers: median ISE [m^2] of the flights that "
        "flew; blue bar: the largest speed up to which no flight diverged."
    )
    plots.envelope_figure(reports, os.path.join(out, "envelope.png"), caption)
    return {"envelope.png": caption}


def make_figures(out, flights, rows, tuned_info, meta, say) -> dict:
    """Every PNG into ``out``; returns {file: caption}. A figure whose data is missing is
    skipped, and said so (``meta["figures_skipped"]``: {file: why})."""
    plots.pyplot()  # matplotlib missing: an ImportError before any figure
    tag = " [QUICK smoke run]" if meta["quick"] else ""
    drawings = [
        lambda: no_wind(flights, meta, tag, out),
        lambda: in_wind(flights, meta, tag, out),
        lambda: law1_vs_law2(flights, rows, meta, tag, out),
        lambda: convergence(tuned_info, tag, out),
        lambda: ise_vs_wind(rows, meta, tag, out),
        lambda: envelope(meta, tag, out),
    ]
    skipped = {}
    if any((v, "paper", 1) in flights for v in (RIGID_HELD, RIGID_LATERAL)):
        drawings.append(lambda: rigid_body(flights, rows, meta, tag, out))
    if ("line-headwind", "paper", 1) in flights:
        drawings.append(lambda: headwind(flights, tag, out))
    why = flight_figure_skip(meta)
    if why is None:
        drawings.append(lambda: rigid_body_flight(meta, tag, out))
    else:
        skipped["rigid_body_flight.png"] = why
    notes = {}
    for draw in drawings:
        for name, caption in draw().items():
            notes[name] = caption
            say(f"wrote {os.path.join(out, name)}")
    for name, why in skipped.items():
        say(f"skipped {name}: {why}")
    meta["figures_skipped"] = skipped
    return notes
