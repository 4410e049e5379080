"""The envelope section of the reproduction (docs/model.md §21; :mod:`jaxquad.envelope`):
the largest mean wind each path and law flies, for the paper's gains in the paper's loop
and for the flight-tuned gains under the flight preset on both plants. ``run.json:
envelope`` keeps the reports, ``envelope.png`` draws them (path x wind speed, coloured by
the fraction diverged, annotated with the median ISE)."""

from __future__ import annotations

import time

from jaxquad._config import LAWS
from jaxquad.reproduce._variants import DIRECTION, TURBULENCE

SPEEDS = "0:15:1"  # m/s: the grid of every panel
SEEDS = range(3000, 3008)  # disjoint from Table II's, the tuning jobs' and the README's
QUICK_SPEEDS, QUICK_SEEDS, QUICK_DURATION = "0,10", range(3000, 3001), 5.0
PAPER_PATHS = ("helix", "figure8", "line")
FLIGHT_JOB = "flight"  # whose [waypoints.NAME] paths the flight panels fly besides


def _flight_paths() -> dict:
    from jaxquad.envelope import waypoint_paths
    from jaxquad.tuning import find_job

    job = find_job(FLIGHT_JOB)
    paths = {name: name for name in job.heldout_paths if name in PAPER_PATHS}
    paths.update(waypoint_paths(job))
    return paths


def panels(gains: dict, quick: bool) -> list[tuple[str, object, object, dict]]:
    """[(title, gains, config, paths)] of the envelope's rows: the paper's gains in the
    paper's loop, and (where found) the flight-tuned gains on both plants of the preset."""
    import jaxquad as jq

    kw = {"duration": QUICK_DURATION} if quick else {}
    out = [("paper's gains, paper's loop", gains["paper"], jq.Config(**kw),
            {p: p for p in PAPER_PATHS})]  # fmt: skip
    if "flight-tuned" in gains:
        paths = _flight_paths()
        for plant in ("rigid-body", "nonholonomic"):
            cfg = jq.Config.flight(plant=plant, **kw)
            out.append((f"flight-tuned gains, flight preset, {plant}", gains["flight-tuned"],
                        cfg, paths))  # fmt: skip
    return out


def run_section(gains: dict, quick: bool, say) -> dict:
    """{"speeds", "seeds", "reports": [{"title", "report"}], "timings"} for ``run.json``."""
    from jaxquad import envelope

    speeds = envelope.parse_speeds(QUICK_SPEEDS if quick else SPEEDS)
    seeds = list(QUICK_SEEDS if quick else SEEDS)
    reports, timings = [], []
    for title, g, cfg, paths in panels(gains, quick):
        t0 = time.perf_counter()
        rep = envelope.envelope(g, cfg, paths, LAWS, speeds, seeds, TURBULENCE, DIRECTION)
        seconds = time.perf_counter() - t0
        timings.append({"panel": title, "seconds": seconds})
        reports.append({"title": title, "report": rep})
        say(f"envelope: {title} in {seconds:.1f} s")
    return {"speeds": speeds, "seeds": seeds, "reports": reports, "timings": timings}
