"""The rigid body's side-slip loop (docs/model.md §2b, §7, §12, §17): the coordinated
turn, its sign conventions, the bank and roll laws against the definitions written out
here in NumPy, the trim and its residual, the pairings, and short flights."""

import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad import _actuators as act
from jaxquad._closed_loop import _commands, build, control_demand, split
from jaxquad._config import FLIGHT_PRESET
from jaxquad._control import bank_command, ii_pitch_torque
from jaxquad._dynamics import (
    attitude_trig,
    kinematics,
    start_vehicle,
    trim_residual,
    vehicle_derivative,
)
from jaxquad._io import read_gains
from jaxquad._paths import path_function, reference
from jaxquad.cli import main as cli_main

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAPER = jq.Gains.paper()
F64 = jnp.float64


def _ref0(cfg):
    return reference(path_function(cfg), jnp.asarray(0.0, F64))


def _blocks(cfg, vehicle, w=None):
    """The state's Blocks at t = 0 for ``cfg``, with the vehicle block replaced."""
    w = jnp.zeros(3, F64) if w is None else jnp.asarray(w, F64)
    x0, delta0 = jq.initial_state(_ref0(cfg), w, PAPER, cfg, F64)
    return split(x0, cfg)._replace(vehicle=jnp.asarray(vehicle, F64)), delta0, w


# --------------------------------------------------------------------------- the turn


@pytest.mark.parametrize("speed, radius", [(1.0, 2.0), (4.0, 3.0), (10.0, 15.0)])
def test_exact_coordinated_turn(speed, radius):
    """Level circle of radius R at speed V, no drag: the loop asks phi = -atan(V w / g),
    u1 = m g / cos(phi), u2 = 0, and the side-slip does not change (docs/model.md §7)."""
    omega = speed / radius
    cfg = jq.Config(
        plant="rigid-body", lateral="ground", lateral_rate="measured", drag_x=0.0,
        drag_y=0.0, drag_z=0.0, path_params={"radius": radius, "omega": omega, "climb": 0.0},
    )  # fmt: skip
    phi = -math.atan(speed * omega / cfg.gravity)
    ref0 = _ref0(cfg)
    psi = float(ref0.chi)
    vel = speed * np.array([math.cos(psi), math.sin(psi), 0.0])
    vehicle = np.concatenate([np.asarray(ref0.p), vel, [phi, 0.0, psi], [0.0, 0.0, omega]])
    b, delta0, w = _blocks(cfg, vehicle)
    nominal = cfg.physical(F64)
    u = control_demand(b, ref0, w, PAPER, nominal, delta0, cfg)
    np.testing.assert_allclose(float(u[0]), cfg.mass * cfg.gravity / math.cos(phi), rtol=1e-12)
    assert abs(float(u[1])) < 1e-10
    turn = jnp.stack([u[0], 0.0, 0.0, 0.0])
    dv = np.asarray(vehicle_derivative(b.vehicle, turn, w, nominal, cfg))
    lat = np.array([-math.sin(psi), math.cos(psi)])
    side_slip_dot = -omega * speed + lat @ dv[3:5]  # d/dt (l . v_xy), docs/model.md §7
    assert abs(side_slip_dot) < 1e-10
    assert abs(dv[5]) < 1e-10  # level: no vertical acceleration
    np.testing.assert_allclose(lat @ dv[3:5], speed * omega, rtol=1e-12)  # centripetal


def test_left_turn_banks_left_wing_down_and_the_mixer_rolls_it():
    cfg = jq.Config(plant="rigid-body", lateral="ground")
    nominal = cfg.physical(F64)
    att = attitude_trig(*jnp.asarray([0.0, 0.1, 0.3], F64))
    u = jnp.asarray([2.0 * math.cos(0.3), 2.0 * math.sin(0.3)], F64)
    left = float(bank_command(2.0, u, u, att, jnp.asarray(0.5, F64), nominal, cfg))
    right = float(bank_command(2.0, u, u, att, jnp.asarray(-0.5, F64), nominal, cfg))
    assert left < 0 < right and left == pytest.approx(-right, rel=1e-14)
    # a positive roll torque: the left rotors (FL, RL) above the right ones (FR, RR)
    t = act.rotor_commands(jnp.asarray([4.0, 0.02, 0.0, 0.0], F64), cfg)
    fl, fr, rl, rr = (float(v) for v in t)
    assert fl > fr and fl > rr and rl > fr and rl > rr
    np.testing.assert_allclose(float(act.mix(t, cfg)[1]), 0.02, rtol=1e-12)


