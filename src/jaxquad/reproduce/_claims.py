"""The paper's qualitative claims, each checked against the Table II rows and the
steady-state errors (default model and default turbulence unless a claim says otherwise).

:data:`CLAIMS` lists one function per claim (a claim made for several cases appears once
per case); each takes the :class:`Facts` and returns its entry (claim, source, criterion,
reproduced, evidence) or None where the rows it needs were not flown.
"""

from __future__ import annotations

from functools import partial

from jaxquad.reproduce._rows import find_row
from jaxquad.reproduce._variants import LATERAL_BANK_LIMIT, PAPER_TABLE2, SPEEDS

CLAIM_KEYS = ("claim", "source", "criterion", "reproduced", "evidence")
LAW2_CASES = (
    ("default", "paper-damped"),
    ("default", "tuned"),
    ("line-headwind", "paper-damped"),
    ("line-headwind", "tuned"),
)
CASE_TEXT = {
    "default": "on the default helix with lateral wind",
    "line-headwind": "on a straight path with head wind",
    "paper-damped": "the paper's gains with law 2's mu_v raised to a damping ratio of 0.7",
    "tuned": "the tuned gains (one set for both laws)",
}
PAPER_ISE_0 = PAPER_TABLE2[1][0.0]  # law 1 without wind
LATERAL_ISE_FACTOR = 1.2  # rigid body with the side-slip loop vs the nonholonomic plant


def fmt(v, digits=3) -> str:
    return "diverged" if v is None else f"{v:.{digits}g}"


def ratio(a, b):
    return None if a is None or b is None else a / b


def _ise_text(r) -> str:
    if r is None:
        return "n/a"
    if r["ise_mean"] is None:
        return f"diverged ({r['n_diverged']}/{r['n_seeds']})"
    extra = f", {r['n_diverged']}/{r['n_seeds']} diverged" if r["n_diverged"] else ""
    return f"{r['ise_mean']:.3g}{extra}"


class Facts:
    """Look-ups over the rows (default turbulence) and the steady-state errors."""

    def __init__(self, rows, steady):
        self.rows, self.steady = rows, steady

    def row(self, g, law, w, variant="default"):
        return find_row(self.rows, variant, g, law, w)

    def ise(self, g, law, w, variant="default"):
        r = self.row(g, law, w, variant)
        return None if r is None else r["ise_mean"]

    def ises(self, g, law, variant="default") -> list:
        return [self.ise(g, law, w, variant) for w in SPEEDS]

    def ss(self, g, law, w, variant="default"):
        for s in self.steady:
            if (s["variant"], s["gains"], s["law"], s["wind_speed"]) == (variant, g, law, w):
                return s["mean_planar_error_last_third"]
        return None

    def series(self, g, law, variant="default") -> str:
        return ", ".join(f"W={w:g}: {_ise_text(self.row(g, law, w, variant))}" for w in SPEEDS)

    def flies_all(self, g, law, variant="default") -> bool:
        rs = [self.row(g, law, w, variant) for w in SPEEDS]
        return all(r is not None and r["n_diverged"] == 0 for r in rs)

    def has_case(self, variant, g) -> bool:
        return self.row(g, 2, 0.0, variant) is not None


def _entry(claim, source, criterion, ok, evidence) -> dict:
    return dict(zip(CLAIM_KEYS, (claim, source, criterion, bool(ok), evidence), strict=True))


def law1_tracks_without_wind(f: Facts) -> dict:
    p0 = f.ise("paper", 1, 0.0)
    return _entry(
        "Law 1 with the paper's gains tracks the reference well without wind",
        "Sec. V, Figs. 7-8",
        f"law-1 ISE at W = 0 flies and is within a factor 3 of the paper's {PAPER_ISE_0} m^2",
        p0 is not None and 1 / 3 <= p0 / PAPER_ISE_0 <= 3,
        f"law 1, paper gains, W = 0: ISE {fmt(p0)} m^2 (paper {PAPER_ISE_0}); steady-state "
        f"planar error {fmt(f.ss('paper', 1, 0.0))} m",
    )


def law1_error_grows_with_wind(f: Facts) -> dict:
    p1 = f.ises("paper", 1)
    mono = all(v is not None for v in p1) and all(a < b for a, b in zip(p1, p1[1:], strict=False))
    ss0, ss10 = f.ss("paper", 1, 0.0), f.ss("paper", 1, 10.0)
    return _entry(
        "Law 1's deviation grows with the wind speed and leaves a clear steady-state error",
        "Sec. V, Fig. 9, Table II",
        "law-1 ISE (paper gains) increases strictly with W, and the turbulence-free "
        "steady-state planar error at 10 m/s exceeds 5x the one at 0 m/s",
        mono and ss0 is not None and ss10 is not None and ss10 > 5 * ss0,
        f"law 1, paper gains: {f.series('paper', 1)}; ISE(10)/ISE(0) = "
        f"{fmt(ratio(p1[3], p1[0]))} (paper 9.97); steady-state planar error "
        f"{fmt(ss0)} m at 0 m/s, {fmt(ss10)} m at 10 m/s",
    )


