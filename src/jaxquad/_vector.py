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


def computed_once(tree, one):
    """``tree`` (a pytree of arrays) divided by ``one``, a run-time array equal to 1: the
    same values, bit for bit, computed once per flight instead of once per reader.

    XLA:CPU's fusion pass copies a cheap elementwise producer into every kernel that reads
    it, so a value that the 12 components of the rigid body's derivative share is evaluated
    12 times per flight. A floating-point division counts as expensive there and is never
    copied, so the quotient is computed in one kernel and read from memory by the others
    (docs/performance.md, "Values computed once"). ``one`` must be known only at run time
    (the loop passes ``plant.mass / plant.mass``): a constant 1 would be folded away.
    ``one=None`` returns ``tree`` itself."""
    if one is None:
        return tree
    return jax.tree.map(lambda a: a / one, tree)
