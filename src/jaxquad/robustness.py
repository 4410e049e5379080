"""Robustness of a gain set (``jaxquad robustness``; docs/model.md §20).

Per law:

* **delay margin** [s]: the largest d on the grid 0, 5, 10, ..., 100 ms such that no
  flight of the wind batch diverges at d or at any smaller grid delay, flown with
  ``control = "sampled"`` (forced) and delay d. The whole grid flies one compiled loop:
  the Config's delay set to the grid's top sizes the delay line, and each grid delay is
  the loop's traced delay argument (``jaxquad.evaluate(..., delay=d)``, docs/model.md
  §14). The grid is walked upward, one evaluation of the wind batch per delay, and the
  walk stops at the first delay where some flight diverges. ``None`` means that flights
  diverge already at d = 0 (sampled control without delay): there is no margin. A margin
  equal to the top of the walked grid (100 ms unless ``max_delay`` says otherwise) means
  that no flight diverged on the whole grid: the true margin is at least that.
* **corners**: the plant's mass (and inertias) x 0.8 or 1.2 and drag x 0.6 or 1.6, the
  controller keeping the nominal values (model mismatch, docs/model.md §15), each with the
  ISE mean over the flights that flew, the count of diverged flights, the peak pitch and
  peak roll (max over the flights that flew) and the ratio of its ISE mean to the nominal plant's.

The library functions raise ``ValueError`` on bad input and print nothing. Evaluation is
:func:`jaxquad.evaluate` on a :func:`jaxquad.wind_batch`; summaries are
:func:`jaxquad._summary.summarize` over the pooled flights. The corners fly the same
compiled evaluation as the nominal plant: the scaled plant is passed as ``phys``
(:func:`jaxquad.scaled_physical`), which is what ``Config.replace(mass_scale=...,
drag_scale=...)`` flies; :func:`assess` flies them on the delay walk's loop at the
Config's delay when that loop holds it (sampled control), so one law is one compile.

Each evaluation flies the wind batch alone, as ``evaluate(gains, Config with delay d,
winds)`` does, and gives bitwise its costs (tests/test_delay_line.py). The grid is not
folded into one larger batch: XLA:CPU's vectorised kernels give a flight's costs that
differ in the last bits (float32 and float64 alike) with its place in the batch (a vector
lane or the loop's remainder), so a larger batch would change the reported numbers; the
walk's cost is one run of the wind batch per grid delay walked.
"""

from __future__ import annotations

import math

import numpy as np

from jaxquad._config import LAWS

DELAY_STEP = 0.005  # s: the grid step (5 ms)
DELAY_MAX = 0.1  # s: the top of the grid (100 ms)
MASS_SCALES = (0.8, 1.2)
DRAG_SCALES = (0.6, 1.6)
CORNERS = tuple((m, d) for m in MASS_SCALES for d in DRAG_SCALES)
ROW_FIELDS = (
    "mass_scale", "drag_scale", "ise_mean", "n_diverged", "peak_pitch_max", "peak_roll_max",
    "ratio_to_nominal",
)  # fmt: skip
REPORT_FIELDS = ("law", "delay_margin", "nominal", "corners")

# --------------------------------------------------------------------------- input checks


def check_laws(laws, where: str) -> tuple:
    """``laws`` as a tuple, checked: non-empty, each one of :data:`jaxquad._config.LAWS`.

    Args:
        laws: the guidance laws asked for.
        where: the caller's name, which the error names (``"{where}.laws"``).

    Returns:
        ``tuple(laws)``.

    Raises:
        ValueError: for no laws or a law that is not one of ``LAWS``.
    """
    laws = tuple(laws)
    if not laws or any(law not in LAWS for law in laws):
        accepted = " and/or ".join(str(law) for law in LAWS)
        raise ValueError(f"{where}.laws: accepted {accepted}, got {list(laws)}")
    return laws


