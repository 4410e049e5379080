"""A vector's components, read in one op (docs/model.md §10). Unbatched.

The model reads the components of its small vectors (a state block, the inputs u, a
filter's state) through :func:`unstack` instead of one index read per component. The
values are the same. The difference is in reverse mode: a ``lax.split`` transposes to a
single concatenate of the components' cotangents, where n index reads transpose to n
``pad`` ops and their sum, each its own kernel on XLA:CPU (``python -m
benchmarks.profile_grad`` counts them).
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
