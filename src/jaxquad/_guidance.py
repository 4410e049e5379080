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
2-vector q in the same place of the state; :func:`guidance_rate` is its derivative.

The commands for the controller are ||V_c|| and a gated heading-filter input that is
NaN-free in value and gradient at V_c = 0.
"""

from __future__ import annotations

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


def guidance_rate(eps, q, ref, gains, config):
    """q_dot (2,): law 2's integrand (eps, or the exact form's (A_i - M_i_dot) eps), the
    fade -q / tau of law 1's bumpless start, or zeros (law 1 from the reference)."""
    if config.law == 2:
        if config.law2_integral == "exact":
            return law2_exact_integrand(eps, ref, gains)
        return eps
    if config.law1_start == "bumpless":
        return -q / config.law1_fade
    return jnp.zeros_like(eps)


def law2_delta0(eps0, v_xy0, ref0, gains, start: str):
    """Delta(t0) of eq. 19: 0 ("reference") or v_xy(0) - V_ref(0) + M_i(0) eps(0) ("bumpless")."""
    if start == "reference":
        return jnp.zeros_like(eps0)
    return v_xy0 - ref0.v[:2] + law2_matrices_apply(eps0, jnp.zeros_like(eps0), ref0, gains)


def law1_q0(eps0, v_loop0, ref0, gains, start: str):
    """q(0) of law 1: 0 ("reference") or v_loop(0) - V_c,1(0) ("bumpless"), so that the
    command starts at the velocity the loops fly (docs/model.md §5)."""
    if start == "reference":
        return jnp.zeros_like(eps0)
    return v_loop0 - law1_velocity(eps0, ref0, gains)


def commanded_velocity(eps, q, ref, gains, delta0, config):
    """The law's planar velocity command V_c (2,) [m/s] (``config``: law, law1_start,
    law2_a_form, law2_integral)."""
    if config.law == 1:
        v_c = law1_velocity(eps, ref, gains)
        return v_c + q if config.law1_start == "bumpless" else v_c
    return law2_velocity(eps, q, ref, gains, delta0, config.law2_a_form, config.law2_integral)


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