def first_failure(grid, ok):
    """Walk ``grid`` upward to its first failure: the rule of the delay margin
    (docs/model.md §20) and of the envelope's limits (§21).

    Args:
        grid: the values, in the order walked (ascending).
        ok: value -> bool, called in order and never past the first value where it is
            false (so it may fly that value's flights when called).

    Returns:
        (last, failed): ``failed`` the first value where ``ok`` is false (None if there
        is none) and ``last`` the value before it (None if the first value fails, the
        last value if none does).
    """
    last = None
    for v in grid:
        if not ok(v):
            return last, v
        last = v
    return last, None


def _check_number(name, value, minimum=0.0):
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"robustness.{name}: must be a number, got {value!r}")
    if not math.isfinite(value) or value < minimum:
        raise ValueError(f"robustness.{name}: must be finite and >= {minimum:g}, got {value!r}")


def delay_grid(dt: float, max_delay: float = DELAY_MAX) -> tuple[float, ...]:
    """The grid delays 0, 5, 10, ... ms up to ``max_delay`` (inclusive).

    Args:
        dt: the RK4 step [s]; it must divide the grid step of 5 ms, so that each grid
            delay is a whole number of steps.
        max_delay: the top of the grid [s], >= 0 (default :data:`DELAY_MAX`, 100 ms).

    Returns:
        The delays [s], as floats, ascending from 0.

    Raises:
        ValueError: naming ``dt`` when it is not a positive number dividing 5 ms (e.g.
            dt = 0.01 s), or for a negative or non-finite ``max_delay``.
    """
    _check_number("dt", dt)
    if dt <= 0:
        raise ValueError(f"robustness.dt: must be > 0, got {dt!r}")
    steps = DELAY_STEP / dt
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
        raise ValueError(
            f"robustness: dt = {dt:g} s does not divide the delay grid step of "
            f"{DELAY_STEP * 1e3:g} ms (every grid delay must be a multiple of dt; use e.g. "
            "dt = 0.005 or 0.0025 s)"
        )
    _check_number("max_delay", max_delay)
    n = math.floor(max_delay / DELAY_STEP + 1e-9)
    return tuple(k * 5 / 1000 for k in range(n + 1))


def _n_flights(winds) -> int:
    from jaxquad._wind import check_wind

    shape = check_wind(winds)
    return int(np.prod(shape)) if shape else 1


def _groups(groups, n):
    """{name: boolean mask over the flattened wind batch}; None: one group of every flight."""
    if groups is None:
        return {"all": np.ones(n, bool)}
    if not isinstance(groups, dict) or not groups:
        raise ValueError("robustness.groups: must be a non-empty mapping of name to mask")
    out = {}
    for name, mask in groups.items():
        m = np.asarray(mask)
        if m.dtype != bool or m.shape != (n,):
            raise ValueError(
                f"robustness.groups[{name!r}]: must be a boolean mask of shape ({n},) over the "
                f"flattened wind batch, got dtype {m.dtype} shape {m.shape}"
            )
        if not m.any():
            raise ValueError(f"robustness.groups[{name!r}]: selects no flight")
        out[name] = m
    return out


def _check_nominal_plant(config):
    if config.mass_scale != 1 or config.drag_scale != 1:
        raise ValueError(
            "robustness: the corners set the plant's mass_scale and drag_scale themselves; "
            f"leave them at 1 (got mass_scale = {config.mass_scale:g}, drag_scale = "
            f"{config.drag_scale:g})"
        )


def _flat(costs):
    """Costs as NumPy with one flat flight axis."""
    import jax

    return jax.tree.map(lambda a: np.asarray(a).reshape(-1), costs)


# --------------------------------------------------------------------------- delay margin


def delay_config(config, delay: float):
    """``config`` flown with sampled control and ``delay`` [s]."""
    return config.replace(control="sampled", delay=delay)


def delay_line(config, max_delay: float = DELAY_MAX):
    """The loop that flies every delay of :func:`delay_grid`: ``config`` with sampled
    control and the delay line sized by the grid's top (docs/model.md §14)."""
    return delay_config(config, delay_grid(config.dt, max_delay)[-1])