def law2_flies_with_paper_gains(f: Facts) -> dict:
    r10 = f.row("paper", 2, 10.0) or {}
    p2, p1 = f.ise("paper", 2, 10.0), f.ise("paper", 1, 10.0)
    return _entry(
        "Law 2 with the same (paper's) gains flies and reduces the error in wind",
        "Sec. V, Figs. 10-11 ('the same controller and guidance law parameters are used')",
        "law 2 with the paper's gains flies every seed at every W, with a lower ISE than "
        "law 1 at 10 m/s",
        f.flies_all("paper", 2) and p2 < p1,
        f"law 2, paper gains: {f.series('paper', 2)}; median divergence time at 10 m/s "
        f"{fmt(r10.get('diverged_at_median'))} s",
    )


def law2_beats_law1(f: Facts, variant, g) -> dict | None:
    if not f.has_case(variant, g):
        return None
    a, b = f.ises(g, 1, variant), f.ises(g, 2, variant)
    return _entry(
        f"Law 2 (integral action) beats law 1 in wind, {CASE_TEXT[variant]}, with {CASE_TEXT[g]}",
        "Sec. V, Figs. 10-11, Table II, Conclusion",
        "every flight flies and law-2 ISE < law-1 ISE at W = 5 and 10 m/s",
        f.flies_all(g, 1, variant) and f.flies_all(g, 2, variant) and b[2] < a[2] and b[3] < a[3],
        f"variant {variant}, {g} gains: law 1: {f.series(g, 1, variant)}; law 2: "
        f"{f.series(g, 2, variant)}; law 1 / law 2 at 10 m/s {fmt(ratio(a[3], b[3]))} "
        "(paper 4.63)",
    )


def _growth(v):
    return None if v[0] is None or v[3] is None else v[3] - v[0]


def law2_removes_wind_effect(f: Facts, variant, g) -> dict | None:
    if not f.has_case(variant, g):
        return None
    g1, g2 = _growth(f.ises(g, 1, variant)), _growth(f.ises(g, 2, variant))
    return _entry(
        f"Law 2 removes most of the wind's effect on the error, {CASE_TEXT[variant]}, with "
        f"{CASE_TEXT[g]}",
        "Table II (ISE growth from 0 to 10 m/s: law 1 +0.0394, law 2 +0.00506 m^2)",
        "law 2's ISE growth from W = 0 to 10 m/s is below half of law 1's",
        g1 is not None and g2 is not None and g2 < 0.5 * g1,
        f"variant {variant}, {g} gains: ISE growth law 1 {fmt(g1)}, law 2 {fmt(g2)} m^2",
    )


def law2_cancels_steady_error(f: Facts, variant, g) -> dict | None:
    flown = {(s["variant"], s["gains"]) for s in f.steady}
    if not f.has_case(variant, g) or (variant, g) not in flown:  # no time series
        return None
    s1, s2 = f.ss(g, 1, 10.0, variant), f.ss(g, 2, 10.0, variant)
    return _entry(
        f"Law 2's integral action cancels the steady-state error, {CASE_TEXT[variant]}, with "
        f"{CASE_TEXT[g]}",
        "Sec. III-B ('cancel the steady-state errors'), Figs. 10-11",
        "turbulence-free flight at 10 m/s: law 2's mean planar error over the last third "
        "is below 0.2x law 1's",
        s1 is not None and s2 is not None and s2 < 0.2 * s1,
        f"variant {variant}, {g} gains, W = 10 m/s without gusts: law 1 {fmt(s1)} m, law 2 "
        f"{fmt(s2)} m",
    )


def laws_alike_without_wind(f: Facts) -> dict:
    t1, t2 = f.ise("tuned", 1, 0.0), f.ise("tuned", 2, 0.0)
    r0 = ratio(t1, t2)
    damped = ratio(f.ise("paper-damped", 1, 0.0), f.ise("paper-damped", 2, 0.0))
    return _entry(
        "Without wind law 1 performs about as well as law 2",
        "Sec. V ('the first law leads to quite similar performance in the ideal case')",
        "with the tuned gains, law 1 / law 2 ISE at W = 0 lies in [0.8, 1.25] (paper 0.998)",
        r0 is not None and 0.8 <= r0 <= 1.25,
        f"tuned gains, W = 0: law 1 {fmt(t1)}, law 2 {fmt(t2)} m^2, ratio {fmt(r0)}; "
        f"paper-damped gains: ratio {fmt(damped)}",
    )


def _within_factor_2(values, law) -> bool:
    return all(
        v is not None and 0.5 <= v / PAPER_TABLE2[law][w] <= 2
        for v, w in zip(values, SPEEDS, strict=True)
    )


def _over_paper(values, law) -> str:
    pairs = zip(values, SPEEDS, strict=True)
    return ", ".join(f"W={w:g}: {fmt(ratio(v, PAPER_TABLE2[law][w]))}" for v, w in pairs)


