"""Cost (paper eq. 42; docs/model.md §8, §18) and divergence handling. Unbatched.

ISE = (1/T) integral ||p - p_ref||^2 dt (3-D), plus the planar ISE and the heading ISE
(1/T) integral wrap(psi - chi_ref)^2 dt. The integrals are state accumulators, so RK4
integrates them to the same order as the motion. A flight diverges when any state is
non-finite, ||p - p_ref|| > max_position_error or |phi|, |theta| > max_tilt; from then
on its state is frozen; its ISE and planar ISE are the fixed ``penalty`` [m^2] (above
max_position_error^2, the largest ISE a flight that did not diverge can have) and its
heading ISE is pi^2 rad^2, the bound of wrap(.)^2.

Besides the ISE a flight reports (docs/model.md §18) its peak pitch max |theta| and peak
roll max |phi| [rad] (0 on the nonholonomic plant),
its saturation (the fraction of steps whose demand did not fit the rotors) and its
effort (1/T) integral sum_i ((T_c,i - m g / 4) / (m g / 4))^2 dt, accumulated in the
scan carry.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad._guidance import wrap
from jaxquad._vector import unstack


class Costs(NamedTuple):
    """Costs of one flight, or of a batch (every leaf then has the batch's leading axes).

    Each leaf is a scalar per flight, in the rollout's dtype (``diverged``: bool). The
    extras are taken until divergence (docs/model.md §8, §18).

    Attributes:
        ise: (1/T) integral ||p - p_ref||^2 dt (3-D, eq. 42) [m^2]; ``config.penalty``
            for a diverged flight.
        ise_planar: the same of the planar error (x, y) [m^2]; the penalty if diverged.
        ise_heading: (1/T) integral wrap(psi - chi_ref)^2 dt [rad^2]; pi^2 if diverged.
        diverged: whether the flight diverged (bool).
        peak_pitch: max |theta| over the flight [rad].
        saturation: the fraction of steps whose demand did not fit the rotors [1].
        effort: (1/T) integral sum_i ((T_c,i - m g / 4) / (m g / 4))^2 dt [1].
        peak_roll: max |phi| over the flight [rad] (0 on the nonholonomic plant).
    """

    ise: jax.Array
    ise_planar: jax.Array
    ise_heading: jax.Array
    diverged: jax.Array
    peak_pitch: jax.Array
    saturation: jax.Array
    effort: jax.Array
    peak_roll: jax.Array


class FlightStats(NamedTuple):
    """Running extras of the scan carry: max |theta|, saturated steps, effort integral,
    max |phi|."""

    peak_pitch: jax.Array
    saturated_steps: jax.Array
    effort: jax.Array
    peak_roll: jax.Array


def cost_integrands(p, psi, ref):
    """d/dt of the three accumulators: ||e||^2, ||e_xy||^2, wrap(psi - chi_ref)^2, (3,)."""
    (px, py, pz), (rx, ry, rz) = unstack(p), unstack(ref.p)
    planar = (px - rx) ** 2 + (py - ry) ** 2
    return jnp.stack([planar + (pz - rz) ** 2, planar, wrap(psi - ref.chi) ** 2])


def is_healthy(x, p, att, ref_p, config):
    """False when the state (an array or a pytree of arrays) is non-finite, too far from
    the path, or too tilted."""
    e = p - ref_p
    finite = functools.reduce(
        jnp.logical_and, [jnp.all(jnp.isfinite(v)) for v in jax.tree.leaves(x)]
    )
    return (
        finite
        & (e[0] ** 2 + e[1] ** 2 + e[2] ** 2 <= config.max_position_error**2)
        & (jnp.abs(att[0]) <= config.max_tilt)
        & (jnp.abs(att[1]) <= config.max_tilt)
    )


def stats_init(phi0, theta0) -> FlightStats:
    z = jnp.zeros_like(theta0)
    return FlightStats(jnp.abs(theta0), z, z, jnp.abs(phi0))


def stats_update(stats: FlightStats, phi1, theta1, saturated, effort, live, dt) -> FlightStats:
    """One step: the new |phi| and |theta|, and the step's saturation and effort where
    ``live``."""
    return FlightStats(
        jnp.maximum(stats.peak_pitch, jnp.abs(theta1)),
        stats.saturated_steps + jnp.where(live & saturated, 1.0, 0.0).astype(theta1.dtype),
        stats.effort + jnp.where(live, effort * dt, 0.0),
        jnp.maximum(stats.peak_roll, jnp.abs(phi1)),
    )


def final_costs(accumulators, diverged, stats: FlightStats, config) -> Costs:
    """Accumulators / T, or the penalty where the flight diverged, and the extras."""
    ise = accumulators / config.duration
    pen = jnp.asarray([config.penalty, config.penalty, jnp.pi**2], ise.dtype)
    ise = jnp.where(diverged, pen, ise)
    return Costs(
        ise[0], ise[1], ise[2], diverged, stats.peak_pitch,
        stats.saturated_steps / config.n_steps, stats.effort / config.duration,
        stats.peak_roll,
    )  # fmt: skip
