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
    """The tuned subset ``names`` of ``gains`` as log-gains, (D,)."""
    return jnp.log(jnp.stack([jnp.asarray(getattr(gains, n)) for n in names]))


def genome_to_gains(genome, names, base: jq.Gains) -> jq.Gains:
    """Gains with the tuned fields exp(genome) and the rest from ``base``. Works on a
    (D,) genome or a (P, D) population (leaves then carry the leading P axis)."""
    genome = jnp.asarray(genome)
    values = {n: jnp.exp(genome[..., i]) for i, n in enumerate(names)}
    batch = genome.shape[:-1]
    rest = {
        n: jnp.broadcast_to(jnp.asarray(getattr(base, n), genome.dtype), batch)
        for n in jq.Gains._fields
        if n not in values
    }
    return jq.Gains(**values, **rest)