def table2_law1(f: Facts) -> dict:
    p1 = f.ises("paper", 1)
    return _entry(
        "Table II's law-1 numbers",
        "Table II",
        "law-1 ISE with the paper's gains within a factor 2 of the paper at every W",
        _within_factor_2(p1, 1),
        "ours / paper: " + _over_paper(p1, 1),
    )


def table2_law2(f: Facts) -> dict:
    return _entry(
        "Table II's law-2 numbers",
        "Table II",
        "law-2 ISE with the paper's gains within a factor 2 of the paper at every W",
        _within_factor_2(f.ises("paper", 2), 2),
        f"law 2, paper gains: {f.series('paper', 2)}; ours / paper with the paper-damped gains: "
        f"{_over_paper(f.ises('paper-damped', 2), 2)}; with the tuned gains: "
        f"{_over_paper(f.ises('tuned', 2), 2)}",
    )


def printed_ii_tracks(f: Facts) -> dict | None:
    if f.row("paper", 1, 0.0, "ii-paper-form") is None:
        return None
    q = f.ise("paper", 1, 0.0, "ii-paper-form")
    return _entry(
        "The I&I flight controller as printed (eq. 40) tracks well",
        "Sec. IV-C eq. 40, Sec. VI ('globally exhibits good performance')",
        "law 1, paper's gains, printed eq. 40 (variant ii-paper-form): ISE at W = 0 within "
        f"a factor 3 of the paper's {PAPER_ISE_0} m^2",
        q is not None and 1 / 3 <= q / PAPER_ISE_0 <= 3,
        f"printed eq. 40: {f.series('paper', 1, 'ii-paper-form')}; derived form (default): "
        f"{f.series('paper', 1)}",
    )


def _counts(f: Facts, variant) -> str:
    rs = [(w, f.row("paper", 1, w, variant)) for w in SPEEDS]
    return ", ".join(f"W={w:g}: {r['n_diverged']}/{r['n_seeds']}" for w, r in rs if r)


def rigid_body_flies_with_side_slip_loop(f: Facts) -> dict | None:
    """The 6-DOF plant flies the paper's loop like the nonholonomic plant only when a
    side-slip loop banks it (variant rigid-body-lateral); roll held at zero (variant
    rigid-body, the paper's "rolling angle forced to the origin") diverges."""
    lat, held = "rigid-body-lateral", "rigid-body"
    if f.row("paper", 1, 0.0, lat) is None or f.row("paper", 1, 0.0, held) is None:
        return None
    a, b = f.ises("paper", 1, lat), f.ises("paper", 1)
    ratios = [ratio(x, y) for x, y in zip(a, b, strict=True)]
    close = all(q is not None and q <= LATERAL_ISE_FACTOR for q in ratios)
    rows = [f.row("paper", 1, w, held) for w in SPEEDS]
    held_diverges = all(r is not None and 2 * r["n_diverged"] >= r["n_seeds"] for r in rows)
    return _entry(
        "The rigid body (eqs. 20-21) flies the paper's loop like a nonholonomic vehicle only "
        "with a side-slip loop (a coordinated turn); with the rolling angle forced to the "
        "origin it diverges",
        "Title and Sec. IV ('like nonholonomic vehicles'; eqs. 20-21 'with the rolling angle "
        "forced to the origin'); docs/model.md §7",
        "law 1, paper's gains: with the ground side-slip loop (lateral = 'ground', bank limit "
        f"{LATERAL_BANK_LIMIT:g} rad, variant {lat}) no flight diverges at any W and the ISE "
        f"mean is <= {LATERAL_ISE_FACTOR:g}x the nonholonomic plant's (variant default) at "
        f"every W; with roll held at zero (variant {held}) at least half of the flights "
        "diverge at every W",
        f.flies_all("paper", 1, lat) and close and held_diverges,
        f"side-slip loop: {f.series('paper', 1, lat)}; / nonholonomic: "
        + ", ".join(f"W={w:g}: {fmt(q)}" for w, q in zip(SPEEDS, ratios, strict=True))
        + f"; roll held at zero, diverged: {_counts(f, held)}",
    )


def _per_case(claim):
    return [partial(claim, variant=v, g=g) for v, g in LAW2_CASES]


CLAIMS = (
    law1_tracks_without_wind,
    law1_error_grows_with_wind,
    law2_flies_with_paper_gains,
    *_per_case(law2_beats_law1),
    *_per_case(law2_removes_wind_effect),
    *_per_case(law2_cancels_steady_error),
    laws_alike_without_wind,
    table2_law1,
    table2_law2,
    printed_ii_tracks,
    rigid_body_flies_with_side_slip_loop,
)


def check_claims(rows, steady) -> list[dict]:
    """Every claim of :data:`CLAIMS` that the rows allow checking, in order."""
    facts = Facts(rows, steady)
    return [c for c in (claim(facts) for claim in CLAIMS) if c is not None]
