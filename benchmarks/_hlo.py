"""Kernels per step from a compiled program's optimised HLO text (``compiled.as_text()``).

XLA:CPU runs each fused computation (``fusion``) and each unfused instruction as a kernel
of its own, one after another. :func:`kernels_per_call` walks the program from its entry,
counting the instructions every loop body runs times its trip count (XLA's
``known_trip_count``; for a loop whose count XLA does not know, such as diffrax's step
loop and the stage loop inside it, the caller's ``unknown_trip`` for that depth of such
loops) and the largest branch of a conditional; the bookkeeping
instructions that launch nothing (parameters, constants, tuples, bitcasts, the control flow
itself) are not counted. Divided by the steps flown, it is the kernels launched per step,
loop overhead and per-call work spread over the steps included.
"""

from __future__ import annotations

import functools
import re

FREE = {"parameter", "constant", "get-tuple-element", "tuple", "bitcast", "after-all",
        "partition-id", "replica-id", "opt-barrier"}  # fmt: skip
CONTROL = {"while", "conditional", "call"}


def _opcode(line: str) -> str | None:
    """The opcode of an instruction line ``%x = SHAPE opcode(...)...`` (SHAPE may be a
    parenthesised tuple with spaces)."""
    m = re.match(r"\s*(?:ROOT )?%\S+ = ", line)
    if not m:
        return None
    rest = line[m.end() :]
    if rest.startswith("("):
        depth = 0
        for i, ch in enumerate(rest):
            depth += {"(": 1, ")": -1}.get(ch, 0)
            if depth == 0:
                rest = rest[i + 1 :]
                break
    else:
        rest = rest.split(" ", 1)[1] if " " in rest else ""
    op = re.match(r"\s*([\w-]+)\(", rest)
    return op.group(1) if op else None


def computations(hlo: str) -> tuple[dict[str, list[str]], str]:
    """``({name: instruction lines}, entry name)`` of an HLO module's text."""
    comps, entry, name = {}, None, None
    for line in hlo.splitlines():
        head = re.match(r"(ENTRY )?%([\w.-]+) ", line)
        if head and line.rstrip().endswith("{"):
            name = head.group(2)
            comps[name] = []
            entry = name if head.group(1) else entry
        elif name is not None and line.startswith(" "):
            comps[name].append(line)
    if entry is None:
        raise ValueError("HLO text without an ENTRY computation")
    return comps, entry


def while_parts(line: str) -> tuple[str, str, int | None]:
    """(body, condition, trip count or None where XLA knows none) of a ``while`` line."""
    body = re.search(r"body=%([\w.-]+)", line).group(1)
    cond = re.search(r"condition=%([\w.-]+)", line).group(1)
    trip = re.search(r'known_trip_count":\{"n":"(\d+)"', line)
    return body, cond, int(trip.group(1)) if trip else None


def kernels_per_call(hlo: str, unknown_trip=(1,)) -> dict:
    """``{"kernels", "fusions"}``: what one call of the program launches, loops unrolled by
    their trip counts. Where XLA knows none, a loop inside d such loops runs
    ``unknown_trip[d]`` times (the last entry for deeper ones; an int is one entry)."""
    comps, entry = computations(hlo)
    trips = (unknown_trip,) if isinstance(unknown_trip, int) else tuple(unknown_trip)

    @functools.cache
    def count(name: str, depth: int = 0) -> tuple[int, int]:
        kernels = fusions = 0
        for line in comps[name]:
            op = _opcode(line)
            if op is None or op in FREE:
                continue
            if op == "fusion":
                fusions += 1
            if op not in CONTROL:
                kernels += 1
                continue
            if op == "while":
                body, cond, trip = while_parts(line)
                n = trip if trip is not None else trips[min(depth, len(trips) - 1)]
                inner = depth if trip is not None else depth + 1
                (kb, fb), (kc, fc) = count(body, inner), count(cond, inner)
                kernels += n * kb + (n + 1) * kc
                fusions += n * fb + (n + 1) * fc
            else:  # conditional (the largest branch) or call
                attrs = re.findall(
                    r"(?:to_apply|branch_computations|true_computation|false_computation)="
                    r"(\{[^}]*\}|%[\w.-]+)",
                    line,
                )
                names = [n for a in attrs for n in re.findall(r"%([\w.-]+)", a)]
                called = [count(c, depth) for c in names if c in comps]
                if called:
                    k, f = max(called)
                    kernels, fusions = kernels + k, fusions + f
        return kernels, fusions

    k, f = count(entry)
    return {"kernels": k, "fusions": f}


def kernels_per_step(compiled, n_steps: int, unknown_trip=None) -> dict:
    """Kernels and fusions launched per step by a compiled call that flies ``n_steps``
    steps; ``unknown_trip`` (default ``n_steps``) as in :func:`kernels_per_call`."""
    trip = n_steps if unknown_trip is None else unknown_trip
    per_call = kernels_per_call(compiled.as_text(), trip)
    return {
        "kernels_per_step": per_call["kernels"] / n_steps,
        "fusions_per_step": per_call["fusions"] / n_steps,
        "unknown_trip": list(trip) if isinstance(trip, tuple | list) else [trip],
        "method": "optimised HLO: instructions run per call (loop bodies x trip count) / steps",
    }
