"""The flight scenario's model (docs/model.md §12-18): mixer, rotors, sampled delayed
control, trim, model mismatch, altitude integral, flight metrics and their gradients."""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad import _actuators as act
from jaxquad._closed_loop import split
from jaxquad._dynamics import vehicle_derivative

PAPER = jq.Gains.paper()
NOMINAL = jq.Config()
T_MAX = act.thrust_limit(NOMINAL)
HOVER = NOMINAL.mass * NOMINAL.gravity


# --------------------------------------------------------------------------- mixer


def test_mixer_inverse_is_exact():
    m = np.asarray(act.mixer_matrix(NOMINAL, jnp.float64))
    m_inv = np.stack([np.asarray(act.unmix(jnp.eye(4)[i], NOMINAL)) for i in range(4)], axis=1)
    np.testing.assert_allclose(m @ m_inv, np.eye(4), atol=1e-13)
    np.testing.assert_allclose(m_inv, np.linalg.inv(m), rtol=1e-12)
    t = jnp.asarray([1.1, 0.9, 1.3, 0.7])
    np.testing.assert_allclose(act.mix(t, NOMINAL), m @ np.asarray(t), rtol=1e-14, atol=1e-15)


def test_demand_inside_limits_passes_unchanged():
    u = jnp.asarray([1.2 * HOVER, 0.01, -0.05, 0.004])
    t_c = act.rotor_commands(u, NOMINAL)
    assert bool(jnp.all((t_c > 0) & (t_c < T_MAX)))
    np.testing.assert_allclose(act.mix(t_c, NOMINAL), u, rtol=1e-12, atol=1e-15)
    assert not bool(act.saturated(u, NOMINAL))


def _feasible_yaw_interval(u):
    """Brute force: the u4 values on a fine grid for which M^-1 (u1, u2, u3, u4) fits."""
    grid = np.linspace(-0.2, 0.2, 400_001)
    t = np.asarray(act.unmix(u.at[3].set(0.0), NOMINAL))[:, None] + np.outer(
        np.asarray(act.YAW_SIGNS), grid / (4 * NOMINAL.yaw_moment_ratio)
    )
    ok = np.all((t >= 0) & (t <= T_MAX), axis=0)
    return (grid[ok].min(), grid[ok].max()) if ok.any() else None


def test_yaw_goes_first():
    u = jnp.asarray([1.5 * HOVER, 0.0, 0.08, 0.1])  # far more yaw than the rotors allow
    assert bool(act.saturated(u, NOMINAL))
    lo, hi = _feasible_yaw_interval(u)
    out = act.mix(act.rotor_commands(u, NOMINAL), NOMINAL)
    np.testing.assert_allclose(out[:3], u[:3], rtol=1e-12, atol=1e-15)  # u1..u3 kept
    assert abs(float(out[3]) - hi) < 2e-6  # yaw cut to the edge of what fits
    neg = act.mix(act.rotor_commands(u.at[3].set(-0.1), NOMINAL), NOMINAL)
    assert abs(float(neg[3]) - lo) < 2e-6


def test_clipped_thrusts_stay_in_range():
    rng = np.random.default_rng(0)
    for _ in range(200):
        u = jnp.asarray(rng.normal([HOVER, 0, 0, 0], [3 * HOVER, 0.5, 0.5, 0.05]))
        t_c = act.rotor_commands(u, NOMINAL)
        assert bool(jnp.all((t_c >= 0) & (t_c <= T_MAX)))
        if _feasible_yaw_interval(u) is None:  # no yaw fits: it is zeroed first
            base = act.rotor_commands(u.at[3].set(0.0), NOMINAL)
            np.testing.assert_allclose(t_c, base, rtol=1e-14)


# --------------------------------------------------------------------------- limits of the options

OFFSET = (0.3, -0.2, 0.1)


def _ise(cfg, wind=None):
    return float(jq.rollout(PAPER, cfg, wind).ise)


@pytest.mark.slow
def test_stiff_rotors_match_ideal():
    base = jq.Config(duration=0.5, dt=1e-4, initial_offset=(0.0, 0.0, 0.1))
    stiff = base.replace(actuators="rotors", thrust_to_weight=1e3, motor_time_constant=1e-4)
    assert float(jq.rollout(PAPER, stiff).saturation) == 0.0
    ideal, rotors = _ise(base), _ise(stiff)
    assert abs(rotors - ideal) <= 1e-3 * ideal
    soft = base.replace(actuators="rotors")  # the default rotors do differ
    assert abs(_ise(soft) - ideal) > 5e-3 * ideal


