"""A vector's components, read in one op, and values computed once (docs/model.md §10).
Unbatched.

The model reads the components of its small vectors (a state block, the inputs u, a
filter's state) through :func:`unstack` instead of one index read per component. The
values are the same. The difference is in reverse mode: a ``lax.split`` transposes to a
single concatenate of the components' cotangents, where n index reads transpose to n
``pad`` ops and their sum, each its own kernel on XLA:CPU (``python -m benchmarks
profile --grad`` counts them).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def unstack(a) -> tuple:
    """The n components of a vector (n,), as n scalars (an empty tuple for n = 0)."""
    n = a.shape[0]
    return tuple(jnp.squeeze(c, 0) for c in jax.lax.split(a, (1,) * n)) if n else ()


def split(a, sizes) -> tuple:
    """A vector cut into consecutive pieces of the given sizes (they sum to its length)."""
    return tuple(jax.lax.split(a, tuple(sizes)))


def run_time_one(k, dtype):
    """1 in ``dtype``, computed as (k + 1) / (k + 1) from ``k``, the scan's step index.

    The index is the loop's own counter, so the value is known only at run time whatever
    the caller traces around the loop (a user's ``jit`` makes the plant's constants and the
    reference grid compile-time constants, but never a loop counter): XLA cannot fold it,
    and :func:`computed_once` keeps its effect under every transformation."""
    kf = (k + 1).astype(dtype)
    return kf / kf


def computed_once(tree, one):
    """``tree`` (a pytree of arrays) divided by ``one``, a run-time array equal to 1: the
    same values (a / 1 = a), computed once per state instead of once per reader.

    XLA:CPU's fusion pass copies a cheap elementwise producer into every kernel that reads
    it, so a value that the 12 components of the rigid body's derivative share is evaluated
    12 times per state. A floating-point division counts as expensive there and is never
    copied, so the quotient is computed in one kernel and read from memory by the others
    (docs/model.md §10, "Values computed once"). ``one`` must be known only at run time
    (the loop passes :func:`run_time_one`): a constant 1 would be folded away. The values
    are equal; the compiled program is not, and XLA's different fusion (multiply-adds
    contracted otherwise) moves a flight's last bits: the rigid-body ISE by about 1e-6
    relative in float32 and 1e-15 in float64 against an identity in its place.
    ``one=None`` returns ``tree`` itself."""
    if one is None:
        return tree
    return jax.tree.map(lambda a: a / one, tree)
