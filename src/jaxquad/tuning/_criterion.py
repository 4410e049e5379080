"""The rule that chooses between two tunings (docs/tuning.md, "GA or CMA-ES"): between the
GA and CMA-ES for a bundled job's ``[search]``, and between variants of a job.

Each side is a list of seed runs (:class:`RunEvidence`), paired by position: the held-out
flights of the run's table (:func:`heldout_flights`), its smallest delay margin and the
flights of the four mass/drag corners it lost (``jaxquad.robustness``, docs/model.md
§20). :func:`decide` compares them rule by rule, pooled over the seed runs; the study
that runs the tunings and writes the tables is ``python -m benchmarks search``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

TIE = 0.01  # paired held-out ISE ratios within 1 % of 1 (either way): neither wins


class RunEvidence(NamedTuple):
    """What the rule reads of one seed run.

    Attributes:
        flights: {cell: [each held-out flight's ISE, None where it diverged]}
            (:func:`heldout_flights`); both sides must fly the same cells and flights.
        margin: the run's smallest delay margin [s] (the smallest over its laws), None
            where there is none (it diverges at the smallest delay).
        corners_lost: the flights of the four mass/drag corners that diverged (summed
            over the laws; ``jaxquad.robustness.assess``).
    """

    flights: dict
    margin: float | None
    corners_lost: int = 0


def heldout_flights(heldout: dict, plant: str | None = None) -> dict:
    """{"path|plant|delay|law": [each flight's ISE, None where it diverged]} of a job's
    heldout.json, on ``plant`` (default the job's own, its first) at every held-out delay."""
    plant = plant or heldout["plants"][0]
    return {
        f"{name}|{c['plant']}|{c['delay']:g}|{c['law']}": c["ise"]
        for name, block in heldout["paths"].items()
        for c in block["cells"]
        if c["plant"] == plant
    }


def _smallest(margins) -> float:
    return min((-math.inf if m is None else m for m in margins), default=-math.inf)


def decide(a: Sequence[RunEvidence], b: Sequence[RunEvidence]) -> dict:
    """Which of two tunings wins, over their seed runs paired by position.

    The rules, in order; the first that separates the two decides:

    1. **Held-out flights lost**: fewer wins, counted over every flight of every seed
       run's held-out table (the job's plant, every held-out delay).
    2. **Corner flights lost**: fewer wins, the flights of the four mass/drag corners
       that diverged, summed over the seed runs. A tuning that loses a flight on a plant
       its randomisation spans is not robust, whatever its nominal ISE (so the rule
       vetoes, e.g., ``ii_drag = "nominal"``: docs/tuning.md, "Variants").
    3. **Paired held-out ISE**: the geometric mean r of a's ISE over b's, per flight,
       over the flights both fly (both finite and > 0); a wins where r <= 1 - TIE, b
       where r >= 1 / (1 - TIE); between them (within 1 % either way, so the rule is the
       same with a and b swapped) it is a tie. Without a common flight it is skipped.
    4. **Smallest delay margin**: the larger wins (none counts as the smallest).

    Else neither wins (a study then keeps what it had: the GA, or the baseline).

    Args:
        a, b: the two tunings' seed runs, the same number on each side, each pair flying
            the same cells.

    Returns:
        {"winner": "a", "b" or None, "by": the rule that decided ("flights lost",
        "corner flights lost", "paired ISE", "delay margin") or None, "lost": (a's, b's)
        held-out flights lost, "flights": (a's, b's) held-out flights, "corners_lost":
        (a's, b's), "geomean": r (None without a common flight), "margin": (a's, b's)
        smallest delay margin [s], None for none}.

    Raises:
        ValueError: for a different number of seed runs, none, or tables that fly
            different cells.
    """
    if len(a) != len(b) or not a:
        raise ValueError("decide: needs the same number of seed runs on each side")
    lost, total, logs = [0, 0], [0, 0], []
    for ra, rb in zip(a, b, strict=True):
        if ra.flights.keys() != rb.flights.keys():
            raise ValueError("decide: the held-out tables fly different cells")
        for key, fa in ra.flights.items():
            fb = rb.flights[key]
            lost[0] += sum(v is None for v in fa)
            lost[1] += sum(v is None for v in fb)
            total[0] += len(fa)
            total[1] += len(fb)
            logs += [math.log(x / y) for x, y in zip(fa, fb, strict=True)
                     if x is not None and y is not None and x > 0 and y > 0]  # fmt: skip
    corners = (sum(r.corners_lost for r in a), sum(r.corners_lost for r in b))
    geomean = math.exp(sum(logs) / len(logs)) if logs else None
    ma, mb = _smallest(r.margin for r in a), _smallest(r.margin for r in b)
    out = {"lost": tuple(lost), "flights": tuple(total), "corners_lost": corners,
           "geomean": geomean,
           "margin": tuple(None if m == -math.inf else m for m in (ma, mb))}  # fmt: skip
    if lost[0] != lost[1]:
        return {"winner": "a" if lost[0] < lost[1] else "b", "by": "flights lost", **out}
    if corners[0] != corners[1]:
        return {"winner": "a" if corners[0] < corners[1] else "b",
                "by": "corner flights lost", **out}  # fmt: skip
    if geomean is not None and abs(math.log(geomean)) >= -math.log(1 - TIE):
        return {"winner": "a" if geomean < 1 else "b", "by": "paired ISE", **out}
    if ma != mb:
        return {"winner": "a" if ma > mb else "b", "by": "delay margin", **out}
    return {"winner": None, "by": None, **out}