@pytest.mark.slow
def test_sampled_converges_to_continuous_at_first_order():
    wind = jq.Wind.create(3.0, turbulence=0.0)
    cfg = jq.Config(duration=2.0, initial_offset=OFFSET)
    exact = _ise(cfg.replace(dt=0.0025), wind)
    errs = [abs(_ise(cfg.replace(dt=dt, control="sampled"), wind) - exact) for dt in (0.01, 0.005)]
    order = math.log2(errs[0] / errs[1])
    assert 0.8 < order < 1.25, (errs, order)


# --------------------------------------------------------------------------- delay


def test_delay_line_shifts_a_step_by_exactly_the_delay():
    n_delay, n = 4, 20
    u = jnp.where(jnp.arange(n)[:, None] >= 7, 1.0, 0.0) * jnp.ones((n, 4))

    def body(buf, ku):
        out, buf = act.delay_push(buf, ku[0], ku[1])
        return buf, out

    _, out = jax.lax.scan(body, act.delay_init(u[0], n_delay), (jnp.arange(n), u))
    np.testing.assert_array_equal(out[n_delay:], u[:-n_delay])
    np.testing.assert_array_equal(out[:n_delay], jnp.broadcast_to(u[0], (n_delay, 4)))
    np.testing.assert_array_equal(np.argmax(np.asarray(out[:, 0])), 7 + n_delay)


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.02])
def test_closed_loop_applies_the_demand_of_delay_ago(delay):
    cfg = jq.Config(duration=0.5, dt=0.005, control="sampled", delay=delay, initial_offset=OFFSET)
    tr = jq.rollout(PAPER, cfg)
    d = round(delay / cfg.dt)
    applied, demand = np.asarray(tr.applied_inputs), np.asarray(tr.inputs)
    np.testing.assert_array_equal(applied[d:], demand[: len(demand) - d])
    np.testing.assert_array_equal(applied[:d], np.broadcast_to(demand[0], (d, 4)))


# --------------------------------------------------------------------------- trim


def _trim_residual(cfg, wind):
    grid = jq.wind_grid(wind, cfg, jnp.float64)
    ref0 = jq.reference_grid(cfg, jnp.float64)
    ref0 = jax.tree.map(lambda a: a[0], ref0)
    x0, _ = jq.initial_state(ref0, grid[0], PAPER, cfg, jnp.float64)
    return split(x0, cfg), grid[0]