def test_bank_command_never_exceeds_the_limit():
    cfg = jq.Config(plant="rigid-body", lateral="air", wind_coupling="air-relative", bank_limit=0.4)
    nominal = cfg.physical(F64)
    rng = np.random.default_rng(0)
    f = jax.jit(
        jax.vmap(
            lambda v, u, a, att, r: bank_command(v, u, a, attitude_trig(*att), r, nominal, cfg)
        )
    )
    n = 4000
    phi_c = f(
        jnp.asarray(rng.normal(0, 20, n)), jnp.asarray(rng.normal(0, 20, (n, 2))),
        jnp.asarray(rng.normal(0, 20, (n, 2))), jnp.asarray(rng.uniform(-1.5, 1.5, (n, 3))),
        jnp.asarray(rng.normal(0, 3, n)),
    )  # fmt: skip
    assert float(jnp.max(jnp.abs(phi_c))) == pytest.approx(0.4, rel=1e-15)
    assert float(jnp.mean(jnp.abs(phi_c) == 0.4)) > 0.5  # the limit was reached often


# --------------------------------------------------------------------------- the laws


def _spec_bank_and_roll(vehicle, w, heading, cfg):
    """phi_c and u2 as docs/model.md §7 writes them, in NumPy."""
    v, att, rates = vehicle[3:6], vehicle[6:9], vehicle[9:12]
    phi, theta, psi = att
    h, lat = np.array([math.cos(psi), math.sin(psi)]), np.array([-math.sin(psi), math.cos(psi)])
    air = v[:2] - w[:2]
    u = air if cfg.lateral == "air" else v[:2]
    speed = u @ h
    r = rates[2] if cfg.lateral_rate == "measured" else heading[1]
    a_lat = (
        speed * r + cfg.lateral_drag_ff * cfg.drag_y * (lat @ air) - cfg.lateral_gain * (lat @ u)
    )
    phi_c = np.clip(-math.atan(a_lat * math.cos(theta) / cfg.gravity), -cfg.bank_limit,
                    cfg.bank_limit)  # fmt: skip
    u2 = -cfg.ix * (cfg.kp_phi * (phi - phi_c) + cfg.kd_phi * rates[0]) - rates[1] * rates[2] * (
        cfg.iy - cfg.iz
    )
    return phi_c, u2, speed


@pytest.mark.parametrize(
    "lateral, rate", [("ground", "measured"), ("ground", "command"), ("air", "command"),
                      ("air", "measured")],
)  # fmt: skip
def test_roll_and_pitch_laws_against_the_definitions(lateral, rate):
    coupling = "air-relative" if lateral == "air" else "along-heading"
    cfg = jq.Config(
        plant="rigid-body", lateral=lateral, wind_coupling=coupling, lateral_rate=rate,
        lateral_gain=2.0, lateral_drag_ff=0.7, bank_limit=0.5, kp_phi=81.0, kd_phi=18.0,
    )  # fmt: skip
    rng = np.random.default_rng(1)
    nominal = cfg.physical(F64)
    ref0 = _ref0(cfg)
    for _ in range(5):
        vehicle = np.concatenate([
            np.asarray(ref0.p) + rng.normal(0, 0.3, 3), rng.normal(0, 3, 3),
            rng.uniform(-0.4, 0.4, 2).tolist() + [rng.uniform(-3, 3)], rng.normal(0, 0.5, 3),
        ])  # fmt: skip
        w = rng.normal(0, 4, 3)
        b, delta0, wj = _blocks(cfg, vehicle, w)
        b = b._replace(heading=b.heading + jnp.asarray(rng.normal(0, 0.5, 3)))
        u = np.asarray(control_demand(b, ref0, wj, PAPER, nominal, delta0, cfg))
        phi_c, u2, speed = _spec_bank_and_roll(vehicle, w, np.asarray(b.heading), cfg)
        np.testing.assert_allclose(u[1], u2, rtol=1e-12, atol=1e-15)
        # the I&I law sees rho = m / (u1 cos phi): the demand of a vehicle whose thrust is
        # u1 cos(phi) (the law reads phi only through rho and the coupling term)
        kin = kinematics(b.vehicle, wj, cfg)
        assert float(kin.speed) == pytest.approx(speed, rel=1e-12)
        jerk = _commands(b, kin, ref0, PAPER, delta0, build(cfg), cfg).jerk
        u3 = ii_pitch_torque(
            kin.speed, kin.att, kin.rates, u[0] * math.cos(vehicle[6]), b.speed, jerk, PAPER,
            nominal, "derived",
        )  # fmt: skip
        np.testing.assert_allclose(u[2], float(u3), rtol=1e-12, atol=1e-15)


