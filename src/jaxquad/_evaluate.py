"""Batched evaluation (docs/model.md §10): the costs of a batch of winds (and optionally
of gain sets, plants and control delays), ``vmap``-ed at this edge over the unbatched scan
of :mod:`jaxquad._rollout`, sharded across devices with ``shard_map`` and flown in chunks
of at most ``CHUNK`` flights per device. The per-flight arguments (the plant and the delay
in steps) travel together as one pytree, batched or not."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.sharding import AxisType, PartitionSpec

from jaxquad._config import Config, Physical
from jaxquad._cost import Costs
from jaxquad._gains import Gains
from jaxquad._rollout import (
    _check_inputs,
    _check_plant,
    _delay_steps,
    _dtype_of,
    _simulate,
    loop_config,
    path_grid,
)
from jaxquad._wind import Wind


@functools.cache
def batch_mesh():
    """A one-axis mesh ("batch") over all devices (None on one device)."""
    if jax.device_count() == 1:
        return None
    return jax.make_mesh((jax.device_count(),), ("batch",), axis_types=(AxisType.Auto,))


CHUNK = 1024  # flights per device and per pass: a batch beyond this is flown in chunks


def _chunked(over_winds, chunk: int, plant_axis):
    """``over_winds`` over the flat wind axis in chunks of ``chunk`` flights (``lax.map``),
    so a large batch keeps the throughput of one whose working set fits in cache. The
    last chunk is padded with copies of the last flight; each flight's arithmetic is the
    same, so the results are bitwise those of one pass."""

    def run(gains, winds, plant, refs):
        n = winds.speed.shape[0]
        if n <= chunk:
            return over_winds(gains, winds, plant, refs)
        n_chunks = -(-n // chunk)

        def blocks(a):
            a = jnp.concatenate([a, jnp.repeat(a[-1:], n_chunks * chunk - n, axis=0)])
            return a.reshape(n_chunks, chunk, *a.shape[1:])

        plants = jax.tree.map(blocks, plant) if plant_axis == 0 else None
        out = jax.lax.map(
            lambda wp: over_winds(gains, wp[0], plant if wp[1] is None else wp[1], refs),
            (jax.tree.map(blocks, winds), plants),
        )
        # (chunks, [G,] chunk) -> ([G,] chunks * chunk)[..., :n]
        lead = jnp.ndim(gains.lambda_v)
        return jax.tree.map(
            lambda a: jnp.moveaxis(a, 0, lead).reshape(*a.shape[1 : 1 + lead], -1)[..., :n], out
        )

    return run


@functools.partial(jax.jit, static_argnames="chunk")
def _evaluate_jit(gains, config, winds, nominal, plant, refs, chunk=CHUNK):
    """``plant``: the per-flight pytree (Physical, delay in steps or None), leaves all
    scalars or all with the flat wind axis; ``refs``: the reference grid every flight
    flies (``config`` is the loop's :func:`~jaxquad._rollout.loop_config`)."""
    plant_axis = 0 if jnp.ndim(plant[0].mass) > 0 else None

    def one(g, w, p, refs):
        return _simulate(g, config, w, nominal, p[0], False, p[1], refs)[0]

    def each(gains, winds, plant, refs):
        # a copy of the gains per flight: in reverse mode their cotangents then add up per
        # flight in the scan's carry and are summed over the batch once, after the scan,
        # not reduced across the batch in every step (docs/model.md §10)
        gains = jax.tree.map(lambda g: jnp.broadcast_to(g, winds.speed.shape), gains)
        return jax.vmap(one, in_axes=(0, 0, plant_axis, None))(gains, winds, plant, refs)

    def over_winds(gains, winds, plant, refs):
        if jnp.ndim(gains.lambda_v) == 0:
            return each(gains, winds, plant, refs)
        return jax.vmap(each, in_axes=(0, None, None, None))(gains, winds, plant, refs)

    local = _chunked(over_winds, chunk, plant_axis)
    mesh = batch_mesh()
    if mesh is None or winds.speed.shape[0] < jax.device_count():
        return local(gains, winds, plant, refs)
    # each device flies its slice of the winds (and plants) in chunks; gains are replicated
    w_axis = PartitionSpec("batch")
    p_axis = w_axis if plant_axis == 0 else PartitionSpec()
    out_axis = (
        PartitionSpec("batch") if jnp.ndim(gains.lambda_v) == 0 else PartitionSpec(None, "batch")
    )
    sharded = jax.shard_map(
        local, mesh=mesh, in_specs=(PartitionSpec(), w_axis, p_axis, PartitionSpec()),
        out_specs=out_axis, check_vma=False,
    )  # fmt: skip
    return sharded(gains, winds, plant, refs)


def _pad_to_devices(tree, n):
    """Repeat the last flight so a flat batch of n divides evenly across devices (a
    batch smaller than the device count stays on one device)."""
    pad = -n % jax.device_count()
    if pad == 0 or n < jax.device_count():
        return tree
    return jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]), tree)


