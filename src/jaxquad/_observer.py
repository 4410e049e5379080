"""The speed loop's disturbance observer (``ii_drag="observer"``, docs/model.md §7).

The I&I estimate of an additive unknown forward acceleration delta in
V_dot = a_f + delta, a_f = x2 / rho the speed law's own model (x2 = theta,
rho = m / u1_fwd): delta_hat = xi + gamma V with xi_dot = -gamma (a_f + delta_hat), so that
z = delta_hat - delta obeys z_dot = -gamma z - delta_dot: a first-order observer of
bandwidth gamma [1/s], uniform in V. It lumps the drag of any form, a mass error and slow
gusts; the speed law cancels it by certainty equivalence (:func:`jaxquad._control.
ii_pitch_torque`, ``disturbance``). At any equilibrium xi_dot = 0 gives
delta_hat = -a_f, and the law's equilibrium is then V = V_d exactly, whatever the plant's
drag. Unbatched: scalars.
"""

from __future__ import annotations


def forward_acceleration(theta, u1_fwd, mass):
    """a_f = x2 / rho = theta u1_fwd / m: the speed law's model of the thrust's forward
    acceleration [m/s^2] (``mass``: the nominal mass the controller knows)."""
    return theta * u1_fwd / mass


def estimate(xi, speed, bandwidth):
    """delta_hat = xi + gamma V [m/s^2]."""
    return xi + bandwidth * speed


def rate(xi, speed, a_f, bandwidth):
    """xi_dot = -gamma (a_f + delta_hat)."""
    return -bandwidth * (a_f + estimate(xi, speed, bandwidth))


def start(a_f0, speed0, bandwidth):
    """xi(0) at rest: delta_hat(0) = -a_f(0), so xi_dot(0) = 0 at the start's thrust (the
    trimmed start's steady estimate; zero from hover, where theta(0) = 0)."""
    return -a_f0 - bandwidth * speed0
