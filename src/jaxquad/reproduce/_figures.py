"""The reproduction's figures: the data and caption of each, drawn through
:mod:`jaxquad.plots` (paper Figs. 7-11, the GA convergence, ISE vs wind speed, the
rigid-body plant with roll held at zero and with the side-slip loop, the straight path in
head wind, one rigid-body flight of the flight scenario: :mod:`._rigid_figures`)."""

from __future__ import annotations

import os

import numpy as np

from jaxquad import plots
from jaxquad.reproduce import _rigid_figures as rigid
from jaxquad.reproduce._claims import fmt
from jaxquad.reproduce._rows import find_row, trim
from jaxquad.reproduce._variants import (
    DAMPING_RATIO,
    PAPER_TABLE2,
    SPEEDS,
    TURBULENCE,
    damped_mu_v,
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


def _rigid_body(flights, rows, meta, tag, out) -> dict:
    name = "rigid_body.png"
    return {name: rigid.rigid_body(flights, rows, meta, tag, _file(out, name))}


def _rigid_body_flight(meta, tag, out) -> dict:
    name = "rigid_body_flight.png"
    return {name: rigid.rigid_body_flight(meta, tag, _file(out, name))}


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
    if any((v, "paper", 1) in flights for v in (rigid.RIGID_HELD, rigid.RIGID_LATERAL)):
        drawings.append(lambda: _rigid_body(flights, rows, meta, tag, out))
    if ("line-headwind", "paper", 1) in flights:
        drawings.append(lambda: headwind(flights, tag, out))
    why = rigid.flight_figure_skip(meta)
    if why is None:
        drawings.append(lambda: _rigid_body_flight(meta, tag, out))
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