@pytest.mark.parametrize(
    "coupling, speed", [("along-heading", 0.0), ("air-relative", 10.0)], ids=["calm", "cross10"]
)
def test_trim_is_an_equilibrium_of_the_plant(coupling, speed):
    cfg = jq.Config(path="line", start="trim", wind_coupling=coupling, actuators="rotors")
    wind = jq.Wind.create(speed, turbulence=0.0)
    b, w0 = _trim_residual(cfg, wind)
    u1 = jnp.sum(b.rotors)
    theta0 = float(b.vehicle[5])
    v_air = float(b.vehicle[3])
    np.testing.assert_allclose(math.tan(theta0), cfg.drag_x * v_air / cfg.gravity, rtol=1e-14)
    u = jnp.stack([u1, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(float(u1), cfg.mass * cfg.gravity / math.cos(theta0), rtol=1e-14)
    dv = vehicle_derivative(b.vehicle, u, w0, cfg.physical(jnp.float64), cfg)
    np.testing.assert_allclose(dv[3:], 0.0, atol=1e-12)  # all but the position
    commands = act.rotor_commands(u, cfg)
    np.testing.assert_allclose(act.motor_lag(b.rotors, commands, cfg), 0.0, atol=1e-12)
    if coupling == "air-relative":  # crabbing: the ground velocity is the reference's
        ground = v_air * np.array([math.cos(b.vehicle[7]), math.sin(b.vehicle[7])]) + [0, speed]
        np.testing.assert_allclose(ground, [1.0, 0.0], atol=1e-12)
        assert v_air == pytest.approx(math.hypot(1.0, speed), rel=1e-14)


@pytest.mark.slow
def test_trim_removes_the_start_transient():
    wind = jq.Wind.create(0.0, seed=0)
    peak = {
        s: float(jnp.abs(jq.rollout(PAPER, jq.Config(start=s), wind).inputs[:, 2]).max())
        for s in ("hover", "trim")
    }
    assert peak["trim"] <= peak["hover"] / 5, peak


@pytest.mark.slow
def test_law2_bumpless_starts_from_the_air_velocity():
    cfg = jq.Config.flight(law=2, duration=0.01, dt=0.005)
    tr = jq.rollout(PAPER, cfg, jq.Wind.create(5.0, turbulence=0.0))
    psi, v_air = float(tr.attitude[0, 2]), float(tr.forward_speed[0])
    np.testing.assert_allclose(
        tr.velocity_command[0], v_air * np.array([math.cos(psi), math.sin(psi)]), atol=1e-12
    )


# --------------------------------------------------------------------------- mismatch


@pytest.mark.slow
def test_unit_scales_are_the_default_bit_for_bit():
    winds = jq.wind_batch([0.0, 5.0], [0, 1])
    cfg = jq.Config(duration=1.0, dt=0.01)
    a = jq.evaluate(PAPER, cfg, winds)
    b = jq.evaluate(PAPER, cfg.replace(mass_scale=1.0, drag_scale=1.0), winds, cfg.physical())
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = jq.evaluate(PAPER, cfg.replace(mass_scale=1.2, drag_scale=0.6), winds)
    d = jq.evaluate(PAPER, cfg, winds, jq.scaled_physical(cfg.physical(), 1.2, 0.6))
    np.testing.assert_array_equal(c.ise, d.ise)
    assert not np.allclose(a.ise, c.ise, rtol=1e-6)


@pytest.mark.slow
def test_controller_keeps_the_nominal_mass():
    cfg = jq.Config(duration=0.1, dt=0.01)
    u1 = [float(jq.rollout(PAPER, cfg.replace(mass_scale=s)).inputs[0, 0]) for s in (1.0, 1.2)]
    # hover on the helix: u1 = m (g + kd_z z_ref_dot) with the nominal m
    expected = cfg.mass * (cfg.gravity + cfg.kd_z * 0.05)
    np.testing.assert_allclose(u1, [expected, expected], rtol=1e-13)


@pytest.mark.slow
def test_per_flight_plants_equal_one_plant_at_a_time():
    cfg = jq.Config.flight(duration=0.5, dt=0.01)
    winds = jq.wind_batch([1.0, 5.0], [0])
    ms, ds = jnp.asarray([0.8, 1.2]), jnp.asarray([1.6, 0.6])
    batch = jq.evaluate(PAPER, cfg, winds, jq.scaled_physical(cfg.physical(), ms, ds))
    for i in range(2):
        w = jax.tree.map(lambda a, i=i: a[i : i + 1], winds)
        one = jq.evaluate(PAPER, cfg.replace(mass_scale=float(ms[i]), drag_scale=float(ds[i])), w)
        np.testing.assert_allclose(batch.ise[i], one.ise[0], rtol=1e-12)
    with pytest.raises(ValueError, match="phys"):
        jq.evaluate(PAPER, cfg, winds, jq.scaled_physical(cfg.physical(), ms[:1].repeat(3), 1.0))


def _altitude_error(cfg):
    tr = jq.rollout(PAPER, cfg)
    return float(tr.error[-1, 2])


@pytest.mark.slow
def test_altitude_integral_removes_the_mass_error():
    cfg = jq.Config(path="line", duration=16.0, dt=0.02, mass_scale=1.2)
    without = _altitude_error(cfg)
    np.testing.assert_allclose(without, -0.2 * cfg.gravity / cfg.kp_z, rtol=1e-6)
    assert abs(_altitude_error(cfg.replace(altitude_ki=8.0))) < 1e-5


@pytest.mark.slow
def test_altitude_integral_poles():
    cfg = jq.Config(path="line", altitude_ki=8.0, drag_x=0.0, drag_y=0.0, drag_z=0.0)
    ref0 = jq.reference(lambda t: jnp.stack([t, 0 * t, 1 + 0 * t]), jnp.asarray(0.0))
    grid = jq.wind_grid(jq.Wind.calm(), cfg, jnp.float64)
    x0, delta0 = jq.initial_state(ref0, grid[0], PAPER, cfg, jnp.float64)
    jac = np.asarray(jax.jacfwd(lambda x: jq.vector_field(0.0, x, PAPER, cfg, grid, delta0))(x0))
    idx = [2, 4, 11]  # z, z_dot, zeta (after the 9 vehicle states and q)
    eig = np.sort(np.linalg.eigvals(jac[np.ix_(idx, idx)]).real)
    np.testing.assert_allclose(eig, np.sort(np.roots([1, 8, 16, 8]).real), atol=1e-8)
    np.testing.assert_allclose(eig, [-5.2361, -2.0, -0.7639], atol=1e-4)


# --------------------------------------------------------------------------- metrics


@pytest.mark.slow
def test_metrics_against_their_definitions():
    cfg = jq.Config.flight(duration=2.0, law=2)
    tr = jq.rollout(PAPER._replace(mu_v=jnp.asarray(3.13)), cfg, jq.Wind.create(1.0, seed=3))
    assert not bool(tr.diverged)
    np.testing.assert_allclose(tr.peak_pitch, np.abs(tr.attitude[:, 1]).max(), rtol=1e-14)
    steps = np.maximum(np.arange(cfg.n_steps) - cfg.delay_steps, 0)
    demand = np.asarray(tr.inputs)[steps]  # what reached the mixer at each step
    t_c = np.stack([np.asarray(act.unmix(jnp.asarray(u), cfg)) for u in demand])
    share = cfg.mass * cfg.gravity / 4
    effort = np.sum(((t_c - share) / share) ** 2, axis=1).mean()
    np.testing.assert_allclose(tr.effort, effort, rtol=1e-10)
    sat = np.mean(np.any((t_c < 0) | (t_c > T_MAX), axis=1))
    np.testing.assert_allclose(tr.saturation, sat, rtol=1e-12)
    ideal = jq.rollout(PAPER, jq.Config(duration=0.5, dt=0.01))
    assert float(ideal.saturation) == 0.0 and float(ideal.effort) > 0


@pytest.mark.slow
def test_flight_objective_gradient_equals_finite_differences():
    cfg = jq.Config.flight(duration=1.0, dt=0.01, law=2)
    winds = jq.wind_batch([0.0, 1.0], [0])
    gains = PAPER._replace(mu_v=jnp.asarray(3.13))

    def objective(g):
        c = jq.evaluate(g, cfg, winds)
        pitch = jnp.maximum(0.0, c.peak_pitch - 0.01) ** 2
        return jnp.mean(c.ise + 0.01 * c.effort + 10 * pitch)

    c = jq.evaluate(gains, cfg, winds)
    assert float(c.saturation.max()) == 0.0 and not bool(c.diverged.any())
    assert float(c.peak_pitch.min()) > 0.01  # the pitch term is active (smoothly)
    grad = jax.grad(objective)(gains)
    for name in ("alpha_v", "mu_v", "lam", "k_v", "k_q"):
        h = 1e-5 * float(getattr(gains, name))
        up = objective(gains._replace(**{name: getattr(gains, name) + h}))
        down = objective(gains._replace(**{name: getattr(gains, name) - h}))
        fd = (float(up) - float(down)) / (2 * h)
        assert np.isfinite(float(getattr(grad, name)))
        np.testing.assert_allclose(float(getattr(grad, name)), fd, rtol=2e-5, atol=1e-12)


def test_flight_preset_runs_in_float32():
    cfg = jq.Config.flight(duration=0.5, dt=0.01)
    tr = jq.rollout(jq.Gains.paper(jnp.float32), cfg, jq.Wind.create(5.0, seed=1))
    assert tr.ise.dtype == jnp.float32 and tr.rotor_thrust.dtype == jnp.float32


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"start": "flying"}, "start"),
        ({"actuators": "jets"}, "actuators"),
        ({"control": "discrete"}, "control"),
        ({"control": "sampled", "delay": -0.01}, "delay"),
        ({"control": "sampled", "delay": 0.0123}, "delay"),
        ({"delay": 0.01}, "delay"),
        ({"mass_scale": 0.0}, "mass_scale"),
        ({"drag_scale": -1.0}, "drag_scale"),
        ({"altitude_ki": -1.0}, "altitude_ki"),
        ({"motor_time_constant": 0.0}, "motor_time_constant"),
        ({"thrust_to_weight": float("nan")}, "thrust_to_weight"),
    ],
)
def test_bad_flight_options_name_the_field(kw, field):
    with pytest.raises(ValueError, match=f"config.{field}"):
        jq.Config(**kw)


def test_flight_preset_fields():
    cfg = jq.Config.flight(delay=0.03)
    assert (cfg.start, cfg.actuators, cfg.control, cfg.wind_coupling) == (
        "trim", "rotors", "sampled", "air-relative",
    )  # fmt: skip
    assert cfg.delay == 0.03 and cfg.delay_steps == 6 and cfg.altitude_ki == 8.0
    assert jq.Config.flight(control="continuous").delay == 0.0
    with pytest.raises(ValueError, match="config.delay"):
        jq.Config.flight(control="continuous", delay=0.02)
    assert cfg.law2_start == "bumpless" and cfg.path == "helix" and cfg.dt == 0.005
    preset = {**jq._config.FLIGHT_PRESET, **jq._config.FLIGHT_RIGID_BODY}
    for k, v in itertools.islice(jq.Config().__dict__.items(), 0, None):
        if k not in preset and k != "delay":
            assert getattr(cfg, k) == v, k
