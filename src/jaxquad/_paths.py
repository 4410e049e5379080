"""Reference paths p_ref(t) and the quantities guidance needs (docs/model.md §4).

A path is any pure function ``t -> (3,)`` position [m]. Its derivatives come from
autodiff: V_ref = dp/dt, chi_ref = atan2(y_dot, x_dot), chi_ref_dot =
(x_dot y_ddot - y_dot x_ddot) / (x_dot^2 + y_dot^2) and chi_ref_ddot = d/dt chi_ref_dot
(the quantities of paper eqs. 9-14 with gamma_ref = 0). All functions here are
unbatched (a scalar time); vmap them over a time grid.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._trig import atan2, cos, sin


def helix(t, radius=2.0, omega=0.5, z0=1.0, climb=0.05):
    """Default path: (R sin wt, R (1 - cos wt), z0 + c t); starts heading +X, turns left."""
    return jnp.stack([radius * sin(omega * t), radius * (1 - cos(omega * t)), z0 + climb * t])


def figure8(t, amplitude=3.0, omega=0.3, z0=1.5, height=0.5):
    """(A sin wt, A sin wt cos wt, z0 + B sin(wt/2)): turns both ways."""
    s = sin(omega * t)
    return jnp.stack(
        [amplitude * s, amplitude * s * cos(omega * t), z0 + height * sin(omega * t / 2)]
    )


def line(t, speed=1.0, z0=1.0):
    """Straight line along +X at ``speed`` [m/s], altitude z0."""
    return jnp.stack([speed * t, jnp.zeros_like(t), z0 + jnp.zeros_like(t)])


BUILTIN = {"helix": helix, "figure8": figure8, "line": line}
_PARAMS = {
    "helix": ("radius", "omega", "z0", "climb"),
    "figure8": ("amplitude", "omega", "z0", "height"),
    "line": ("speed", "z0"),
}


def check_path_params(path, params: dict) -> None:
    """Raise ``ValueError`` for parameters the path does not take or non-finite values."""
    if not isinstance(path, str):
        raise ValueError("config.path_params: only built-in paths take parameters")
    accepted = _PARAMS[path]
    for key, value in params.items():
        if key not in accepted:
            raise ValueError(
                f"config.path_params: unknown parameter {key!r} for path {path!r}; "
                f"accepted: {', '.join(accepted)}"
            )
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise ValueError(f"config.path_params.{key}: must be a finite number, got {value!r}")


def path_function(config) -> Callable:
    """The position function ``t -> (3,)`` a config names."""
    if isinstance(config.path, str):
        return functools.partial(BUILTIN[config.path], **dict(config.path_params))
    return config.path


class RefSample(NamedTuple):
    """The reference path and its guidance quantities at one time (docs/model.md §4).

    Unbatched from :func:`reference`; leaves gain a leading axis when vmapped over a time
    grid (:func:`jaxquad.reference_grid`).

    Attributes:
        p: the position p_ref (3,) [m].
        v: the velocity V_ref = dp/dt (3,) [m/s].
        a: the acceleration (3,) [m/s^2].
        chi: the course angle chi_ref = atan2(y_dot, x_dot) [rad].
        chi_dot: its rate (x_dot y_ddot - y_dot x_ddot) / (x_dot^2 + y_dot^2) [rad/s]
            (0 where the planar speed is 0).
        chi_ddot: d/dt chi_dot [rad/s^2].
    """

    p: jax.Array
    v: jax.Array
    a: jax.Array
    chi: jax.Array
    chi_dot: jax.Array
    chi_ddot: jax.Array


def _safe_div(num, den):
    ok = den > 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def reference(p_fn: Callable, t) -> RefSample:
    """Sample p_ref and its guidance quantities at one time (unbatched).

    Derivatives come from forward-mode autodiff of ``p_fn`` (paper eqs. 9-14 with
    gamma_ref = 0); vmap over ``t`` for a time grid.

    Args:
        p_fn: the path, a pure function ``t -> (3,)`` position [m] (a built-in path, a
            :func:`waypoint_path`, or any differentiable callable).
        t: the time [s], a scalar (its dtype is the samples').

    Returns:
        The :class:`RefSample` at ``t``.
    """

    def d1(s):
        return jax.jvp(p_fn, (s,), (jnp.ones_like(s),))[1]

    def d2(s):
        return jax.jvp(d1, (s,), (jnp.ones_like(s),))[1]

    def chi_dot_fn(s):
        v, a = d1(s), d2(s)
        return _safe_div(v[0] * a[1] - v[1] * a[0], v[0] ** 2 + v[1] ** 2)

    p, v, a = p_fn(t), d1(t), d2(t)
    chi_dot, chi_ddot = jax.jvp(chi_dot_fn, (t,), (jnp.ones_like(t),))
    chi = atan2(v[1], v[0])
    return RefSample(p, v, a, chi, chi_dot, chi_ddot)


class WaypointPath:
    """A C2 natural cubic spline through timed waypoints, usable as ``Config(path=...)``.

    ``times``: (K,) strictly increasing [s]; ``points``: (K, 3) [m]. Beyond the last
    time the path continues on the last cubic piece. Hashable by value, so equal
    waypoint sets share one compiled rollout.
    """

    def __init__(self, times, points):
        times = np.asarray(times, dtype=np.float64)
        points = np.asarray(points, dtype=np.float64)
        if times.ndim != 1 or times.size < 2 or not np.all(np.diff(times) > 0):
            raise ValueError("waypoints.times: need at least 2 strictly increasing times")
        if points.shape != (times.size, 3) or not np.all(np.isfinite(points)):
            raise ValueError(f"waypoints.points: need finite shape ({times.size}, 3)")
        self._key = (tuple(times), tuple(map(tuple, points)))
        h = np.diff(times)
        k = times.size
        # natural spline: solve for second derivatives m (K, 3)
        mat = np.zeros((k, k))
        rhs = np.zeros((k, 3))
        mat[0, 0] = mat[-1, -1] = 1.0
        for i in range(1, k - 1):
            mat[i, i - 1 : i + 2] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
            rhs[i] = 6 * (
                (points[i + 1] - points[i]) / h[i] - (points[i] - points[i - 1]) / h[i - 1]
            )
        m = np.linalg.solve(mat, rhs)
        # per-piece cubic coefficients in s = t - t_i
        self._t = times
        self._c = np.stack(
            [
                points[:-1],
                (points[1:] - points[:-1]) / h[:, None] - h[:, None] * (2 * m[:-1] + m[1:]) / 6,
                m[:-1] / 2,
                (m[1:] - m[:-1]) / (6 * h[:, None]),
            ],
            axis=1,
        )  # (K-1, 4, 3)

    def __call__(self, t):
        tt = jnp.asarray(self._t, dtype=jnp.result_type(t))
        i = jnp.clip(jnp.searchsorted(tt, t, side="right") - 1, 0, tt.size - 2)
        c = jnp.asarray(self._c, dtype=tt.dtype)[i]
        s = t - tt[i]
        return c[0] + s * (c[1] + s * (c[2] + s * c[3]))

    def __hash__(self):
        return hash(self._key)

    def __eq__(self, other):
        return isinstance(other, WaypointPath) and self._key == other._key

    def __repr__(self):
        return f"WaypointPath({len(self._t)} waypoints, t in [{self._t[0]}, {self._t[-1]}])"


def waypoint_path(times, points) -> WaypointPath:
    """A path through timed waypoints: a smooth (C2 natural cubic-spline) interpolant.

    The result is usable as ``Config(path=...)`` and hashes by value, so equal waypoint
    sets share one compiled rollout; beyond the last time the path continues on the last
    cubic piece.

    Args:
        times: (K,) strictly increasing times [s], K >= 2.
        points: (K, 3) finite positions [m], one per time.

    Returns:
        A :class:`WaypointPath`, callable as ``t -> (3,)`` position [m] in ``t``'s dtype.

    Raises:
        ValueError: for fewer than 2 or not strictly increasing times, or points not of
            finite shape (K, 3).
    """
    return WaypointPath(times, points)
