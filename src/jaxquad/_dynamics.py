"""Vehicle dynamics: the plant chosen once per Config (docs/model.md §2), and its start
(§4, §12). Unbatched.

:func:`plant_model` resolves ``plant`` (and, inside the plant's own module, the wind
coupling and the side-slip loop's trim) into a :class:`~jaxquad._vehicle.Plant` of
functions, once per Config: ``_nonholonomic`` (the paper's control-oriented model, eqs.
22-26) or ``_rigid_body`` (eqs. 20-21). The closed loop calls its functions and tests no
option string. The helpers below take a Config for callers outside the loop (tests,
reference solvers, the trajectory's read-out).

``u = (u1, u2, u3, u4)``: thrust [N] and torques [N m]; ``w``: wind (3,) [m/s].
"""

from __future__ import annotations

import functools

import jax.numpy as jnp

from jaxquad import _nonholonomic, _rigid_body
from jaxquad._trig import cos, sin
from jaxquad._vehicle import Kinematics, Plant, air_velocity_xy, attitude_trig

CACHED_CONFIGS = 256  # the Configs whose resolved plant, law and loop are kept (LRU)
PLANT_MODELS = {"nonholonomic": _nonholonomic.model, "rigid-body": _rigid_body.model}

__all__ = ["Kinematics", "Plant", "air_velocity_xy", "attitude_trig"]  # read from here too


@functools.lru_cache(maxsize=CACHED_CONFIGS)
def plant_model(config) -> Plant:
    """The Config's plant with its options bound (cached per Config, for the last
    :data:`CACHED_CONFIGS` Configs)."""
    return PLANT_MODELS[config.plant](config)


def kinematics(v, w, config, once=None) -> Kinematics:
    """Read a vehicle state (9,) or (12,); ``once``: see
    :func:`jaxquad._vector.computed_once`."""
    return plant_model(config).kinematics(v, w, once)


def loop_velocity(kin: Kinematics, w, config):
    """The planar velocity the speed and heading loops act on (2,): under the
    air-relative coupling the air velocity (V_a h on the nonholonomic plant, (v - w)_xy
    on the rigid body), the ground velocity otherwise (docs/model.md §2b)."""
    return plant_model(config).loop_velocity(kin, w)


def vehicle_derivative(v, u, w, phys, config, trig=None, once=None):
    """d/dt of the vehicle state under inputs u (4,) and wind w (3,); ``phys`` is the
    plant's constants (docs/model.md §15); ``trig``: :func:`attitude_trig` of the state's
    attitude, if already computed; ``once``: see :func:`jaxquad._vector.computed_once`."""
    return plant_model(config).derivative(v, u, w, phys, trig, once)


def start_vehicle(p0, ref0, w0, plant, config, trimmed: bool):
    """The vehicle at t = 0 and the thrust that holds it: (state, u1_0).

    ``trimmed`` is ``config.start == "trim"`` as resolved once by
    :func:`jaxquad._closed_loop.build` (``Loop.trimmed``). Not trimmed ("hover",
    docs/model.md §4): at rest at p0, heading chi_ref(0), thrust m g. Trimmed ("trim",
    docs/model.md §12): flying the reference velocity, trimmed against the drag by the
    plant's own trim; ``plant``: the plant's constants.
    """
    model = plant_model(config)
    if not trimmed:
        return model.hover(p0, ref0.chi), plant.mass * plant.gravity
    return model.trim(p0, ref0, w0, plant)


def trim_residual(p0, ref0, w0, plant, config):
    """The acceleration [m/s^2] of the trimmed rigid body (3,), in the heading frame
    (forward, left, up): what the trim leaves unbalanced (docs/model.md §12). The trim
    balances the drag as if it acted per heading-frame axis; the body-axis drag
    R D R^T with dx != dz does not, so a pitched (or rolled) trim keeps a residual."""
    state, u1 = plant_model(config).trim(p0, ref0, w0, plant)
    acc = vehicle_derivative(state, jnp.stack([u1, 0 * u1, 0 * u1, 0 * u1]), w0, plant, config)
    c, s = cos(state[8]), sin(state[8])
    a = acc[3:6]
    return jnp.stack([a[0] * c + a[1] * s, -a[0] * s + a[1] * c, a[2]])


def rotation(att):
    """Body-to-inertial rotation R = Rz(psi) Ry(theta) Rx(phi) (ZYX Euler), (3, 3)."""
    return _rigid_body.rotation(att)
