"""What both plants share (docs/model.md §2): the :class:`Kinematics` the loops read from
a vehicle state, the :class:`Plant` interface each plant module implements, and the
attitude's trig. Unbatched."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad._trig import sincos


class Kinematics(NamedTuple):
    """What guidance, control and the cost read from a vehicle state (all unbatched).

    p (3,) [m]; vel (3,) inertial velocity [m/s]; att (3,) = (phi, theta, psi);
    rates (3,) Euler-angle rates [rad/s]; speed: the controller's forward speed [m/s];
    trig: (sin, cos) of att, each a tuple (phi, theta, psi) of scalars, computed once per
    state for everything that reads the attitude (docs/model.md §10).
    """

    p: jax.Array
    vel: jax.Array
    att: jax.Array
    rates: jax.Array
    speed: jax.Array
    trig: tuple


class Plant(NamedTuple):
    """A plant's functions, its options bound (``_nonholonomic.model``,
    ``_rigid_body.model``; chosen by :func:`jaxquad._dynamics.plant_model`).

    size: the state's length; kinematics(v, w, once=None) -> :class:`Kinematics`;
    loop_velocity(kin, w) -> the planar velocity the loops act on (2,);
    derivative(v, u, w, phys, trig=None, once=None) -> dv/dt; hover(p0, psi0) -> state at
    rest; trim(p0, ref0, w0, phys) -> (state flying the reference, u1); rolls: whether
    the plant has a roll channel (u2).
    """

    size: int
    kinematics: Callable
    loop_velocity: Callable
    derivative: Callable
    hover: Callable
    trim: Callable
    rolls: bool


def attitude_trig(phi, th, psi) -> tuple:
    """((sin phi, sin theta, sin psi), (cos phi, cos theta, cos psi))."""
    sc = [sincos(a) for a in (phi, th, psi)]
    return tuple(a for a, _ in sc), tuple(b for _, b in sc)


def air_velocity_xy(vel, w):
    """(v - w)_xy (2,): the planar air velocity of an inertial velocity ``vel``."""
    return jnp.stack([vel[0] - w[0], vel[1] - w[1]])
