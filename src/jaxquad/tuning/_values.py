"""The values of a job file: :class:`JobError` and the checks of numbers, seed lists,
[low, high] pairs and tables that every section's parser in ``_job`` shares. Each error
names the key and what it accepts."""

from __future__ import annotations

import math

from jaxquad._io import parse_seeds

SEED_FORMS = "list of integers or a range like '0-15'"


class JobError(ValueError):
    """A bad job (file, key or value), a damaged checkpoint or a busy folder.

    A ``ValueError`` whose message names the key or file and what is accepted; the
    ``jaxquad`` command prints it as one line and exits with status 2.
    """


def _num(key, v, lo=None, hi=None, integer=False, open_lo=False):
    """``v`` if it is a (finite, or integer) number in the range; else a JobError."""
    ok_type = isinstance(v, int) if integer else isinstance(v, int | float)
    if isinstance(v, bool) or not ok_type or (not integer and not math.isfinite(v)):
        raise JobError(
            f"{key}: expected {'an integer' if integer else 'a finite number'}, got {v!r}"
        )
    if lo is not None and (v <= lo if open_lo else v < lo):
        raise JobError(f"{key}: must be {'>' if open_lo else '>='} {lo}, got {v!r}")
    if hi is not None and v > hi:
        raise JobError(f"{key}: must be <= {hi}, got {v!r}")
    return v


def _seed_text(key, text: str) -> tuple:
    """'0-15' or '0,3,7' (ranges inclusive, ascending) -> non-negative ints."""
    try:
        return tuple(parse_seeds(text))
    except ValueError as e:
        raise JobError(f"{key}: {e}") from None


def _seeds(key, v) -> tuple:
    if isinstance(v, str):
        return _seed_text(key, v)
    if not isinstance(v, list) or not v:
        raise JobError(f"{key}: expected a non-empty {SEED_FORMS}")
    return tuple(_num(f"{key}[]", s, lo=0, integer=True) for s in v)


def _pair(key, v, strict):
    """A [low, high] list of positive numbers with low < high (``strict``) or <= high."""
    need = "0 < low < high" if strict else "0 < low <= high"
    if not isinstance(v, list) or len(v) != 2:
        raise JobError(f"{key}: expected [low, high] with {need}, got {v!r}")
    lo = float(_num(f"{key}[0]", v[0], lo=0, open_lo=True))
    hi = float(_num(f"{key}[1]", v[1], lo=0, open_lo=True))
    if not (lo < hi if strict else lo <= hi):
        raise JobError(f"{key}: need {need}, got [{lo}, {hi}]")
    return lo, hi


def _table(raw, key, what) -> dict:
    """raw[key] (default empty) if it is a TOML table; else a JobError naming the key."""
    value = raw.get(key, {})
    if not isinstance(value, dict):
        raise JobError(f"{key}: expected {what}")
    return value


def _choice(key, v, accepted):
    """``v`` when it is one of ``accepted``; else a JobError naming the key and the values
    it accepts (``accepted "ga" or "cmaes", got 'pso'``)."""
    if v not in accepted:
        shown = " or ".join(f'"{a}"' for a in accepted)
        raise JobError(f"{key}: accepted {shown}, got {v!r}")
    return v


def _reject_unknown(section, table, accepted, problem="unknown key; accepted") -> None:
    """A JobError naming the first key of ``table`` not in ``accepted`` (listed)."""
    for k in table:
        if k not in accepted:
            where = f"{section}.{k}" if section else k
            raise JobError(f"{where}: {problem}: {', '.join(accepted)}")
