"""``python -m benchmarks tracking``: how closely a gain set tracks, in the two tables the
accuracy work is judged by (docs/model.md §7, §21).

- **RMS**: the RMS position error of whole flights, sqrt(ISE) (ISE = (1/T) integral
  ||p - p_ref||^2 dt), the median over gust seeds, per path and mean wind speed, law 2 by
  default, on the flight preset (rigid body); a diverged flight counts as lost.
- **Steady airspeed** (``--steady``): V / V_d at the end of a gust-free flight on the line,
  per mean wind speed and plant drag scale (the plant's drag x the scale; the controller
  keeps its nominal drag): 1 where the speed loop has no steady deficit.

``--set FIELD=VALUE`` (repeatable) sets fields of the preset, e.g. ``ii_drag=observer``.
"""

from __future__ import annotations

import math

import numpy as np

PATHS = ("helix", "figure8", "line")
SPEEDS = (0.0, 4.2, 8.5, 12.1)  # m/s: the wind-tunnel speeds
SEEDS = "2000-2007"  # gust seeds neither job trains or holds out on
STEADY_SPEEDS = (1.0, 5.0, 10.0)
DRAG_SCALES = (0.3, 1.0, 3.0)


def rms_table(gains, config, paths, speeds, seeds) -> dict:
    """{path: [(median RMS [m] over the flights that flew, flights lost)] per speed}."""
    import jaxquad as jq

    winds = jq.wind_batch(speeds, seeds, turbulence=0.2)
    out = {}
    for path in paths:
        costs = jq.evaluate(gains, config.replace(path=path), winds)
        ise = np.asarray(costs.ise, np.float64).reshape(len(speeds), len(seeds))
        lost = np.asarray(costs.diverged, bool).reshape(len(speeds), len(seeds))
        out[path] = [
            (float(np.median(np.sqrt(ise[i][~lost[i]]))) if (~lost[i]).any() else math.nan,
             int(lost[i].sum()))
            for i in range(len(speeds))
        ]  # fmt: skip
    return out


def steady_table(gains, config, speeds, scales, duration: float = 40.0) -> list[list[float]]:
    """V / V_d at the end of ``duration`` s on the line without gusts, [speed][scale]
    (NaN where the flight diverged)."""
    import jaxquad as jq

    cfg = config.replace(path="line", duration=duration)
    nominal = cfg.physical()
    rows = []
    for w in speeds:
        row = []
        for s in scales:
            phys = jq.scaled_physical(nominal, drag_scale=s)
            tr = jq.rollout(gains, cfg, jq.Wind.create(w, turbulence=0.0), phys)
            ratio = float(tr.forward_speed[-1]) / float(tr.speed_command[-1])
            row.append(math.nan if bool(tr.diverged) else ratio)
        rows.append(row)
    return rows


def run(args) -> int:
    import jaxquad as jq
    from jaxquad.io import UsageError, parse_seeds, read_gains

    try:
        gains = jq.Gains.paper() if args.gains == "paper" else read_gains(args.gains)
        cfg = jq.Config.flight(law=args.law, **dict(args.set or []))
        seeds = parse_seeds(args.seeds)
    except (TypeError, ValueError) as e:
        raise UsageError(f"tracking: {e}") from None
    print(f"tracking: law {cfg.law}, flight preset with {dict(args.set or [])}, "
          f"gains {args.gains}")  # fmt: skip
    if args.steady:
        rows = steady_table(gains, cfg, STEADY_SPEEDS, DRAG_SCALES)
        print("V / V_d, line, no gusts, at 40 s | plant drag x " +
              " / ".join(f"{s:g}" for s in DRAG_SCALES))  # fmt: skip
        for w, row in zip(STEADY_SPEEDS, rows, strict=True):
            print(f"  W = {w:4.1f} m/s: " + " / ".join(f"{v:.4f}" for v in row))
    table = rms_table(gains, cfg, PATHS, SPEEDS, seeds)
    print(f"RMS position error [cm], median of {len(seeds)} gust seeds ({args.seeds}), "
          "whole 30 s flights (lost flights in brackets)")  # fmt: skip
    print("  path     " + "".join(f"  W={w:<5g}" for w in SPEEDS))
    for path, cells in table.items():
        text = "".join(f"  {100 * r:6.1f}" + (f"[{n}]" if n else "   ") for r, n in cells)
        print(f"  {path:8s}{text}")
    return 0