def delay_margins(
    gains, config, winds, groups=None, max_delay: float = DELAY_MAX, known=None
) -> dict:
    """The delay margin of each group of flights (sampled control forced).

    Walks :func:`delay_grid` upward for each group (:func:`first_failure`), flying each
    grid delay once for all groups (one :func:`jaxquad.evaluate`, all on one compiled
    loop: :func:`delay_line`, the delay a traced argument), so that no delay above the
    last group's first divergence is flown.

    Args:
        gains: the gain set (scalar :class:`jaxquad.Gains`).
        config: the scenario; its ``control`` and ``delay`` are replaced per grid delay.
        winds: the wind batch (:class:`jaxquad.Wind`).
        groups: {name: boolean mask (n,) over the flattened wind batch of n flights}
            (default: one group "all" of every flight).
        max_delay: the top of the grid [s] (default 100 ms).
        known: {Config: Costs} of these gains on these winds already evaluated (a grid
            delay whose :func:`delay_config` is a key is not flown again).

    Returns:
        ``{"delays_flown": [...], "max_delay": top of the grid, "groups": {name:
        {"delay_margin", "first_diverged_delay", "n_diverged", "n_flights"}}}`` (delays
        in s): ``delay_margin`` is the last grid delay before the group's first
        divergence (None if it diverges at 0), ``first_diverged_delay`` that delay (None
        if none diverged on the grid, and then ``delay_margin`` is the grid's top) and
        ``n_diverged`` the count of the group's diverged flights there (0 if none).

    Raises:
        ValueError: for a bad grid (:func:`delay_grid`), a bad wind, or a group that is
            not a non-empty boolean mask of the batch's flat shape.
    """
    import jaxquad as jq

    grid = delay_grid(config.dt, max_delay)
    line = delay_line(config, max_delay)
    masks = _groups(groups, _n_flights(winds))
    flown = {}  # {grid delay: diverged (n,)}, in the order flown: a prefix of the grid

    def diverged(d):
        if d not in flown:
            costs = (known or {}).get(delay_config(config, d))
            if costs is None:
                costs = jq.evaluate(gains, line, winds, delay=d)  # bitwise delay_config's
            flown[d] = _flat(costs).diverged.astype(bool)
        return flown[d]

    out = {}
    for name, m in masks.items():
        margin, first = first_failure(grid, lambda d, m=m: not diverged(d)[m].any())
        out[name] = {
            "delay_margin": margin,
            "first_diverged_delay": first,
            "n_diverged": 0 if first is None else int(diverged(first)[m].sum()),
            "n_flights": int(m.sum()),
        }
    return {"delays_flown": list(flown), "max_delay": grid[-1], "groups": out}


def delay_margin(gains, config, winds, max_delay: float = DELAY_MAX) -> float | None:
    """The delay margin of every flight of ``winds`` together (sampled control forced).

    Args:
        gains: the gain set (scalar :class:`jaxquad.Gains`).
        config: the scenario.
        winds: the wind batch.
        max_delay: the top of the grid [s] (default 100 ms).

    Returns:
        The largest grid delay d [s] such that no flight diverges at d or at any smaller
        grid delay; the grid's top when none diverged on it; None if flights diverge at
        d = 0. See :func:`delay_margins`.

    Raises:
        ValueError: as :func:`delay_margins` does.
    """
    return delay_margins(gains, config, winds, None, max_delay)["groups"]["all"]["delay_margin"]


# --------------------------------------------------------------------------- plant corners


