"""The diffrax peer: jaxquad's OWN closed-loop vector field integrated by ``diffrax``.

An independent integrator on the same field, so it is both a JAX competitor and a
reference for jaxquad's RK4 scan (``tests/test_jax_peers.py``). Optional: needs
``diffrax`` (the ``peers`` extra); importing this module without it raises ImportError.

What one flight is, for the default ``jaxquad.Config()`` (any continuous-control Config
works; sampled control is not an ODE and is refused):

- the state is the loop's :class:`jaxquad._closed_loop.Blocks` pytree (vehicle, q, speed
  and heading filters, the three ISE accumulators), the layout jaxquad's scan carries;
- the vector field f(t, y) is :func:`jaxquad._closed_loop.block_field` with the reference
  sampled at t (:func:`jaxquad.reference`, the path's value and derivatives by ``jvp``)
  and the wind linearly interpolated at t on the flight's grid (``jaxquad.wind_grid``,
  the gusts jaxquad's own scan draws): what :func:`jaxquad.vector_field` computes, on the
  blocks instead of a flat vector;
- ``diffrax.diffeqsolve`` with :class:`RK4` (the classical tableau on diffrax's
  ``AbstractERK``; diffrax ships no RK4) and ``ConstantStepSize`` at the Config's dt (one
  step = four field evaluations, as in jaxquad's scan), or ``Tsit5`` with a
  ``PIDController`` (adaptive), saving only y(T); the ISE is the accumulator / T.

Not in the diffrax flight: jaxquad's divergence test and freeze after every step, and its
peak-pitch, saturation and effort statistics (the benchmark's flights do not diverge).
:func:`make_evaluate` returns a jitted batch function (``vmap`` over flights, sharded
across devices with ``shard_map`` as ``jaxquad.evaluate`` shards).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec

from jaxquad import Config, Gains, Wind, initial_state, reference, wind_grid
from jaxquad._closed_loop import block_field, split
from jaxquad._evaluate import batch_mesh
from jaxquad._paths import path_function
from jaxquad._wind import wind_at

__all__ = ["RK4", "SOLVERS", "make_evaluate", "solve_one"]

SOLVERS = ("rk4", "tsit5")


class RK4(diffrax.AbstractERK):
    """The classical 4-stage Runge-Kutta method (diffrax 0.7 ships none): diffrax's own
    explicit-RK machinery on the classical tableau, for ``ConstantStepSize`` only (no
    embedded error estimate). Stages: f(t, y), f(t + h/2, y + h/2 k1), f(t + h/2,
    y + h/2 k2), f(t + h, y + h k3); y1 = y + h (k1 + 2 k2 + 2 k3 + k4) / 6, as jaxquad."""

    tableau: ClassVar[diffrax.ButcherTableau] = diffrax.ButcherTableau(
        c=np.array([0.5, 0.5, 1.0]),
        b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
        b_error=np.zeros(4),
        a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
    )
    interpolation_cls: ClassVar[Callable] = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        return 4


def _field(config: Config, gains: Gains, nominal, delta0, dtype):
    """f(t, y, grid): the closed loop on Blocks with the reference and wind at t."""
    p_fn = path_function(config)

    def f(t, y, grid):
        t = jnp.asarray(t, dtype)
        ref = reference(p_fn, t)
        w = wind_at(t, grid, config.dt)
        return block_field(y, ref, w, gains, nominal, nominal, delta0, config)[0]

    return f


def solve_one(gains: Gains, config: Config, wind: Wind, *, solver="rk4", rtol=1e-6, atol=1e-9,
              ts=None, max_steps=None):  # fmt: skip
    """One flight (unbatched ``wind``) by ``diffrax.diffeqsolve``, in the gains' dtype.

    Returns ``(ise, sol)``: the ISE (paper eq. 42) and diffrax's Solution, whose ``ys`` are
    the Blocks at ``ts`` (default: only at T) and whose ``stats`` count the steps."""
    if config.control != "continuous":
        raise ValueError("diffrax peer: sampled control is not an ODE; use control='continuous'")
    if solver not in SOLVERS:
        raise ValueError(f"diffrax peer: solver must be one of {SOLVERS}, got {solver!r}")
    dtype = jnp.result_type(*jax.tree.leaves(gains), float)
    gains = Gains(*(jnp.asarray(g, dtype) for g in gains))
    nominal = config.physical(dtype)
    grid = wind_grid(wind, config, dtype)
    ref0 = reference(path_function(config), jnp.asarray(0.0, dtype))
    x0, delta0 = initial_state(ref0, grid[0], gains, config, dtype)
    term = diffrax.ODETerm(_field(config, gains, nominal, delta0, dtype))
    if solver == "rk4":
        method, control = RK4(), diffrax.ConstantStepSize()
        max_steps = config.n_steps + 16 if max_steps is None else max_steps
    else:
        # the gusty wind is piecewise linear: its kinks at t_k are jumps of the field's
        # derivative, which an adaptive step must land on (jump_ts) rather than resolve
        jumps = jnp.arange(1, config.n_steps, dtype=dtype) * jnp.asarray(config.dt, dtype)
        method = diffrax.Tsit5()
        control = diffrax.PIDController(rtol=rtol, atol=atol, jump_ts=jumps)
        max_steps = 8 * config.n_steps if max_steps is None else max_steps
    saveat = diffrax.SaveAt(t1=True) if ts is None else diffrax.SaveAt(ts=ts)
    sol = diffrax.diffeqsolve(
        term, method, t0=jnp.asarray(0.0, dtype), t1=jnp.asarray(config.n_steps * config.dt, dtype),
        dt0=jnp.asarray(config.dt, dtype),
        y0=split(x0, config), args=grid, saveat=saveat, stepsize_controller=control,
        max_steps=max_steps,
    )  # fmt: skip
    return sol.ys.cost[-1, 0] / config.duration, sol


@functools.cache
def make_evaluate(config: Config, solver: str = "rk4", rtol: float = 1e-6, atol: float = 1e-9):
    """A jitted ``(gains, winds) -> (ise (B,), solver steps (B,))`` for a flat wind batch
    (the steps accepted and rejected):
    ``vmap`` of :func:`solve_one` over the flights, and with several devices the batch
    sharded across them by ``shard_map`` (the batch must divide by the device count)."""

    def one(gains, wind):
        ise, sol = solve_one(gains, config, wind, solver=solver, rtol=rtol, atol=atol)
        return ise, sol.stats["num_steps"]

    batched = jax.vmap(one, in_axes=(None, 0))
    mesh = batch_mesh()
    if mesh is not None:
        batched = jax.shard_map(
            batched, mesh=mesh, in_specs=(PartitionSpec(), PartitionSpec("batch")),
            out_specs=PartitionSpec("batch"), check_vma=False,
        )  # fmt: skip
    return jax.jit(batched)
