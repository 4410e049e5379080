"""The crazyflow peer: crazyflow's closest closed loop to jaxquad's, many drones batched.

Optional: needs ``crazyflow`` (the ``peers`` extra). crazyflow sets ``SCIPY_ARRAY_API=1``
and refuses to import once SciPy was imported without it, so a process that uses this
module sets that variable before anything imports SciPy (``python -m benchmarks
jax-peers`` does);
otherwise importing this module raises ImportError.

The loop, written as crazyflow's own API intends (one ``Sim`` with ``n_worlds`` worlds of
one drone, its step pipeline extended by named stages, the whole flight one jitted
``lax.scan``: ``sim._step(data, n_steps=N)``; with a mesh, crazyflow's own sharding of the
worlds across devices):

- the drone: crazyflow's default ``cf21B_500`` with its default ``first_principles``
  dynamics (rigid body on quaternions, rotor speed dynamics, thrust and torque curves,
  drag, propeller gyroscopic torque);
- the controller: crazyflow's Mellinger cascade, ``Control.state`` (state -> attitude ->
  force/torque -> rotor speeds), every stage at the simulation frequency (default 200 Hz:
  dt = 5 ms, jaxquad's step), held over the step (sampled control);
- the integrator: ``Integrator.rk4`` (four dynamics evaluations per step, with the
  quaternion advanced by a rotation vector in each stage);
- two stages put before the controller (:func:`add_stages`): the reference, jaxquad's
  default helix (position, velocity, acceleration, yaw = chi_ref, yaw rate) at the step's
  time, given as the state setpoint; and the wind, a world-frame disturbance force
  -D (W + g) with crazyflow's drag matrix D, the mean wind W of the benchmark's flight
  and Gauss-Markov gusts g with jaxquad's intensities and correlation times (the
  process of docs/model.md §3, advanced one step per step, its normals drawn from the
  Sim's key).

Not in it: jaxquad's guidance law, command filters, cost accumulators and divergence test
(crazyflow tracks the setpoint with its own cascade and computes no cost).
"""

from __future__ import annotations

import math
import os
import sys

if "scipy" in sys.modules and os.environ.get("SCIPY_ARRAY_API") != "1":
    raise ImportError(
        "crazyflow needs SCIPY_ARRAY_API=1 set before SciPy is imported (SciPy was imported "
        "without it): run the crazyflow peer in a fresh process with that variable set"
    )
os.environ.setdefault("SCIPY_ARRAY_API", "1")

import crazyflow.sim.functional as F  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from crazyflow import Control, Dynamics, Sim  # noqa: E402
from crazyflow.sim.integration import Integrator  # noqa: E402
from crazyflow.sim.pipeline import insert_fn_before  # noqa: E402
from crazyflow.sim.sharding import placement, world_mesh  # noqa: E402

from benchmarks import peers as c  # noqa: E402
from benchmarks._util import SPEEDS, TURBULENCE  # noqa: E402

__all__ = ["add_stages", "helix_command", "make_flight", "reference_position"]

LENGTHS = (15.0, 15.0, 2.0)  # gust length scales L_h, L_h, L_v [m] (I_v = I_h / 2)


def reference_position(t):
    """jaxquad's default helix p_ref(t), (..., 3)."""
    (x, y, z), _ = c.helix(np.asarray(t, dtype=np.float64))
    return np.stack([x, y, z], axis=-1)


def helix_command(t):
    """crazyflow's 16-entry state setpoint on the helix at times ``t`` (..., 1): [p, v, a,
    quaternion of yaw = chi_ref = w t, body rates (0, 0, w)]."""
    r, w = c.HELIX_R, c.HELIX_W
    s, co, z = jnp.sin(w * t), jnp.cos(w * t), jnp.zeros_like(t)
    half = 0.5 * w * t
    parts = (r * s, r * (1 - co), c.HELIX_Z0 + c.HELIX_C * t, r * w * co, r * w * s,
             z + c.HELIX_C, -r * w * w * s, r * w * w * co, z, z, z, jnp.sin(half),
             jnp.cos(half), z, z, z + w)  # fmt: skip
    return jnp.concatenate(parts, axis=-1)