@pytest.mark.slow
def test_lateral_none_ignores_the_loop_fields_bit_for_bit():
    """Roll held at zero: the side-slip fields change nothing, and u2 is the zero-roll law."""
    winds = jq.wind_batch([0.0, 5.0], [3])
    base = jq.Config(plant="rigid-body", duration=1.0, dt=0.01)
    other = base.replace(lateral_gain=2.5, bank_limit=0.2, lateral_drag_ff=0.0,
                         lateral_rate="command")  # fmt: skip
    a, b = jq.evaluate(PAPER, base, winds), jq.evaluate(PAPER, other, winds)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert float(jnp.max(a.peak_roll)) == 0.0  # u2 cancels the coupling: roll stays at zero
    vehicle = np.array([0, 0, 1, 1, 0.5, 0, 0.2, 0.1, 0.3, 0.4, -0.2, 0.3])
    bl, delta0, w = _blocks(base, vehicle)
    u = control_demand(bl, _ref0(base), w, PAPER, base.physical(F64), delta0, base)
    want = -base.ix * (base.kp_phi * 0.2 + base.kd_phi * 0.4) - (-0.2 * 0.3) * (base.iy - base.iz)
    np.testing.assert_allclose(float(u[1]), want, rtol=1e-14)


# --------------------------------------------------------------------------- the trim


def _residual_formula(cfg, ref0, w0):
    """The trim's residual (docs/model.md §12): the trim balances diag(dx, dy, 0) a,
    the drag per heading-frame axis, where the plant's body-axis drag is R' D R'^T a
    (R' = Ry(theta0) Rx(phi0), a the air velocity in the heading frame)."""
    air = np.asarray(ref0.v) - np.asarray(w0)
    psi = math.atan2(air[1], air[0]) if cfg.lateral == "air" else float(ref0.chi)
    h, lat = np.array([math.cos(psi), math.sin(psi)]), np.array([-math.sin(psi), math.cos(psi)])
    a = np.array([air[:2] @ h, air[:2] @ lat, air[2]])
    th = math.atan(cfg.drag_x * a[0] / cfg.gravity)
    ph = math.atan(-cfg.drag_y * math.cos(th) * a[1] / cfg.gravity)
    ry = np.array([[math.cos(th), 0, math.sin(th)], [0, 1, 0], [-math.sin(th), 0, math.cos(th)]])
    rx = np.array([[1, 0, 0], [0, math.cos(ph), -math.sin(ph)], [0, math.sin(ph), math.cos(ph)]])
    r = ry @ rx
    d = np.diag([cfg.drag_x, cfg.drag_y, cfg.drag_z])
    return np.diag([cfg.drag_x, cfg.drag_y, 0.0]) @ a - r @ d @ r.T @ a, psi, ph, th


