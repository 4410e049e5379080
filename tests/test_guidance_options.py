"""Law 2's exact integral, law 1's bumpless start and the I&I law with the nominal drag
(docs/model.md §5, §7), checked against independent derivations in float64."""

import math
import pathlib

import jax
import numpy as np
import pytest

import jaxquad as jq
from jaxquad._io import read_gains
from jaxquad._paths import path_function, reference
from jaxquad.cli import main as cli_main

GAINS = jq.Gains(lambda_v=0.8, alpha_v=2.0, mu_v=1.9, lam=17.5, k_v=1.0, k_q=1.6)
GAINS = jax.tree.map(np.float64, GAINS)
ROOT = pathlib.Path(__file__).resolve().parents[1]
FLIGHT_GAINS = read_gains(ROOT / "results" / "tuning" / "flight" / "best_gains.json")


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


STARTS = ("bumpless", "reference")


@pytest.fixture(scope="module")
def law1_starts():
    """Law 1 on the flight preset (rigid body, sampled control, rotors), trimmed and
    crabbed into a W = 10 crosswind, from either start: 2-s flights."""
    cfg = jq.Config.flight(law=1, law1_start="bumpless", law1_fade=2.0, duration=2.0)
    wind = jq.Wind.create(10.0, turbulence=0.0)
    flights = {s: jq.rollout(GAINS, cfg.replace(law1_start=s), wind) for s in STARTS}
    return cfg, wind, flights


def test_law1_bumpless_start_commands_the_trimmed_air_velocity_and_fades(law1_starts):
    """Trimmed, air-relative: V_c(0) is the air velocity flown, so the heading command
    starts at the crab heading (the reference start steps it by sigma times the crab
    angle), and q fades as q(0) exp(-t / tau). Fails if "bumpless" starts with q(0) = 0
    or fades at another rate than 1 / law1_fade."""
    cfg, wind, flights = law1_starts
    tr, plain = flights["bumpless"], flights["reference"]
    ref0 = jq.reference(path_function(cfg), np.float64(0.0))
    air0 = np.asarray(ref0.v[:2]) - np.asarray(tr.wind[0, :2])
    np.testing.assert_allclose(tr.velocity_command[0], air0, rtol=1e-12)
    psi0 = float(tr.attitude[0, 2])
    assert float(tr.heading_command[0]) == pytest.approx(psi0, abs=1e-12)
    assert abs(psi0 - float(ref0.chi)) > 1.0  # the crab angle the reference start steps by
    q = np.asarray(tr.guidance_state)
    tau = cfg.law1_fade
    np.testing.assert_allclose(q, q[0] * np.exp(-np.asarray(tr.t) / tau)[:, None], atol=1e-9)
    # the gated heading input h + sigma wrap(chi_c - h), sigma = 1 / (1 + v_min^2 / V_ref^2)
    sigma = 1 / (1 + cfg.v_min**2 / float(np.sum(np.asarray(ref0.v[:2]) ** 2)))
    step = sigma * (float(ref0.chi) - psi0)
    assert float(plain.heading_command[0]) == pytest.approx(psi0 + step, abs=1e-12)
    assert not np.asarray(plain.guidance_state).any()


def test_law1_bumpless_start_keeps_the_rotors_out_of_saturation(law1_starts):
    """The start's claim (docs/model.md §5, §22 item 23) at W = 10: from the reference
    start the yaw demand of the crab-angle heading step saturates the rotors for most of
    the first 2 s; the bumpless start flies them without one saturated step, its peak
    yaw demand |u4| two orders of magnitude below. Fails if "bumpless" starts like
    "reference" (e.g. q(0) = 0, or the fade left out of V_c)."""
    _, _, flights = law1_starts
    peak = {s: float(np.abs(np.asarray(flights[s].inputs[:, 3])).max()) for s in STARTS}
    sat = {s: float(flights[s].saturation) for s in STARTS}
    assert sat["reference"] > 0.5 and sat["bumpless"] == 0.0, sat
    assert peak["bumpless"] < 0.01 * peak["reference"], peak
    assert not bool(flights["bumpless"].diverged)


# --------------------------------------------------------------------------- speed loop


@pytest.fixture(scope="module")
def line_speeds():
    """40-s flights of law 1 on the line (1 m/s, calm air, drag d = 0.35) under both
    I&I drag models: (config, {ii_drag: trajectory})."""
    cfg = jq.Config(law=1, path="line", duration=40.0, dt=0.01)
    return cfg, {
        m: jq.rollout(GAINS, cfg.replace(ii_drag=m), jq.Wind.calm()) for m in ("none", "nominal")
    }


