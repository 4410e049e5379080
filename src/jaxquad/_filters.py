"""Command filters (docs/model.md §6): the critically damped third-order filter
omega_f^3 / (s + omega_f)^3 that supplies the derivatives of the speed and heading
commands the controller needs. Unbatched."""

from __future__ import annotations

import jax.numpy as jnp

from jaxquad._vector import unstack


def filter3(y, u, omega):
    """State y = (y, y_dot, y_ddot) (3,), input u: returns (d/dt y (3,), y_dddot).

    y_dddot = omega^3 (u - y) - 3 omega^2 y_dot - 3 omega y_ddot.
    """
    y0, y1, y2 = unstack(y)
    jerk = omega**3 * (u - y0) - 3 * omega**2 * y1 - 3 * omega * y2
    return jnp.stack([y1, y2, jerk]), jerk


def filter3_rest(u0):
    """The filter at rest at input value u0: (u0, 0, 0)."""
    return jnp.stack([u0, jnp.zeros_like(u0), jnp.zeros_like(u0)])