@pytest.mark.parametrize("lateral", ["air", "ground"])
@pytest.mark.parametrize("path", ["helix", "line"])
@pytest.mark.parametrize("speed", [0.0, 1.0, 10.0])
def test_trim_residual_is_the_documented_one(lateral, path, speed):
    cfg = jq.Config.flight(lateral=lateral, path=path)
    ref0 = _ref0(cfg)
    w0 = jnp.asarray([0.0, speed, 0.0], F64)  # a cross wind (+Y), no gusts
    plant = cfg.physical(F64)
    res = np.asarray(trim_residual(ref0.p, ref0, w0, plant, cfg))
    want, psi, phi, theta = _residual_formula(cfg, ref0, np.asarray(w0))
    np.testing.assert_allclose(res, want, atol=1e-12)
    vehicle, _ = start_vehicle(ref0.p, ref0, w0, plant, cfg, trimmed=True)
    np.testing.assert_allclose(np.asarray(vehicle[6:9]), [phi, theta, psi], atol=1e-14)
    np.testing.assert_allclose(np.asarray(vehicle[3:6]), np.asarray(ref0.v), atol=0)
    if lateral == "air" and speed > 0:
        assert abs(phi) < 1e-15  # crabbed: no air side-slip, no roll
    if lateral == "ground" and speed > 0:
        assert phi > 0  # rolled into the wind, which blows toward +Y: from the right
    if speed <= 1.0:
        assert np.max(np.abs(res)) <= 0.02


def test_trim_residual_vanishes_with_isotropic_drag_in_calm_air():
    """On the line in calm air the residual is the body-axis drag's alone: zero when
    dx = dz (and 0.009 m/s^2 vertical with the default drag, docs/model.md §12)."""
    cfg = jq.Config.flight(path="line", drag_z=0.35)
    ref0 = _ref0(cfg)
    w0 = jnp.zeros(3, F64)
    res = np.asarray(trim_residual(ref0.p, ref0, w0, cfg.physical(F64), cfg))
    np.testing.assert_allclose(res, 0.0, atol=1e-14)
    default = jq.Config.flight(path="line")
    res = np.asarray(trim_residual(ref0.p, ref0, w0, default.physical(F64), default))
    assert 1e-4 < abs(res[0]) < 1e-3 and 5e-3 < abs(res[2]) < 1.5e-2 and res[1] == 0.0


# --------------------------------------------------------------------------- configs


def test_flight_preset_is_the_rigid_body_and_the_idealisation_is_unchanged():
    cfg = jq.Config.flight()
    assert (cfg.plant, cfg.lateral, cfg.wind_coupling, cfg.lateral_rate) == (
        "rigid-body", "air", "air-relative", "command",
    )  # fmt: skip
    assert (cfg.lateral_gain, cfg.bank_limit, cfg.lateral_drag_ff) == (1.0, 0.6, 1.0)
    assert (cfg.kp_phi, cfg.kd_phi) == (64.0, 16.0)
    assert jq.Config.flight(plant="nonholonomic") == jq.Config(**FLIGHT_PRESET)
    ground = jq.Config.flight(lateral="ground")
    assert ground.wind_coupling == "along-heading" and ground.plant == "rigid-body"
    assert jq.Config.flight(wind_coupling="along-heading").lateral == "ground"