def corner_costs(gains, config, winds, nominal_costs=None, line=None) -> list:
    """The costs of the nominal plant and of each mass/drag corner.

    One :func:`jaxquad.evaluate` per plant, all on the config's compiled loop (the scaled
    plant is passed as ``phys``; the controller keeps the nominal values).

    Args:
        gains: the gain set (scalar :class:`jaxquad.Gains`).
        config: the scenario, with ``mass_scale`` and ``drag_scale`` at 1.
        winds: the wind batch.
        nominal_costs: ``evaluate(gains, config, winds)`` if already known.
        line: a Config whose delay line holds ``config.delay`` (:func:`delay_line` of a
            sampled ``config``), flown at ``delay=config.delay`` instead of ``config``
            (the same costs, bitwise, on the delay walk's compiled loop).

    Returns:
        [((mass_scale, drag_scale), Costs)] for the nominal plant (1, 1), then each of
        :data:`CORNERS`; each Costs shaped like the wind batch.

    Raises:
        ValueError: for a config whose ``mass_scale`` or ``drag_scale`` is not 1, or a
            ``line`` that is not ``config`` with sampled control and a longer delay line.
    """
    import jaxquad as jq
    from jaxquad._rollout import _dtype_of

    _check_nominal_plant(config)
    if line is not None and line != delay_config(config, line.delay):
        raise ValueError(
            "robustness.line: must be the config with sampled control and a longer delay "
            f"line (delay >= {config.delay:g} s), e.g. delay_line(config)"
        )
    fly, kw = (config, {}) if line is None else (line, {"delay": config.delay})
    nominal = config.physical(_dtype_of(gains))  # what evaluate flies when phys is None
    if nominal_costs is None:
        nominal_costs = jq.evaluate(gains, fly, winds, **kw)
    out = [((1.0, 1.0), nominal_costs)]
    for m, d in CORNERS:
        phys = jq.scaled_physical(nominal, m, d)
        out.append(((m, d), jq.evaluate(gains, fly, winds, phys=phys, **kw)))
    return out


def _pooled(costs, law, mask):
    """One summary row (jaxquad._summary.summarize) over the flights of ``mask``."""
    import jax

    from jaxquad._summary import summarize

    sel = jax.tree.map(lambda a: a[mask], _flat(costs))
    return summarize(sel, law, (0.0,), int(mask.sum()))[0]


def corner_rows(costs, law, mask=None) -> tuple[dict, list[dict]]:
    """(nominal row, corner rows) from :func:`corner_costs`, over the flights of ``mask``
    (default all). Each row: :data:`ROW_FIELDS`; ``ratio_to_nominal`` is None where either
    ISE mean is None (every flight diverged)."""
    n = int(np.asarray(costs[0][1].diverged).size)
    mask = np.ones(n, bool) if mask is None else _groups({"mask": mask}, n)["mask"]
    rows = []
    for (m, d), c in costs:
        r = _pooled(c, law, mask)
        rows.append(
            {
                "mass_scale": m,
                "drag_scale": d,
                "ise_mean": r["ise_mean"],
                "n_diverged": r["n_diverged"],
                "peak_pitch_max": r["peak_pitch_max"],
                "peak_roll_max": r["peak_roll_max"],
            }
        )
    nom = rows[0]["ise_mean"]
    for r in rows:
        ok = nom is not None and r["ise_mean"] is not None and nom > 0
        r["ratio_to_nominal"] = r["ise_mean"] / nom if ok else None
    return rows[0], rows[1:]


def corners(gains, config, winds, line=None) -> dict:
    """The mass/drag corners' summary over every flight of ``winds``.

    Args:
        gains: the gain set (scalar :class:`jaxquad.Gains`).
        config: the scenario (its law is the rows' law), with ``mass_scale`` and
            ``drag_scale`` at 1.
        winds: the wind batch.
        line: see :func:`corner_costs`.

    Returns:
        {"nominal": row, "corners": [rows]}, each row of :data:`ROW_FIELDS`
        (:func:`corner_rows`): ISE mean [m^2] over the flights that flew, diverged count,
        peak pitch and roll [rad], ratio to the nominal ISE mean.

    Raises:
        ValueError: as :func:`corner_costs` does.
    """
    nominal, rows = corner_rows(corner_costs(gains, config, winds, line=line), config.law)
    return {"nominal": nominal, "corners": rows}


# --------------------------------------------------------------------------- report