def _settled(cfg, tr):
    """(V, V_d) at the end of a flight, after checking the pitch sits at the plant's
    drag trim tan(theta) = d V / g (V_dot = g tan(theta) - d V = 0, u1 = m g / cos theta)."""
    v, v_d = float(tr.forward_speed[-1]), float(tr.speed_command[-1])
    theta = math.atan(cfg.drag_x * v / cfg.gravity)
    assert float(tr.attitude[-1, 1]) == pytest.approx(theta, abs=1e-9)
    return v, v_d, theta


def test_drag_free_law_settles_at_its_deficit(line_speeds):
    """ii_drag="none" (docs/model.md §7). At an equilibrium with V_d constant and x3 = 0
    the law's bracket is zero, -lambda rho kV x1 = (kV + lambda kQ) x2 with
    rho = m / u1 = cos(theta) / g, and the plant's V_dot = 0 gives g tan(theta) = d V.
    So V_d - V = (1/lambda + kQ/kV) g theta / cos(theta) = D V theta / sin(theta), with
    D = d (1/lambda + kQ/kV):

        V / V_d = 1 / (1 + D theta / sin(theta))   exactly,
                ~ 1 / (1 + D)                      to small angles (the deficit of §7),

    which differ by about D theta^2 / (6 (1 + D)) = 7.8e-5 here (theta = 0.036 rad).
    Fails if the law's x1 or x2 coefficient changes."""
    cfg, flights = line_speeds
    v, v_d, theta = _settled(cfg, flights["none"])
    big_d = cfg.drag_x * (1 / float(GAINS.lam) + float(GAINS.k_q / GAINS.k_v))
    assert v / v_d == pytest.approx(1 / (1 + big_d * theta / math.sin(theta)), rel=1e-8)
    assert v / v_d == pytest.approx(1 / (1 + big_d), rel=1e-4)


def test_law_with_its_drag_model_settles_at_the_command(line_speeds):
    """ii_drag="nominal": the law is derived for x1_dot = x2 / rho - d V, so at its
    equilibrium V = V_d (docs/model.md §7), up to the model's x2 for the plant's sin(x2):
    theta - sin(theta) = theta^3 / 6 = 7.6e-6 rad of pitch left to the x1 term, about
    9.5e-5 of V here (at W = 5 crosswind, V_a = 5.1 m/s, it is 2.4e-3). Fails if a drag
    term's coefficient in x2 or V changes (the d x3 term is zero here:
    tests/test_model.py's pole test pins it)."""
    cfg, flights = line_speeds
    v, v_d, _ = _settled(cfg, flights["nominal"])
    assert v / v_d == pytest.approx(1.0, abs=1.2e-4)


@pytest.fixture(scope="module")
def observer_speeds():
    """40-s flights of law 2 on the flight preset (rigid body, rotors, sampled control with
    its 20 ms delay) on the line, ``ii_drag="observer"``, without gusts, at W = 5 and 10
    crosswind, on plants whose drag is 0.3x, 1x and 3x the nominal the controller knows:
    {(W, scale): trajectory}. One compiled loop, the plant's constants traced."""
    cfg = jq.Config.flight(law=2, path="line", ii_drag="observer", duration=40.0)
    nominal = cfg.physical()
    out = {}
    for w in (5.0, 10.0):
        for s in (0.3, 1.0, 3.0):
            phys = jq.scaled_physical(nominal, drag_scale=s)
            out[w, s] = jq.rollout(FLIGHT_GAINS, cfg, jq.Wind.create(w, turbulence=0.0), phys)
    return out


def test_observer_law_settles_at_the_command_for_any_drag(observer_speeds):
    """With the observer the equilibrium is V = V_d exactly, whatever the plant's drag
    (docs/model.md §7): xi_dot = 0 makes delta_hat = -x2 / rho, and the law's x2 terms
    cancel. The drag-free law settles at 0.32-0.82 V_d over these plants and the nominal
    law at 0.60-1.31 V_d (``python -m benchmarks tracking --steady``); here every plant
    flies within 5e-5 of V_d. Fails if the observer's a_f and the law's x2 / rho differ
    (the observer reading sin(theta) for theta leaves 1.1e-4 at W = 5, 0.3x drag)."""
    for (w, s), tr in observer_speeds.items():
        assert not bool(tr.diverged), (w, s)
        v, v_d = float(tr.forward_speed[-1]), float(tr.speed_command[-1])
        assert v / v_d == pytest.approx(1.0, abs=5e-5), (w, s, v, v_d)
