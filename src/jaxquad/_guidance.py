"""Planar guidance laws (paper section III-B; docs/model.md §5). Unbatched.

eps = p_xy - p_ref_xy (2,), S = [[0, chi_ref_dot], [-chi_ref_dot, 0]]. In the plane S
commutes with R_ref, so the paper's frame algebra reduces to:

* law 1, eq. 8 with Lambda_i of eq. 14: V_c = V_ref - (lambda_v I + S) eps;
* law 2, eqs. 15-19: V_c = V_ref - M_i eps - A_i q + Delta0, q_dot = eps, with
  M_i = mu_v I + 2 S and A_i = alpha_v I + mu_v S + S^2 + S_dot (the paper's printed
  lower-right entry of A_i carries a spurious -chi_ref_ddot; docs/model.md §22), or eq.
  18 integrated exactly on any path (``law2_integral="exact"``, docs/model.md §5):
  V_c = V_ref - M_i eps - q + Delta0, q_dot = (A_i - M_i_dot) eps.

Law 1 may start bumpless (``law1_start="bumpless"``, docs/model.md §5): V_c = law 1 + q
with q(0) = v_loop(0) - V_c,1(0) fading as q_dot = -q / tau. So every law keeps its own
2-vector q in the same place of the state. :func:`guidance_law` resolves a Config's law
and its forms once, into the :class:`Law` the closed loop calls.

The commands for the controller are ||V_c|| and a gated heading-filter input that is
NaN-free in value and gradient at V_c = 0.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from jaxquad._trig import atan2


def _skew_apply(c, e):
    """S e for S = [[0, c], [-c, 0]]."""
    return jnp.stack([c * e[1], -c * e[0]])


def law1_velocity(eps, ref, gains):
    """Eq. 8: V_c = V_ref - Lambda_i eps, Lambda_i = [[lambda_v, chi_dot], [-chi_dot, lambda_v]]."""
    return ref.v[:2] - gains.lambda_v * eps - _skew_apply(ref.chi_dot, eps)


def law2_m_apply(eps, ref, gains):
    """M_i eps = mu_v eps + 2 S eps (eq. 16)."""
    return gains.mu_v * eps + 2 * _skew_apply(ref.chi_dot, eps)


def law2_matrices_apply(eps, q, ref, gains, a_form="derived"):
    """M_i eps + A_i q, with M_i and A_i of eqs. 16-17.

    ``a_form="derived"`` (default): A_i = alpha_v I + mu_v S + S^2 + S_dot, i.e.
    [[a - c^2, mu c + c'], [-(mu c + c'), a - c^2]] with c = chi_ref_dot.
    ``a_form="paper"``: the matrix as printed, [[a - c^2, mu c + c'], [-mu c, a - c^2 - c']]
    (identical whenever chi_ref_ddot = 0, e.g. on the helix and the line).
    """
    cd, cdd = ref.chi_dot, ref.chi_ddot
    m_eps = law2_m_apply(eps, ref, gains)
    a_q = (gains.alpha_v - cd**2) * q + _skew_apply(gains.mu_v * cd + cdd, q)
    if a_form == "paper":
        a_q = a_q + jnp.stack([jnp.zeros_like(cdd), cdd * q[0] - cdd * q[1]])
    return m_eps + a_q


def law2_velocity(eps, q, ref, gains, delta0, a_form="derived", integral="paper"):
    """Eq. 19: V_c = V_ref - M_i eps - A_i integral(eps) + Delta0 (``integral="paper"``),
    or V_c = V_ref - M_i eps - q + Delta0 with q = integral((A_i - M_i_dot) eps)
    (``integral="exact"``, docs/model.md §5)."""
    if integral == "exact":
        return ref.v[:2] - law2_m_apply(eps, ref, gains) - q + delta0
    return ref.v[:2] - law2_matrices_apply(eps, q, ref, gains, a_form) + delta0


def law2_exact_integrand(eps, ref, gains):
    """(A_i - M_i_dot) eps = (alpha_v I + mu_v S + S^2 - S_dot) eps, i.e.
    [[a - c^2, mu c - c'], [-(mu c - c'), a - c^2]] eps with c = chi_ref_dot, c' =
    chi_ref_ddot: the rate of law 2's exact integral (docs/model.md §5)."""
    cd = ref.chi_dot
    return (gains.alpha_v - cd**2) * eps + _skew_apply(gains.mu_v * cd - ref.chi_ddot, eps)