def _gust_constants(n_worlds: int, freq: int, drag, dtype):
    """Per world: the mean wind force, the gusts' a = exp(-dt / tau) and the force noise
    scale |D| sigma sqrt(1 - a^2), each (n_worlds, 1, 3)."""
    speed = np.resize(np.asarray(SPEEDS), n_worlds)[:, None, None]
    wind = speed * np.array([math.cos(math.pi / 2), math.sin(math.pi / 2), 0.0])
    sigma = speed * TURBULENCE * np.array([1.0, 1.0, 0.5])
    tau = np.asarray(LENGTHS) / np.maximum(speed, 1.0)
    a = np.exp(-1.0 / freq / tau)
    d = -np.diag(np.asarray(drag, dtype=np.float64))  # crazyflow's drag matrix is negative
    mean, scale = d * wind, d * sigma * np.sqrt(1 - a**2)
    return tuple(jnp.asarray(v, dtype) for v in (mean, a, scale))


def add_stages(sim: Sim) -> None:
    """Insert the helix setpoint and the gusty wind force before crazyflow's controller and
    rebuild the step function."""
    dtype = sim.data.states.pos.dtype
    mean, a, scale = _gust_constants(sim.n_worlds, sim.freq, sim.data.params.drag_matrix, dtype)

    def helix_setpoint(data):
        t = (data.core.steps / data.core.freq).astype(dtype)[..., None]  # (N, 1, 1)
        return F.state_control(data, helix_command(t))

    def wind_force(data):
        key, sub = jax.random.split(data.core.rng_key)
        noise = jax.random.normal(sub, data.states.force.shape, dtype)
        force = mean + a * (data.states.force - mean) + scale * noise
        return data.replace(
            states=data.states.replace(force=force), core=data.core.replace(rng_key=key)
        )

    insert_fn_before(sim.step_pipeline, "state_controller", helix_setpoint)
    insert_fn_before(sim.step_pipeline, "state_controller", wind_force)
    sim.build_step_fn()
    sim.wind_force_mean = mean


def _hover_rpm(sim: Sim) -> float:
    """Rotor speed [RPM] whose thrust curve k0 + k1 w + k2 w^2 holds the drone's weight."""
    k0, k1, k2 = np.asarray(sim.data.params.rpm2thrust, dtype=np.float64).reshape(-1)[:3]
    need = float(np.asarray(sim.data.params.mass).reshape(-1)[0]) * 9.81 / 4 - k0
    return float((-k1 + math.sqrt(k1 * k1 + 4 * k2 * need)) / (2 * k2))


def make_flight(n_worlds: int, n_steps: int, freq: int = 200, devices: int = 1):
    """``(sim, data0, run)``: a Sim of ``n_worlds`` drones configured as the module says,
    its start data (hovering at p_ref(0) with the rotors at hover speed and the mean wind
    force applied) and ``run(data) -> data``, the jitted flight of ``n_steps`` steps.
    ``devices > 1`` shards the worlds across the first ``devices`` JAX devices."""
    mesh = world_mesh(jax.devices()[:devices]) if devices > 1 else None
    sim = Sim(n_worlds=n_worlds, n_drones=1, control=Control.state,
              dynamics=Dynamics.first_principles, integrator=Integrator.rk4, freq=freq,
              state_freq=freq, attitude_freq=freq, force_torque_freq=freq,
              mesh=mesh)  # fmt: skip
    add_stages(sim)
    st = sim.data.states
    start = st.replace(
        pos=st.pos.at[..., 2].set(c.HELIX_Z0),
        rotor_vel=jnp.full_like(st.rotor_vel, _hover_rpm(sim)),
        force=jnp.broadcast_to(sim.wind_force_mean, st.force.shape).astype(st.force.dtype),
    )
    data0 = sim.data.replace(states=start)
    if mesh is not None:
        data0 = jax.device_put(data0, placement(data0, mesh))
    step = sim._step

    def run(data):
        return step(data, n_steps=n_steps)

    return sim, data0, run
