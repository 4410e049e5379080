"""The gradient refinement (docs/tuning.md): Adam steps through the differentiable
rollout that are kept only where the job's objective falls.

The gradient of J cannot see the divergence penalty's cliff: a step that crosses it makes
one flight cost the penalty, and J jumps. So each step is a proposal. From the iterate x
with objective J(x), Adam (optax, after global-norm clipping) proposes an update u; the
candidates x + u, x + u / 2, ..., x + u / 2^backtracks (each clipped to the log-bounds,
:func:`candidates`) are flown together, in one batched call of the forward objective,
and the first in that order whose J is below J(x) is kept: the candidate a backtracking
line search that flies them one after another would keep, found without a host sync per
candidate. A step none of whose candidates improves is rejected and ends the refinement:
the iterate, and so the refinement's result, never has a J above its start.

:func:`init` and :func:`step` are a pure pair over :class:`RefineState` (optax style);
``value_and_grad`` is the job's compiled J with its gradient and ``objectives`` its
population objective's J ((K, D) genomes -> (K,); ``make_objective``), which gives J(x)
too (:func:`start_objective`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax


class RefineState(NamedTuple):
    """The refinement's carry (a pytree), from :func:`init` and :func:`step`.

    Attributes:
        params: the kept iterate (D,), log-gains.
        objective: J(params), a scalar.
        opt_state: the optax state of clip_by_global_norm + adam.
        step: the steps taken, a scalar int32.
    """

    params: jax.Array  # (D,) log-gains, the kept iterate
    objective: jax.Array  # () J(params)
    opt_state: Any  # optax state of clip_by_global_norm + adam
    step: jax.Array  # () int32, steps taken


def optimizer(learning_rate: float, clip_norm: float):
    """Adam on the log-gains after global-norm clipping."""
    return optax.chain(optax.clip_by_global_norm(clip_norm), optax.adam(learning_rate))


def init(params, objective, opt) -> RefineState:
    """The state at ``params`` whose objective is ``objective`` (J(params))."""
    objective = jnp.asarray(objective, params.dtype)
    return RefineState(params, objective, opt.init(params), jnp.asarray(0, jnp.int32))


def start_objective(params, objectives, backtracks: int) -> jax.Array:
    """J(params) from ``objectives``, in the batched call that flies the steps' candidates
    (the same compiled shape, ``backtracks + 1`` rows of ``params``): the start's J and the
    candidates' then come from one program and compare like with like."""
    return objectives(jnp.broadcast_to(params, (backtracks + 1, params.shape[-1])))[0]


def candidates(params, update, lower, upper, backtracks: int) -> jax.Array:
    """The step's candidates in backtracking order, (backtracks + 1, D): row k is
    ``params + update / 2^k`` clipped to [lower, upper]. A halving is exact in floating
    point, so row k is bitwise the candidate flown k-th by a sequential line search."""
    scale = jnp.asarray([0.5**k for k in range(backtracks + 1)], update.dtype)  # exact

    def one(s):
        return jnp.clip(optax.apply_updates(params, update * s), lower, upper)

    return jax.vmap(one)(scale)


def first_improving(js, objective) -> tuple[jax.Array, jax.Array]:
    """(index of the first candidate whose J is below ``objective``, whether there is one);
    a NaN J never improves. ``js``: (K,) the candidates' J in backtracking order."""
    better = js < objective
    return jnp.argmax(better), jnp.any(better)


def step(state: RefineState, value_and_grad, objectives, opt, lower, upper, backtracks=3):
    """One refinement step: (new state, row).

    Args:
        state: the iterate.
        value_and_grad: genome (D,) -> (J, dJ/dgenome).
        objectives: genomes (K, D) -> (K,) J, the candidates' J in one batched call.
        opt: the optax transformation (:func:`optimizer`).
        lower, upper: (D,) the log-bounds.
        backtracks: the halvings of the update (``backtracks + 1`` candidates).

    Returns:
        (the new state, ``row``): {"objective" (the kept J after the step), "grad_norm",
        "tries" (the kept candidate's position in backtracking order, counted from 1, or
        ``backtracks + 1`` for a rejected step: the candidates a sequential line search
        flies), "accepted"}. A rejected step leaves params and objective as they were
        (only the step count and Adam's moments move).
    """
    _, g = value_and_grad(state.params)
    g = jnp.where(jnp.isfinite(g), g, 0.0)
    update, opt_state = opt.update(g, state.opt_state, state.params)
    cands = candidates(state.params, update, lower, upper, backtracks)
    js = jnp.asarray(objectives(cands), state.objective.dtype)
    k, accepted = first_improving(js, state.objective)
    params = jnp.where(accepted, cands[k], state.params)
    j = jnp.where(accepted, js[k], state.objective)
    new = RefineState(params, j, opt_state, state.step + 1)
    accepted = bool(accepted)
    row = {
        "objective": float(j),
        "grad_norm": float(optax.tree.norm(g)),
        "tries": int(k) + 1 if accepted else backtracks + 1,
        "accepted": accepted,
    }
    return new, row
