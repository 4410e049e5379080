"""The genome: the tuned subset of :class:`jaxquad.Gains` as one flat vector of log-gains
(evosax style), and back. Searching log-gains keeps every gain positive (docs/model.md §9)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

import jaxquad as jq

# the gains each law flies (law 1: eq. 8, law 2: eqs. 15-19, both: the I&I gains, eq. 40)
LAW_GAINS = {
    1: ("lambda_v", "lam", "k_v", "k_q"),
    2: ("alpha_v", "mu_v", "lam", "k_v", "k_q"),
    "both": ("lambda_v", "alpha_v", "mu_v", "lam", "k_v", "k_q"),
}


def gains_to_genome(gains: jq.Gains, names) -> jax.Array:
    """The tuned subset of a gain set as log-gains.

    Args:
        gains: scalar :class:`jaxquad.Gains`.
        names: the tuned fields, in genome order (e.g. ``Job.tune``).

    Returns:
        The genome log(gains) (D,), D = ``len(names)``, in the gains' dtype.
    """
    return jnp.log(jnp.stack([jnp.asarray(getattr(gains, n)) for n in names]))


def genome_to_gains(genome, names, base: jq.Gains) -> jq.Gains:
    """The gains of a genome: the tuned fields exp(genome), the rest from ``base``.

    Args:
        genome: log-gains (D,), or a population (P, D).
        names: the tuned fields, in genome order.
        base: the gains of the untuned fields (scalar leaves).

    Returns:
        :class:`jaxquad.Gains` in the genome's dtype: scalar leaves for a (D,) genome,
        leaves with the leading P axis for a population.
    """
    genome = jnp.asarray(genome)
    values = {n: jnp.exp(genome[..., i]) for i, n in enumerate(names)}
    batch = genome.shape[:-1]
    rest = {
        n: jnp.broadcast_to(jnp.asarray(getattr(base, n), genome.dtype), batch)
        for n in jq.Gains._fields
        if n not in values
    }
    return jq.Gains(**values, **rest)
