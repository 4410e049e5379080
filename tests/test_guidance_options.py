"""Law 2's exact integral, law 1's bumpless start and the I&I law with the nominal drag
(docs/model.md §5, §7), checked against independent derivations in float64."""

import math

import jax
import numpy as np
import pytest
from scipy.optimize import brentq

import jaxquad as jq
from jaxquad._paths import path_function, reference
from jaxquad.cli import main as cli_main

GAINS = jq.Gains(lambda_v=0.8, alpha_v=2.0, mu_v=1.9, lam=17.5, k_v=1.0, k_q=1.6)
GAINS = jax.tree.map(np.float64, GAINS)


def _mat(diag, off):
    """(N, 2, 2) matrices [[d, o], [-o, d]]."""
    return np.stack([np.stack([diag, off], -1), np.stack([-off, diag], -1)], -2)


def _mv(m, v):
    return np.einsum("kij,kj->ki", m, v)


def _fd(y, h):
    """Five-point central difference (interior samples 2..N-2)."""
    return (y[:-4] - 8 * y[1:-3] + 8 * y[3:-1] - y[4:]) / (12 * h)


@pytest.fixture(scope="module")
def figure8_flights():
    """Law-2 flights on the figure8 (continuous control, 5 m/s steady wind), both forms."""
    out = {}
    for integral in ("exact", "paper"):
        cfg = jq.Config(law=2, path="figure8", law2_integral=integral, duration=20.0)
        out[integral] = (cfg, jq.rollout(GAINS, cfg, jq.Wind.create(5.0, turbulence=0.0)))
    return out


def _law2_terms(cfg, tr):
    """V_c, and eq. 18's a_ref - M_i eps_dot - A_i eps with the two terms of the printed
    eq. 19 (-M_i_dot eps - A_i_dot q), from the recorded flight and the path alone."""
    ts = np.asarray(tr.t)
    ref = jax.tree.map(lambda a: np.asarray(a)[::2], jq.reference_grid(cfg, np.float64))
    c, c1 = ref.chi_dot, ref.chi_ddot
    c2 = np.asarray(jax.vmap(jax.grad(lambda t: reference(path_function(cfg), t).chi_ddot))(ts))
    eps = np.asarray(tr.error)[:, :2]
    eps_dot = np.asarray(tr.velocity)[:, :2] - ref.v[:, :2]
    a, mu = float(GAINS.alpha_v), float(GAINS.mu_v)
    m, a_i = _mat(mu + 0 * c, 2 * c), _mat(a - c**2, mu * c + c1)
    m_dot, a_dot = _mat(0 * c, 2 * c1), _mat(-2 * c * c1, mu * c1 + c2)
    eq18 = ref.a[:, :2] - _mv(m, eps_dot) - _mv(a_i, eps)
    extra = -_mv(m_dot, eps) - _mv(a_dot, np.asarray(tr.guidance_state))
    return np.asarray(tr.velocity_command), eq18, extra


def test_exact_integral_imposes_eq18_on_the_figure8(figure8_flights):
    cfg, tr = figure8_flights["exact"]
    assert not bool(tr.diverged)
    v_c, eq18, _ = _law2_terms(cfg, tr)
    err = np.abs(_fd(v_c, cfg.dt) - eq18[2:-2]).max() / np.abs(eq18).max()
    assert err < 1e-6, err


def test_printed_integral_adds_the_two_extra_terms(figure8_flights):
    cfg, tr = figure8_flights["paper"]
    v_c, eq18, extra = _law2_terms(cfg, tr)
    fd = _fd(v_c, cfg.dt)
    scale = np.abs(eq18).max()
    assert np.abs(fd - eq18[2:-2]).max() / scale > 0.1  # eq. 18 alone misses them
    # a brief transient near t = 11 s limits the five-point stencil to about 1e-5 here
    assert np.abs(fd - eq18[2:-2] - extra[2:-2]).max() / scale < 1e-4


@pytest.mark.parametrize("path", ["helix", "line"])
def test_exact_equals_printed_at_a_constant_turn_rate(path):
    """chi_ref_dot constant, chi_ref_ddot = 0: q_exact = A_i q_paper, the same command."""
    wind = jq.Wind.create(5.0, turbulence=0.2, seed=3)
    cfg = jq.Config(law=2, path=path, duration=10.0)
    a = jq.rollout(GAINS, cfg, wind)
    b = jq.rollout(GAINS, cfg.replace(law2_integral="exact"), wind)
    np.testing.assert_allclose(b.position, a.position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.velocity_command, a.velocity_command, rtol=0, atol=1e-12)
    assert float(b.ise) == pytest.approx(float(a.ise), rel=1e-12)


