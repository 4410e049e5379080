"""The gradient refinement (docs/tuning.md): Adam steps through the differentiable
rollout that are kept only where the job's objective falls.

The gradient of J cannot see the divergence penalty's cliff: a step that crosses it makes
one flight cost the penalty, and J jumps. So each step is a proposal. From the iterate x
with objective J(x), Adam (optax, after global-norm clipping) proposes an update u; the
candidates x + u, x + u / 2, ..., x + u / 2^backtracks (each clipped to the log-bounds)
are flown in turn with the forward objective, and the first whose J is below J(x) is
kept. A step none of whose candidates improves is rejected and ends the refinement: the
iterate, and so the refinement's result, never has a J above its start.

:func:`init` and :func:`step` are a pure pair over :class:`RefineState` (optax style);
``value_and_grad`` and ``objective`` are the job's compiled J (``make_objective``).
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


def step(state: RefineState, value_and_grad, objective, opt, lower, upper, backtracks=3):
    """One refinement step: (new state, row). ``row``: {"objective" (the kept J after the
    step), "grad_norm", "tries" (candidates flown), "accepted"}. A rejected step leaves
    params and objective as they were (only the step count and Adam's moments move)."""
    _, g = value_and_grad(state.params)
    g = jnp.where(jnp.isfinite(g), g, 0.0)
    update, opt_state = opt.update(g, state.opt_state, state.params)
    params, j = state.params, state.objective
    accepted, tries = False, 0
    for k in range(backtracks + 1):
        cand = jnp.clip(optax.apply_updates(state.params, update * 0.5**k), lower, upper)
        j_cand = objective(cand)
        tries += 1
        if bool(j_cand < state.objective):
            params, j, accepted = cand, jnp.asarray(j_cand, state.objective.dtype), True
            break
    new = RefineState(params, j, opt_state, state.step + 1)
    row = {
        "objective": float(j),
        "grad_norm": float(optax.tree.norm(g)),
        "tries": tries,
        "accepted": accepted,
    }
    return new, row