def assess(gains, config, winds, laws=LAWS, max_delay: float = DELAY_MAX, detail=False):
    """The delay margin and the mass/drag corners of a gain set, per law.

    With sampled control and a delay within the grid the corners fly the delay walk's
    loop (one compile per law), and the walk reuses their nominal flights at the Config's
    delay.

    Args:
        gains: the gain set (scalar :class:`jaxquad.Gains`).
        config: the scenario, flown as ``config.replace(law=law)``; ``mass_scale`` and
            ``drag_scale`` at 1.
        winds: the wind batch.
        laws: the guidance laws, each one of :data:`jaxquad._config.LAWS` (1, 2).
        max_delay: the top of the delay grid [s] (default 100 ms).
        detail: add "delay_walk" (the result of :func:`delay_margins`) to each entry.

    Returns:
        A JSON-able list, one entry per law: {"law", "delay_margin" (s, or None),
        "nominal", "corners"} over every flight of ``winds`` (rows as in :func:`corners`).

    Raises:
        ValueError: for no laws or a law not in ``LAWS``, a scaled plant, or as
            :func:`delay_margins` and :func:`corner_costs` do.
    """
    from jaxquad._closed_loop import build

    laws = check_laws(laws, "robustness")
    _check_nominal_plant(config)
    report = []
    for law in laws:
        cfg = config.replace(law=law)
        line = delay_line(cfg, max_delay)
        joint = build(cfg).sampled and cfg.delay <= line.delay
        corner = corner_costs(gains, cfg, winds, line=line if joint else None)
        known = {cfg: corner[0][1]} if joint else None  # cfg is its own delay_config
        walk = delay_margins(gains, cfg, winds, None, max_delay, known=known)
        entry = {"law": law, "delay_margin": walk["groups"]["all"]["delay_margin"]}
        nominal, rows = corner_rows(corner, law)
        entry.update({"nominal": nominal, "corners": rows})
        if detail:
            entry["delay_walk"] = walk
        report.append(entry)
    return report


def _ms(v):
    return "-" if v is None else f"{v * 1e3:g} ms"


def margin_text(margin, first, max_delay, n_diverged=0, n_flights=0) -> str:
    """A delay margin in words (None: diverges at 0 ms; the grid top: no divergence)."""
    if margin is None:
        return f"none: {n_diverged}/{n_flights} flights diverge already at 0 ms (sampled control)"
    if first is None:
        return f">= {_ms(margin)} (no flight diverged on the grid 0-{_ms(max_delay)})"
    return f"{_ms(margin)} (first divergence at {_ms(first)}: {n_diverged}/{n_flights} flights)"


def format_report(report, header="") -> str:
    """A readable table of an :func:`assess` report.

    Args:
        report: the result of :func:`assess`; with ``detail=True`` the margin is said in
            words (:func:`margin_text`), else only in ms.
        header: a first line (none if empty).

    Returns:
        The text: per law the delay margin, then one line per plant (nominal and the
        corners) with ISE mean, ratio to nominal, diverged count, peak pitch and roll.
    """

    def num(v, fmt):
        return "diverged" if v is None else format(v, fmt)

    lines = [header] if header else []
    for e in report:
        walk = e.get("delay_walk")
        if walk is None:
            m = e["delay_margin"]
            text = "none (diverges at 0 ms)" if m is None else _ms(m)
        else:
            g = walk["groups"]["all"]
            text = margin_text(
                g["delay_margin"], g["first_diverged_delay"], walk["max_delay"], g["n_diverged"],
                g["n_flights"],
            )  # fmt: skip
        lines += [
            f"law {e['law']}: delay margin {text}",
            f"  {'plant':<22} {'ISE mean [m^2]':>14} {'/ nominal':>10} {'diverged':>9} "
            f"{'peak pitch [rad]':>17} {'peak roll [rad]':>16}",
        ]
        for r in (e["nominal"], *e["corners"]):
            name = "nominal" if r is e["nominal"] else f"mass x{r['mass_scale']:g} drag x"
            if r is not e["nominal"]:
                name += f"{r['drag_scale']:g}"
            ratio = "-" if r["ratio_to_nominal"] is None else f"{r['ratio_to_nominal']:.3g}"
            pitch = "-" if r["peak_pitch_max"] is None else f"{r['peak_pitch_max']:.3f}"
            roll = "-" if r.get("peak_roll_max") is None else f"{r['peak_roll_max']:.3f}"
            lines.append(
                f"  {name:<22} {num(r['ise_mean'], '.5g'):>14} {ratio:>10} {r['n_diverged']:>9} "
                f"{pitch:>17} {roll:>16}"
            )
    return "\n".join(lines)