def test_the_flight_preset_flies_the_exact_integral():
    assert jq.Config.flight().law2_integral == "exact"
    assert jq.Config.flight(plant="nonholonomic").law2_integral == "exact"
    assert jq.Config().law2_integral == "paper"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"law2_integral": "exact", "law2_a_form": "paper"}, r"law2_integral.*law2_a_form"),
        ({"law2_integral": "closed"}, r"config\.law2_integral: .*'paper', 'exact'"),
        ({"law1_start": "soft"}, r"config\.law1_start: .*'reference', 'bumpless'"),
        ({"law1_fade": 0.0}, r"config\.law1_fade: .*\(0, inf\)"),
        ({"ii_drag": "full"}, r"config\.ii_drag: .*'none', 'nominal'"),
        ({"ii_drag": "nominal", "ii_form": "paper"}, r"ii_drag.*ii_form"),
    ],
)
def test_bad_option_values_name_their_fields(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jq.Config(**kwargs)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--law2-integral", "exact", "--law2-a-form", "paper"], "config.law2_integral"),
        (["--law2-integral", "closed"], "--law2-integral"),
        (["--ii-drag", "nominal", "--ii-form", "paper"], "config.ii_drag"),
        (["--law1-fade", "-1"], "config.law1_fade"),
    ],
)
def test_cli_rejects_bad_options_in_one_line(args, needle, capsys):
    assert cli_main(["simulate", "--duration", "0.05", *args]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], lines


# --------------------------------------------------------------------------- law 1's start


def test_law1_bumpless_start_commands_the_trimmed_air_velocity_and_fades():
    """W = 10 crosswind, trimmed, air-relative: V_c(0) is the air velocity flown, so the
    heading command starts at the crab heading, and q fades as q(0) exp(-t / tau)."""
    tau = 2.0
    cfg = jq.Config.flight(law=1, law1_start="bumpless", law1_fade=tau, duration=3.0)
    wind = jq.Wind.create(10.0, turbulence=0.0)
    tr = jq.rollout(GAINS, cfg, wind)
    ref0 = jq.reference(path_function(cfg), np.float64(0.0))
    air0 = np.asarray(ref0.v[:2]) - np.asarray(tr.wind[0, :2])
    np.testing.assert_allclose(tr.velocity_command[0], air0, rtol=1e-12)
    psi0 = float(tr.attitude[0, 2])
    assert float(tr.heading_command[0]) == pytest.approx(psi0, abs=1e-12)
    assert abs(psi0 - float(ref0.chi)) > 1.0  # the crab angle the reference start steps by
    q = np.asarray(tr.guidance_state)
    np.testing.assert_allclose(q, q[0] * np.exp(-np.asarray(tr.t) / tau)[:, None], atol=1e-9)
    plain = jq.rollout(GAINS, cfg.replace(law1_start="reference"), wind)
    # the gated heading input h + sigma wrap(chi_c - h), sigma = 1 / (1 + v_min^2 / V_ref^2)
    sigma = 1 / (1 + cfg.v_min**2 / float(np.sum(np.asarray(ref0.v[:2]) ** 2)))
    step = sigma * (float(ref0.chi) - psi0)
    assert float(plain.heading_command[0]) == pytest.approx(psi0 + step, abs=1e-12)
    assert not np.asarray(plain.guidance_state).any()


# --------------------------------------------------------------------------- speed loop


def _steady_airspeed(v_d, gains, cfg, drag_model: bool) -> float:
    """The equilibrium of the nonholonomic air-relative plant (V_dot = g tan(theta) - d V,
    u1 = m g / cos(theta), rho = cos(theta) / g) under the derived I&I law with its
    commands constant and x3 = 0: docs/model.md §7, solved for V."""
    d, g = cfg.drag_x, cfg.gravity
    lam, kv, kq = float(gains.lam), float(gains.k_v), float(gains.k_q)

    def u3(v):
        th = math.atan(d * v / g)
        rho = math.cos(th) / g
        out = -lam * rho * kv * (v - v_d) - (kv + lam * kq) * th
        if drag_model:
            out += d * ((lam + kq - d) * th + rho * v * (kv + (d - kq) * (d - lam)))
        return out

    return brentq(u3, 1e-6, 3 * v_d + 1, xtol=1e-14)


@pytest.mark.parametrize("ii_drag", ["none", "nominal"])
def test_steady_airspeed_equals_its_derived_value_on_the_line(ii_drag):
    cfg = jq.Config(
        law=1, path="line", wind_coupling="air-relative", ii_drag=ii_drag, duration=90.0,
        dt=0.01,
    )  # fmt: skip
    tr = jq.rollout(GAINS, cfg, jq.Wind.create(5.0, turbulence=0.0))
    v, v_d = float(tr.forward_speed[-1]), float(tr.speed_command[-1])
    assert v == pytest.approx(_steady_airspeed(v_d, GAINS, cfg, ii_drag == "nominal"), rel=1e-6)
    deficit = 1 / (1 + cfg.drag_x * (1 / float(GAINS.lam) + float(GAINS.k_q / GAINS.k_v)))
    if ii_drag == "none":  # the small-angle deficit of docs/model.md §7, to the angle's order
        assert v / v_d == pytest.approx(deficit, rel=0.02)
    else:
        assert v / v_d == pytest.approx(1.0, abs=0.01)
