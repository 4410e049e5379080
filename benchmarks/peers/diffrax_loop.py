"""The diffrax peer: jaxquad's own closed-loop vector field (``jaxquad.vector_field``)
integrated by ``diffrax.diffeqsolve``, as a diffrax user would fly it. Optional: needs
``diffrax`` (the ``peers`` extra); importing this module without it raises ImportError.

One flight: the flat state of ``jaxquad.initial_state``, f(t, x) = ``jaxquad.vector_field``
(the reference at t, the wind of ``jaxquad.wind_grid`` linear in t), ``RK4`` (the classical
tableau on diffrax's ``AbstractERK``: diffrax ships no RK4) with ``ConstantStepSize`` at
the Config's dt, or ``Tsit5`` with a ``PIDController`` landing on the wind grid's kinks
(``jump_ts``); only y(T) is saved, and the ISE is its accumulator / T. Not in it:
jaxquad's divergence test and freeze (the benchmark's flights do not diverge) and its
peak-pitch and effort statistics. Sampled control is not an ODE and is refused.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import AxisType, PartitionSpec

import jaxquad as jq

SOLVERS = ("rk4", "tsit5")


class RK4(diffrax.AbstractERK):
    """Classical RK4 on diffrax's explicit-RK machinery (``ConstantStepSize`` only)."""

    tableau: ClassVar[diffrax.ButcherTableau] = diffrax.ButcherTableau(
        c=np.array([0.5, 0.5, 1.0]),
        b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
        b_error=np.zeros(4),
        a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
    )
    interpolation_cls: ClassVar[Callable] = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        return 4


def solve_one(gains, config, wind, *, solver="rk4", rtol=1e-6, atol=1e-9, ts=None):
    """(ISE, diffrax Solution) of one flight (unbatched ``wind``) in the gains' dtype; the
    Solution's ``ys`` are the states at ``ts`` (default: at T only)."""
    if config.control != "continuous":
        raise ValueError("diffrax peer: sampled control is not an ODE; use control='continuous'")
    if solver not in SOLVERS:
        raise ValueError(f"diffrax peer: solver must be one of {SOLVERS}, got {solver!r}")
    dtype = jnp.result_type(*jax.tree.leaves(gains), float)
    gains = jq.Gains(*(jnp.asarray(g, dtype) for g in gains))
    grid = jq.wind_grid(wind, config, dtype)
    ref0 = jax.tree.map(
        lambda a: a[0], jq.reference_grid(config.replace(duration=config.dt), dtype)
    )
    x0, delta0 = jq.initial_state(ref0, grid[0], gains, config, dtype)
    term = diffrax.ODETerm(lambda t, x, g: jq.vector_field(t, x, gains, config, g, delta0))
    n, dt = config.n_steps, jnp.asarray(config.dt, dtype)
    if solver == "rk4":
        method, control, max_steps = RK4(), diffrax.ConstantStepSize(), n + 16
    else:
        jumps = jnp.arange(1, n, dtype=dtype) * dt
        method, max_steps = diffrax.Tsit5(), 8 * n
        control = diffrax.PIDController(rtol=rtol, atol=atol, jump_ts=jumps)
    sol = diffrax.diffeqsolve(
        term, method, t0=jnp.asarray(0.0, dtype), t1=n * dt, dt0=dt, y0=x0, args=grid,
        saveat=diffrax.SaveAt(t1=True) if ts is None else diffrax.SaveAt(ts=ts),
        stepsize_controller=control, max_steps=max_steps,
    )  # fmt: skip
    return sol.ys[-1, -3] / config.duration, sol


@functools.cache
def make_evaluate(config, solver: str = "rk4", rtol: float = 1e-6, atol: float = 1e-9):
    """A jitted ``(gains, winds) -> (ise (B,), solver steps (B,))``: ``vmap`` of
    :func:`solve_one` over a flat wind batch, sharded across the devices by ``shard_map``
    as ``jaxquad.evaluate`` shards (the batch must divide by the device count)."""

    def one(gains, wind):
        ise, sol = solve_one(gains, config, wind, solver=solver, rtol=rtol, atol=atol)
        return ise, sol.stats["num_steps"]

    batched = jax.vmap(one, in_axes=(None, 0))
    if jax.device_count() > 1:
        mesh = jax.make_mesh((jax.device_count(),), ("batch",), axis_types=(AxisType.Auto,))
        batched = jax.shard_map(
            batched, mesh=mesh, in_specs=(PartitionSpec(), PartitionSpec("batch")),
            out_specs=PartitionSpec("batch"), check_vma=False,
        )  # fmt: skip
    return jax.jit(batched)
