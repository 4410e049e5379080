"""The six tuned gains (docs/model.md §9), as one NamedTuple pytree.

The same object goes to ``jax.vmap`` (a batch of gain sets is a ``Gains`` whose
leaves carry a leading axis), ``jax.grad`` (the gradient is a ``Gains``), optax
(a ``Gains`` is a valid parameter pytree) and the genetic algorithm (through
:func:`jaxquad.tuning.genome_to_gains`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


class Gains(NamedTuple):
    """Guidance and I&I gains, all strictly positive (units 1/s, 1/s^2 or 1).

    A NamedTuple pytree: each leaf is a scalar (one gain set) or an array whose leading
    axes batch gain sets (every leaf the same shape); the computation runs in the gains'
    dtype.

    Attributes:
        lambda_v: law 1 error-dynamics rate, eq. 4 / 8 [1/s].
        alpha_v: law 2 stiffness, eq. 15 [1/s^2].
        mu_v: law 2 damping, eq. 15 [1/s].
        lam: I&I manifold attraction rate lambda, eq. 37 [1/s].
        k_v: I&I target-system potential gain kV, eq. 39 [1/s^2].
        k_q: I&I target-system damping gain kQ, eq. 39 [1/s].
    """

    lambda_v: jnp.ndarray | float
    alpha_v: jnp.ndarray | float
    mu_v: jnp.ndarray | float
    lam: jnp.ndarray | float
    k_v: jnp.ndarray | float
    k_q: jnp.ndarray | float

    @classmethod
    def paper(cls, dtype=None) -> Gains:
        """The paper's GA result (section V): 5, 5, 0.5, 30, 7, 3.

        Args:
            dtype: the leaves' dtype (default: JAX's default float).

        Returns:
            The :class:`Gains` of scalar arrays.
        """
        return cls.from_values((5.0, 5.0, 0.5, 30.0, 7.0, 3.0), dtype=dtype)

    @classmethod
    def from_values(cls, values, dtype=None) -> Gains:
        """Build from six numbers in field order.

        Args:
            values: six numbers (or arrays), in the order of :attr:`_fields`.
            dtype: the leaves' dtype (default: inferred by ``jnp.asarray``).

        Returns:
            The :class:`Gains`, each value as a JAX array of ``dtype``.
        """
        return cls(*(jnp.asarray(v, dtype=dtype) for v in values))

    @classmethod
    def from_dict(cls, mapping: dict, base: Gains | None = None, dtype=None) -> Gains:
        """Build from a ``{field: value}`` mapping; missing fields come from ``base``.

        Args:
            mapping: {field name: number}; any subset of the six fields.
            base: the gains of the fields ``mapping`` leaves out (default: :meth:`paper`).
            dtype: the dtype of the values taken from ``mapping`` (and of the default
                ``base``).

        Returns:
            The :class:`Gains`, ``mapping``'s values as scalar arrays of ``dtype``.

        Raises:
            ValueError: naming an unknown field.
        """
        base = cls.paper(dtype) if base is None else base
        unknown = sorted(set(mapping) - set(cls._fields))
        if unknown:
            raise ValueError(
                f"gains: unknown field {unknown[0]!r}; accepted: {', '.join(cls._fields)}"
            )
        vals = base._asdict()
        vals.update({k: jnp.asarray(float(v), dtype=dtype) for k, v in mapping.items()})
        return cls(**vals)

    def to_dict(self) -> dict[str, float]:
        """Plain ``{field: float}`` for JSON (scalar gains only).

        Returns:
            {field name: float}, in field order.

        Raises:
            TypeError: for batched gains (a leaf with more than one element).
        """
        return {k: float(v) for k, v in self._asdict().items()}


def check_gains(gains: Gains) -> None:
    """Raise ``ValueError`` naming the first non-finite or non-positive gain.

    Only concrete values are checked; under ``jit``/``grad``/``vmap`` tracing the
    check is skipped (the caller's responsibility there).
    """
    import jax

    for name, value in gains._asdict().items():
        if isinstance(value, jax.core.Tracer):
            continue
        arr = jnp.asarray(value)
        if not bool(jnp.all(jnp.isfinite(arr))) or not bool(jnp.all(arr > 0)):
            bad = float(jnp.ravel(arr)[0]) if arr.size == 1 else "array"
            raise ValueError(
                f"gains.{name}: must be finite and > 0 (accepted range (0, inf)), got {bad}"
            )