@pytest.mark.parametrize(
    "kw, fields",
    [
        ({"lateral": "ground"}, ("config.lateral", "plant")),
        ({"plant": "rigid-body", "lateral": "air"}, ("config.wind_coupling", "lateral")),
        ({"plant": "rigid-body", "wind_coupling": "air-relative"}, ("config.wind_coupling",)),
        ({"plant": "rigid-body", "lateral": "ground", "wind_coupling": "air-relative"},
         ("config.wind_coupling", "lateral")),
        ({"plant": "rigid-body", "lateral": "side"}, ("config.lateral", "'none', 'ground'")),
        ({"lateral_gain": 0.0}, ("config.lateral_gain", "(0, inf)")),
        ({"lateral_gain": float("nan")}, ("config.lateral_gain",)),
        ({"bank_limit": 0.0}, ("config.bank_limit",)),
        ({"bank_limit": 1.6}, ("config.bank_limit", "(0, pi/2)")),
        ({"lateral_drag_ff": -0.1}, ("config.lateral_drag_ff", "[0, inf)")),
        ({"lateral_rate": "filtered"}, ("config.lateral_rate", "'measured', 'command'")),
        ({"kp_phi": -1.0}, ("config.kp_phi",)),
    ],
)  # fmt: skip
def test_bad_pairings_and_values_name_the_field(kw, fields):
    with pytest.raises(ValueError) as e:
        jq.Config(**kw)
    for f in fields:
        assert f in str(e.value), str(e.value)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--plant", "rigid-body", "--lateral", "air"], "config.wind_coupling"),
        (["--lateral", "ground"], "config.lateral"),
        (["--scenario", "flight", "--bank-limit", "2"], "config.bank_limit"),
        (["--scenario", "flight", "--lateral-gain", "-1"], "config.lateral_gain"),
        (["--scenario", "flight", "--lateral-rate", "x"], "--lateral-rate"),
        (["--scenario", "flight", "--lateral-drag-ff", "-1"], "config.lateral_drag_ff"),
        (["--scenario", "flight", "--kd-phi", "0"], "config.kd_phi"),
    ],
)
def test_cli_bad_loop_flags_one_line_exit_2(args, needle, capsys):
    assert cli_main(["simulate", *args]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and lines[0].startswith("jaxquad: "), lines


# --------------------------------------------------------------------------- flights


@pytest.mark.slow
def test_the_loop_makes_the_rigid_body_fly_where_roll_at_zero_diverges():
    """The paper's loop on the rigid body, its gains, law 1, calm air: roll held at zero
    diverges (nothing makes the centripetal force of the helix), the ground side-slip
    loop flies."""
    winds = jq.wind_batch([0.0], [0, 1])
    flown = {
        lateral: jq.evaluate(
            PAPER, jq.Config(plant="rigid-body", lateral=lateral, bank_limit=0.8, duration=10.0),
            winds,
        )
        for lateral in ("none", "ground")
    }  # fmt: skip
    assert bool(jnp.all(flown["none"].diverged)), flown["none"].diverged
    assert not bool(jnp.any(flown["ground"].diverged))
    assert float(jnp.max(flown["ground"].peak_roll)) < 0.8


@pytest.mark.slow
def test_flight_preset_flies_the_committed_gains_without_divergence():
    """The preset (the rigid body with the air side-slip loop), the committed flight
    gains, both laws, W = 0, 1, 5, 12 s: no flight diverges, roll within 0.65 rad."""
    gains = read_gains(str(ROOT / "results" / "tuning" / "flight" / "best_gains.json"))
    winds = jq.wind_batch([0.0, 1.0, 5.0], [0, 1])
    for law in (1, 2):
        costs = jq.evaluate(gains, jq.Config.flight(duration=12.0, law=law), winds)
        assert not bool(jnp.any(costs.diverged)), (law, costs.diverged)
        assert float(jnp.max(costs.peak_roll)) < 0.65
        assert float(jnp.min(costs.peak_roll)) > 0.0


def test_rigid_body_acceleration_is_eq_20_with_body_axis_drag():
    """The plant's written-out products against eq. 20 in matrix form, R D R^T (v - w)."""
    cfg = jq.Config(plant="rigid-body")
    phys = cfg.physical(F64)
    rng = np.random.default_rng(4)
    for _ in range(20):
        v, u, w = rng.normal(size=12), rng.normal(size=4), rng.normal(size=3)
        got = np.asarray(vehicle_derivative(jnp.asarray(v), jnp.asarray(u), jnp.asarray(w), phys,
                                            cfg))  # fmt: skip
        phi, th, psi = v[6:9]
        rz = np.array([[math.cos(psi), -math.sin(psi), 0], [math.sin(psi), math.cos(psi), 0],
                       [0, 0, 1]])  # fmt: skip
        ry = np.array(
            [[math.cos(th), 0, math.sin(th)], [0, 1, 0], [-math.sin(th), 0, math.cos(th)]]
        )
        rx = np.array([[1, 0, 0], [0, math.cos(phi), -math.sin(phi)],
                       [0, math.sin(phi), math.cos(phi)]])  # fmt: skip
        r = rz @ ry @ rx
        d = np.diag([cfg.drag_x, cfg.drag_y, cfg.drag_z])
        acc = u[0] * r[:, 2] / cfg.mass - r @ d @ r.T @ (v[3:6] - w) - [0, 0, cfg.gravity]
        np.testing.assert_allclose(got[3:6], acc, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(got[0:3], v[3:6], rtol=0)
