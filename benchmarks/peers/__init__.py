"""Benchmark peers: jaxquad's default closed loop written again in NumPy, numba and SciPy.

They are the benchmark's competitors and an independent cross-check of the JAX core (the
tests compare them with it). What they implement, and what they share, is in
:mod:`benchmarks.peers._common`.

- :func:`numpy_evaluate` (:mod:`.numpy_loop`): RK4 vectorised over the batch with NumPy;
  :func:`vector_field` is the loop's vector field.
- :func:`numba_evaluate` (:mod:`.numba_loop`): the fast numba peer, SIMD across flights,
  float32 or float64 (wind from :func:`time_major`).
- :func:`numba_scalar_evaluate` (:mod:`.numba_scalar`): the naive scalar numba peer.
- :func:`scipy_solve_ivp_ise` (:mod:`.scipy_ivp`): one flight by ``solve_ivp``.

Each ``*_evaluate`` returns ``{"ise", "ise_planar", "ise_heading", "diverged"}`` arrays.

The JAX peers are optional and not imported here: :mod:`.diffrax_loop` (diffrax on
jaxquad's own field) and :mod:`.crazyflow_loop` (crazyflow's Mellinger cascade), timed by
``python -m benchmarks.jax_peers``.
"""

from benchmarks.peers._common import (
    COST_KEYS,
    GAIN_ORDER,
    HEADING_PENALTY,
    N_STATE,
    PENALTY,
    initial_state,
)
from benchmarks.peers.numba_loop import numba_evaluate, time_major
from benchmarks.peers.numba_scalar import numba_scalar_evaluate
from benchmarks.peers.numpy_loop import numpy_evaluate, vector_field
from benchmarks.peers.scipy_ivp import scipy_solve_ivp_ise

__all__ = [
    "COST_KEYS",
    "GAIN_ORDER",
    "HEADING_PENALTY",
    "N_STATE",
    "PENALTY",
    "initial_state",
    "numba_evaluate",
    "numba_scalar_evaluate",
    "numpy_evaluate",
    "scipy_solve_ivp_ise",
    "time_major",
    "vector_field",
]
