"""The reference paths of a job file (docs/model.md §4): the top-level keys ``paths``
(training) and ``heldout_paths`` (held-out evaluation), each a non-empty list of unique
names of built-in paths (``jaxquad._config.BUILTIN_PATHS``) or of the job's waypoint paths,
``[waypoints.NAME]`` tables with ``times = [t0, t1, ...]`` (at least 2, strictly
increasing, [s]) and ``points = [[x, y, z], ...]`` (one per time, [m]) flown through
:func:`jaxquad.waypoint_path`.

``paths`` defaults to ``[config.path]`` and ``heldout_paths`` to ``paths``; ``config.path``
together with ``paths`` is an error, as are a waypoint path that neither list names and
``config.path_params`` whose path (``config.path``) neither list names.
"""

from __future__ import annotations

import functools

import jaxquad as jq
from jaxquad._config import BUILTIN_PATHS
from jaxquad.tuning._values import JobError, _num, _reject_unknown, _table

WAYPOINT_KEYS = ("points", "times")  # the keys of each [waypoints.NAME]


@functools.cache
def waypoint(times: tuple, points: tuple):
    """The :class:`jaxquad._paths.WaypointPath` of a job's waypoints, built once per
    definition (it hashes by value, so equal definitions share compiled functions)."""
    return jq.waypoint_path(times, points)


def _waypoint_table(name, table) -> tuple:
    """One [waypoints.NAME]: (name, times, points) as float tuples, validated."""
    key = f"waypoints.{name}"
    form = "times = [t0, t1, ...] and points = [[x, y, z], ...]"
    if not isinstance(table, dict):
        raise JobError(f"{key}: expected a table with {form}")
    if not name:
        raise JobError("waypoints: a waypoint path needs a non-empty name")
    if name in BUILTIN_PATHS:
        raise JobError(f"{key}: {name!r} is a built-in path; choose another name")
    _reject_unknown(key, table, WAYPOINT_KEYS)
    for k in ("times", "points"):
        if k not in table:
            raise JobError(f"{key}.{k}: missing; a waypoint path needs {form}")
    times = table["times"]
    if not isinstance(times, list) or len(times) < 2:
        raise JobError(
            f"{key}.times: expected a list of at least 2 strictly increasing times [s], "
            f"got {times!r}"
        )
    times = tuple(float(_num(f"{key}.times[{i}]", t)) for i, t in enumerate(times))
    for i in range(1, len(times)):
        if not times[i] > times[i - 1]:
            raise JobError(
                f"{key}.times[{i}]: times must be strictly increasing, got {times[i]:g} "
                f"after {times[i - 1]:g}"
            )
    points = table["points"]
    if not isinstance(points, list) or len(points) != len(times):
        got = f"{len(points)} points" if isinstance(points, list) else repr(points)
        raise JobError(
            f"{key}.points: expected {len(times)} points [x, y, z] [m], one per time, got {got}"
        )
    rows = []
    for i, p in enumerate(points):
        if not isinstance(p, list) or len(p) != 3:
            raise JobError(f"{key}.points[{i}]: expected [x, y, z] [m], got {p!r}")
        rows.append(tuple(float(_num(f"{key}.points[{i}][{j}]", v)) for j, v in enumerate(p)))
    try:
        waypoint(times, tuple(rows))
    except ValueError as e:
        raise JobError(f"{key}: {e}") from None
    return name, times, tuple(rows)


def _path_names(key, value, accepted) -> tuple:
    """A non-empty list of unique path names from ``accepted``."""
    shown = ", ".join(accepted)
    if not isinstance(value, list) or not value:
        raise JobError(f"{key}: expected a non-empty list of path names; accepted: {shown}")
    for i, name in enumerate(value):
        if not isinstance(name, str) or name not in accepted:
            raise JobError(f"{key}[{i}]: unknown path {name!r}; accepted: {shown}")
    if len(set(value)) != len(value):
        raise JobError(f"{key}: path names must be unique")
    return tuple(value)


def paths_section(raw, config) -> dict:
    """paths, heldout_paths and [waypoints.NAME] (the reference paths of §4)."""
    wp_raw = _table(raw, "waypoints", "a table of [waypoints.NAME] tables (times, points)")
    waypoints = tuple(_waypoint_table(name, table) for name, table in wp_raw.items())
    if "paths" in raw and "path" in raw.get("config", {}):
        raise JobError(
            "config.path: set the training paths with the top-level key 'paths' "
            "(config.path is only its default)"
        )
    accepted = (*BUILTIN_PATHS, *(w[0] for w in waypoints))
    paths = _path_names("paths", raw.get("paths", [config.path]), accepted)
    heldout = _path_names("heldout_paths", raw.get("heldout_paths", list(paths)), accepted)
    flown = set(paths) | set(heldout)
    for name, _, _ in waypoints:
        if name not in flown:
            raise JobError(f"waypoints.{name}: not flown; name it in paths or heldout_paths")
    if config.path_params and config.path not in flown:
        raise JobError(
            f"config.path_params: they apply to config.path ({config.path!r}), which is in "
            "neither paths nor heldout_paths"
        )
    return dict(paths=paths, heldout_paths=heldout, waypoints=waypoints)