def evaluate(
    gains: Gains,
    config: Config,
    winds: Wind,
    phys: Physical | None = None,
    *,
    delay=None,
    chunk: int = CHUNK,
) -> Costs:
    """Costs of every flight of a batch, without time series.

    Differentiable in the gains; safe under ``vmap`` and ``grad`` (the input checks skip
    traced values). The computation runs in the gains' dtype. With more than one device
    the wind batch is sharded across ``jax.devices()`` automatically.

    Args:
        gains: :class:`Gains` with scalar leaves, or leaves with common batch axes G
            (every gain set flies every wind, with the same gusts).
        config: the scenario.
        winds: a :class:`Wind` whose leaves carry batch axes L (e.g. from
            :func:`jaxquad.wind_batch`).
        phys: the plant, a :class:`Physical` with scalar leaves (one plant for every
            flight) or leaves of shape L (one plant per flight, e.g. from
            :func:`jaxquad.scaled_physical`); default the Config's, with
            ``mass_scale``/``drag_scale`` on top. The controller always uses the Config's
            nominal vehicle (docs/model.md §15).
        delay: the control delay [s] flown instead of ``config.delay``, a scalar or one
            per flight (shape L), each a whole multiple of dt in [0, ``config.delay``]:
            the Config's delay sizes the delay line, and every delay up to it flies the
            same compiled loop (docs/model.md §14).
        chunk: the most flights each device flies in one pass (a throughput setting; a
            flight's costs can differ in the last bits with its place in a pass, as
            XLA:CPU vectorises them).

    Returns:
        :class:`Costs` whose leaves have the leading axes G + L.

    Raises:
        ValueError: for gains that are not finite and > 0 or whose leaves differ in shape,
            a bad wind, a ``phys`` or ``delay`` of another shape than a scalar or L, a
            delay off the grid or outside [0, ``config.delay``], or a ``chunk`` that is
            not a positive integer.
    """
    args, kwargs, finish = _call(gains, config, winds, phys, delay, chunk)
    return finish(_evaluate_jit(*args, **kwargs))


def _call(gains, config, winds, phys, delay, chunk):
    """The checked, flattened arguments of :func:`_evaluate_jit` for an :func:`evaluate`
    call, and the function that shapes its costs back."""
    gshape, wshape = _check_inputs(gains, config, winds)
    dtype = _dtype_of(gains)
    plant = config.plant_physical(phys, dtype)
    batched = _check_plant(plant, wshape)
    steps, batched_delay = _delay_steps(delay, config, wshape)
    if batched or batched_delay:  # one per-flight axis for the plant and the delay
        plant = jax.tree.map(lambda a: jnp.broadcast_to(a, wshape), plant)
        steps = None if steps is None else jnp.broadcast_to(steps, wshape)
        batched = True

    def flat(a):
        return jnp.reshape(a, (-1, *jnp.shape(a)[len(wshape) :]))

    flat_w = jax.tree.map(flat, winds)
    n_w = jnp.shape(flat_w.speed)[0]
    flat_w = _pad_to_devices(flat_w, n_w)
    per_flight = (plant, steps)
    if batched:
        per_flight = _pad_to_devices(jax.tree.map(flat, per_flight), n_w)
    flat_g = gains if gshape == () else jax.tree.map(lambda a: jnp.reshape(a, (-1,)), gains)
    if not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"evaluate: chunk must be a positive integer, got {chunk!r}")
    args = (
        flat_g, loop_config(config), flat_w, config.physical(dtype), per_flight,
        path_grid(config, dtype),
    )  # fmt: skip

    def finish(costs):
        return jax.tree.map(lambda a: jnp.reshape(a[..., :n_w], (*gshape, *wshape)), costs)

    return args, {"chunk": chunk}, finish


def lower(gains, config, winds, phys=None, *, delay=None, chunk: int = CHUNK):
    """The lowered program (``jax.stages.Lowered``) that :func:`evaluate` runs for these
    arguments: ``.compile()`` gives the executable, its HLO and memory analysis. The one
    seam through which the benchmarks read the compiled loop."""
    args, kwargs, _ = _call(gains, config, winds, phys, delay, chunk)
    return _evaluate_jit.lower(*args, **kwargs)