def law2_delta0(eps0, v_xy0, ref0, gains, start: str):
    """Delta(t0) of eq. 19: 0 ("reference") or v_xy(0) - V_ref(0) + M_i(0) eps(0) ("bumpless")."""
    if start == "reference":
        return jnp.zeros_like(eps0)
    return v_xy0 - ref0.v[:2] + law2_matrices_apply(eps0, jnp.zeros_like(eps0), ref0, gains)


class Law(NamedTuple):
    """A guidance law with its options bound (:func:`guidance_law`).

    velocity(eps, q, ref, gains, delta0) -> V_c (2,); rate(eps, q, ref, gains) -> q_dot
    (2,); start(eps0, v_loop0, ref0, gains) -> (q(0), Delta0), ``v_loop0`` the velocity
    the loops act on at t = 0.
    """

    velocity: Callable
    rate: Callable
    start: Callable


def _law1_velocity(eps, q, ref, gains, delta0, *, fades):
    v_c = law1_velocity(eps, ref, gains)
    return v_c + q if fades else v_c


def _law1_rate(eps, q, ref, gains, *, tau):
    return jnp.zeros_like(eps) if tau is None else -q / tau


def _law1_start(eps0, v_loop0, ref0, gains, *, fades):
    """q(0): 0 from the reference, or v_loop(0) - V_c,1(0) ("bumpless"), so that the
    command starts at the velocity the loops fly (docs/model.md §5); Delta0 = 0."""
    zeros = jnp.zeros_like(eps0)
    return (v_loop0 - law1_velocity(eps0, ref0, gains) if fades else zeros), zeros


def _law2_rate(eps, q, ref, gains, *, exact):
    return law2_exact_integrand(eps, ref, gains) if exact else eps


def _law2_start(eps0, v_loop0, ref0, gains, *, start):
    return jnp.zeros_like(eps0), law2_delta0(eps0, v_loop0, ref0, gains, start)


@functools.lru_cache(maxsize=256)  # as jaxquad._dynamics.CACHED_CONFIGS
def guidance_law(config) -> Law:
    """The Config's law (``law``, and ``law1_start``/``law1_fade`` or ``law2_a_form``,
    ``law2_integral``, ``law2_start``) as a :class:`Law`, resolved once per Config."""
    if config.law == 1:
        fades = config.law1_start == "bumpless"
        return Law(
            functools.partial(_law1_velocity, fades=fades),
            functools.partial(_law1_rate, tau=config.law1_fade if fades else None),
            functools.partial(_law1_start, fades=fades),
        )
    return Law(
        functools.partial(law2_velocity, a_form=config.law2_a_form, integral=config.law2_integral),
        functools.partial(_law2_rate, exact=config.law2_integral == "exact"),
        functools.partial(_law2_start, start=config.law2_start),
    )


def wrap(a):
    """Angle to [-pi, pi]: the model's atan2(sin a, cos a), computed as a - 2 pi round(a / 2 pi)
    (the same function, without three transcendentals; its derivative is 1)."""
    return a - (2 * jnp.pi) * jnp.round(a / (2 * jnp.pi))


def speed_and_heading_input(v_c, h, v_min):
    """||V_c|| and the heading-filter input h + sigma wrap(chi_c - h) (docs/model.md §5).

    sigma = ||V_c||^2 / (||V_c||^2 + v_min^2) holds the heading below v_min. Both outputs
    and their gradients are finite at V_c = 0 (the double-``where`` guard).
    """
    n2 = v_c @ v_c
    ok = n2 > 0
    safe = jnp.where(ok, v_c, jnp.stack([jnp.ones_like(n2), jnp.zeros_like(n2)]))
    speed = jnp.where(ok, jnp.sqrt(jnp.where(ok, n2, 1.0)), 0.0)
    chi_c = atan2(safe[1], safe[0])
    sigma = n2 / (n2 + v_min**2)
    return speed, h + sigma * wrap(chi_c - h)
