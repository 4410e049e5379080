"""Rotors, mixer and the control delay line (docs/model.md §13-14). Unbatched.

Four rotors in X configuration, order FL, FR, RL, RR, with a = l / sqrt(2) and k the yaw
moment per newton of thrust. The mixer u = M T:

    u1 = T_FL + T_FR + T_RL + T_RR
    u2 = a (T_FL - T_FR + T_RL - T_RR)        roll
    u3 = a (-T_FL - T_FR + T_RL + T_RR)       pitch (rear minus front)
    u4 = k (T_FL - T_FR - T_RL + T_RR)        yaw

A demand u_c becomes rotor commands T_c = M^-1 u_c with yaw desaturated first (u4 clipped
to the interval that keeps every T_c in [0, T_max], to 0 when that interval is empty),
then each T_c clipped to [0, T_max]. Each rotor follows its command with a first-order
lag T_dot = (T_c - T) / tau_m. The rotor limit belongs to the nominal vehicle:
T_max = thrust_to_weight * m g / 4 with the Config's mass.

The delay line (docs/model.md §14) is a ring buffer of demands in the scan carry, starting
full of u_c(x(0)). For the Config's own delay n_d it holds n_d demands: step k reads row
k mod n_d (the demand of step k - n_d) and overwrites it with its own. Read at a traced
delay n_d in [0, n_max] (n_max = ``config.delay / dt``) it holds n_max + 1: step k writes
row k mod (n_max + 1) and reads row (k - n_d) mod (n_max + 1), so one compiled loop flies
every delay up to n_max. Without a delay line (n_max = 0) the demand passes straight
through.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

# Sign of each rotor (FL, FR, RL, RR) in the roll, pitch and yaw rows of M.
ROLL_SIGNS = (1.0, -1.0, 1.0, -1.0)
PITCH_SIGNS = (-1.0, -1.0, 1.0, 1.0)
YAW_SIGNS = (1.0, -1.0, -1.0, 1.0)


def _signs(signs, like):
    return jnp.asarray(signs, like.dtype)


def mixer_matrix(config, dtype=None):
    """M (4, 4) with u = M T (docs/model.md §13)."""
    a = config.arm_length / math.sqrt(2.0)
    k = config.yaw_moment_ratio
    rows = [(1.0,) * 4, [a * s for s in ROLL_SIGNS], [a * s for s in PITCH_SIGNS]]
    rows.append([k * s for s in YAW_SIGNS])
    return jnp.asarray(rows, dtype)


def mix(thrusts, config):
    """u = M T (4,): thrust and torques from rotor thrusts (4,)."""
    a = config.arm_length / math.sqrt(2.0)
    t = thrusts
    return jnp.stack(
        [
            jnp.sum(t),
            a * (_signs(ROLL_SIGNS, t) @ t),
            a * (_signs(PITCH_SIGNS, t) @ t),
            config.yaw_moment_ratio * (_signs(YAW_SIGNS, t) @ t),
        ]
    )


def _thrust_without_yaw(u, config):
    """M^-1 applied to (u1, u2, u3, 0): each rotor's share before the yaw term, (4,)."""
    a4 = 4 * config.arm_length / math.sqrt(2.0)
    return u[0] / 4 + _signs(ROLL_SIGNS, u) * (u[1] / a4) + _signs(PITCH_SIGNS, u) * (u[2] / a4)


def unmix(u, config):
    """T = M^-1 u (4,), unclipped: the rotor thrusts that would give demand u exactly."""
    yaw = u[3] / (4 * config.yaw_moment_ratio)
    return _thrust_without_yaw(u, config) + _signs(YAW_SIGNS, u) * yaw


def thrust_limit(config):
    """T_max = thrust_to_weight * m g / 4 [N] (nominal vehicle)."""
    return config.thrust_to_weight * config.mass * config.gravity / 4


def rotor_commands(u, config):
    """T_c (4,) from demand u (4,): yaw desaturated first, then each rotor clipped to
    [0, T_max] (docs/model.md §13)."""
    t_max = thrust_limit(config)
    base = _thrust_without_yaw(u, config)
    s = _signs(YAW_SIGNS, u)
    # s_i y in [-base_i, t_max - base_i]  <=>  y in [lo_i, hi_i] (s_i = +-1)
    lo_i = jnp.where(s > 0, -base, base - t_max)
    hi_i = jnp.where(s > 0, t_max - base, base)
    lo, hi = jnp.max(lo_i), jnp.min(hi_i)
    y = u[3] / (4 * config.yaw_moment_ratio)
    y = jnp.where(lo <= hi, jnp.clip(y, lo, hi), jnp.zeros_like(y))
    return jnp.clip(base + s * y, 0.0, t_max)


def saturated(u, config):
    """True when some T_c = M^-1 u (before yaw desaturation) lies outside [0, T_max]."""
    t = unmix(u, config)
    return jnp.any((t < 0) | (t > thrust_limit(config)))


def effort_integrand(u, config):
    """sum_i ((T_c,i - m g / 4) / (m g / 4))^2 with T_c = M^-1 u unclipped (docs/model.md
    §18; the nominal hover share m g / 4)."""
    share = config.mass * config.gravity / 4
    r = ((unmix(u, config) - share) / share) ** 2
    return r[0] + r[1] + r[2] + r[3]  # four adds, not a reduction: it fuses with its inputs


def motor_lag(thrusts, commands, config):
    """T_dot = (T_c - T) / tau_m (4,)."""
    return (commands - thrusts) / config.motor_time_constant


def delay_rows(max_steps: int, traced: bool = False) -> int:
    """Rows of the delay line of ``max_steps`` steps (docs/model.md §14): ``max_steps``
    for that delay alone, ``max_steps + 1`` to be read at a traced delay in
    [0, ``max_steps``] (the current demand and the ``max_steps`` before it); 0 without a
    delay."""
    return max_steps + 1 if traced and max_steps > 0 else max_steps


def delay_init(u0, rows: int):
    """The delay line's ring buffer (rows, 4), full of the first demand u0."""
    return jnp.broadcast_to(u0, (rows, *jnp.shape(u0)))


def delay_push(buffer, k, u, steps=None, store=True):
    """At step k, store demand u and return (the demand of step k - n_d, new buffer).

    ``steps``: None, n_d = the buffer's rows (the Config's own delay: the row read is the
    one overwritten); or the delay n_d, a traced integer in [0, rows - 1], for a buffer of
    :func:`delay_rows` ``(n_max, traced=True)``. With an empty buffer (no delay line) the
    demand passes straight through; before step n_d the output is the buffer's initial
    content u_c(x(0)). ``store`` (a boolean, traced or not): False leaves the buffer as
    it is (a step past the grid); only the row written is selected, not the whole line.
    """
    rows = buffer.shape[0]
    if rows == 0:
        return u, buffer
    i = k % rows
    row = u if store is True else jnp.where(store, u, buffer[i])
    if steps is None:
        return buffer[i], buffer.at[i].set(row)
    buffer = buffer.at[i].set(row)
    return buffer[(k - steps) % rows], buffer
