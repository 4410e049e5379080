"""jaxquad: a differentiable quadrotor guidance-and-control simulator.

The closed loop of Bouzid et al., "Quadrotor guidance-control for flight like
nonholonomic vehicles" (docs/model.md describes the model as implemented): two
planar guidance laws (eq. 8; eqs. 15-19), an I&I forward-speed controller (eq. 40 and
its re-derivation), the nonholonomic (eqs. 22-26) or rigid-body (eqs. 20-21) plant, wind
with gusts, and the ISE cost (eq. 42), integrated by RK4 in one ``lax.scan``.

Where each equation lives:
    _gains.py       the six tuned gains (Gains)
    _config.py      every fixed setting (Config, Physical)
    _paths.py       reference paths and chi_ref, chi_ref_dot, chi_ref_ddot (eqs. 9-14)
    _wind.py        mean wind + Ornstein-Uhlenbeck gusts
    _guidance.py    law 1 (eq. 8, 14), law 2 (eqs. 15-19), heading gate
    _filters.py     third-order command filters
    _control.py     altitude (+ integral), roll, yaw, I&I pitch (eqs. 30-40)
    _actuators.py   X mixer, yaw-first desaturation, motor lag, control delay line
    _dynamics.py    nonholonomic (22-26) and rigid-body (20-21) plants, hover/trim start
    _closed_loop.py the one vector field
    _cost.py        ISE (eq. 42) and divergence
    _rollout.py     RK4 scan, rollout
    _evaluate.py    evaluate: batches, sharding across devices, chunks

Above the core: ``_ga.py`` (the genetic algorithm, ask/tell), ``_io.py`` (files),
``_devices.py`` (``use_cpu_cores``), ``plots.py`` (every figure), ``robustness.py``,
and the applications ``jaxquad.tuning`` and ``jaxquad.reproduce``; ``jaxquad.cli`` is the
command, which nothing imports. Importing jaxquad changes no JAX setting.
"""

from jaxquad._closed_loop import initial_state, state_size, vector_field
from jaxquad._config import Config, Physical, scaled_physical
from jaxquad._cost import Costs
from jaxquad._devices import use_cpu_cores
from jaxquad._evaluate import evaluate, lower
from jaxquad._gains import Gains
from jaxquad._paths import RefSample, reference, waypoint_path
from jaxquad._rollout import Trajectory, reference_grid, rollout
from jaxquad._wind import Wind, wind_batch, wind_grid

__all__ = [
    "Config",
    "Costs",
    "Gains",
    "Physical",
    "RefSample",
    "Trajectory",
    "Wind",
    "evaluate",
    "initial_state",
    "lower",
    "reference",
    "reference_grid",
    "rollout",
    "scaled_physical",
    "state_size",
    "use_cpu_cores",
    "vector_field",
    "waypoint_path",
    "wind_batch",
    "wind_grid",
]
__version__ = "0.1.0"
