"""The model against analytic results: linearised poles and a wind steady state."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad._closed_loop import split

GAINS = jq.Gains.paper()


def _trim_jacobian(ii_form):
    """Jacobian of f(t, x) at steady flight on the line path (V = 1 m/s along +X), drag
    zero, calm air: vehicle on the reference, V_r = V, theta = 0, filters at rest."""
    cfg = jq.Config(path="line", ii_form=ii_form, drag_x=0.0, drag_y=0.0, drag_z=0.0, duration=1.0)
    ref0 = jq.reference(lambda t: jnp.stack([t, 0 * t, 1 + 0 * t]), jnp.asarray(0.0))
    grid = jq.wind_grid(jq.Wind.calm(), cfg)
    x0, delta0 = jq.initial_state(ref0, grid[0], GAINS, cfg, jnp.float64)
    x0 = x0.at[3].set(1.0)  # V_r = V: steady forward flight
    jac = jax.jacfwd(lambda x: jq.vector_field(0.0, x, GAINS, cfg, grid, delta0))(x0)
    return np.asarray(jac)


def _block(jac, idx):
    return jac[np.ix_(idx, idx)]


SPEED_PITCH = [3, 5, 6]  # V_r, theta, theta_dot
YAW = [7, 8]  # psi, psi_dot
ALTITUDE = [2, 4]  # z, z_dot


@pytest.mark.slow
def test_derived_form_has_designed_poles():
    lam, kv, kq = float(GAINS.lam), float(GAINS.k_v), float(GAINS.k_q)
    eig = np.sort_complex(np.linalg.eigvals(_block(_trim_jacobian("derived"), SPEED_PITCH)))
    designed = np.sort_complex(np.roots(np.polymul([1, lam], [1, kq, kv])))
    np.testing.assert_allclose(eig, designed, rtol=0, atol=1e-8)


@pytest.mark.slow
def test_paper_form_has_the_printed_cubic():
    lam, kv, kq = float(GAINS.lam), float(GAINS.k_v), float(GAINS.k_q)
    eig = np.sort_complex(np.linalg.eigvals(_block(_trim_jacobian("paper"), SPEED_PITCH)))
    printed = np.sort_complex(np.roots([1, kq + lam, kv + lam * kq, kv]))
    np.testing.assert_allclose(eig, printed, rtol=0, atol=1e-8)
    assert abs(eig.real.max() - (-0.0725)) < 5e-3  # the slow pole the spec points out


@pytest.mark.parametrize(
    "idx, poly",
    [(YAW, [1.0, 16.0, 64.0]), (ALTITUDE, [1.0, 8.0, 16.0])],
    ids=["yaw", "altitude"],
)
@pytest.mark.slow
def test_yaw_and_altitude_blocks(idx, poly):
    block = _block(_trim_jacobian("derived"), idx)
    np.testing.assert_allclose(np.poly(block), poly, rtol=1e-8, atol=1e-8)


@pytest.mark.slow
def test_crosswind_steady_state_line_path():
    """Line path p_ref = (V t, 0, z0), constant crosswind w = (0, W, 0), air-relative
    coupling (p_dot = V_a h + w), turbulence off.

    Law 1: at steady state eps is constant, so p_dot = V_ref: V_a h = V_ref - w, i.e. the
    heading h is the direction of V_ref - w. The heading loop aligns h with V_c, so
    V_c = V_ref - lambda_v eps is parallel to V_ref - w (whatever its magnitude, hence
    whatever the I&I loop's steady speed deficit). With n the unit normal of V_ref - w,
    n . V_c = 0 gives n . eps = n . V_ref / lambda_v. For V_ref = (V, 0), w = (0, W):
    n = (W, V) / sqrt(V^2 + W^2) and n . eps = W V / (lambda_v sqrt(V^2 + W^2)).

    Law 2: q_dot = eps; a steady V_c needs a constant A_i q, so q is constant and eps = 0.
    """
    gains = GAINS._replace(mu_v=jnp.asarray(5.0))
    v, w_speed = 1.0, 2.0
    wind = jq.Wind.create(w_speed, turbulence=0.0)
    n = np.array([w_speed, v]) / np.hypot(v, w_speed)
    expected = w_speed * v / (float(gains.lambda_v) * np.hypot(v, w_speed))
    for law in (1, 2):
        cfg = jq.Config(
            law=law, path="line", path_params={"speed": v}, wind_coupling="air-relative",
            duration=15.0, dt=0.01,
        )  # fmt: skip
        tr = jq.rollout(gains, cfg, wind)
        assert not bool(tr.diverged)
        e_end = np.asarray(tr.error[-1, :2])
        if law == 1:
            assert n @ e_end == pytest.approx(expected, rel=0.01)
            # and the error really is steady: same over the last second
            np.testing.assert_allclose(tr.error[-100, :2], e_end, atol=1e-6)
        else:
            assert np.linalg.norm(e_end) < 1e-3 * expected


def test_state_layout_blocks():
    cfg = jq.Config(duration=1.0)
    assert jq.state_size(cfg) == 20 and jq.state_size(cfg.replace(plant="rigid-body")) == 23
    b = split(jnp.arange(20.0), cfg)
    assert b.vehicle.shape == (9,) and b.cost.tolist() == [17.0, 18.0, 19.0]


@pytest.mark.slow
def test_waypoint_path_interpolates_and_is_smooth():
    ts = np.linspace(0.0, 10.0, 21)
    pts = np.asarray(jax.vmap(jq._paths.helix)(jnp.asarray(ts)))
    path = jq.waypoint_path(ts, pts)
    np.testing.assert_allclose(jax.vmap(path)(jnp.asarray(ts)), pts, atol=1e-12)
    # C2 at an interior knot: first and second derivatives continuous
    d1 = jax.jacfwd(path)
    d2 = jax.jacfwd(d1)
    knot = ts[7]
    np.testing.assert_allclose(d1(knot - 1e-9), d1(knot + 1e-9), atol=1e-6)
    np.testing.assert_allclose(d2(knot - 1e-9), d2(knot + 1e-9), atol=1e-6)
    # and close to the helix it samples
    mid = 3.3
    np.testing.assert_allclose(path(mid), jq._paths.helix(mid), atol=2e-3)
    cfg = jq.Config(path=path, duration=2.0, dt=0.01)
    assert cfg == jq.Config(path=jq.waypoint_path(ts, pts), duration=2.0, dt=0.01)
    tr = jq.rollout(GAINS, cfg)
    assert not bool(tr.diverged) and np.isfinite(float(tr.ise))


def test_reference_quantities_of_helix():
    """chi_ref_dot of the helix is omega, chi_ref_ddot zero, chi_ref = omega t (wrapped)."""
    r = jax.vmap(lambda t: jq.reference(jq._paths.helix, t))(jnp.linspace(0.0, 6.0, 7))
    np.testing.assert_allclose(r.chi_dot, 0.5, atol=1e-12)
    np.testing.assert_allclose(r.chi_ddot, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.unwrap(np.asarray(r.chi)), 0.5 * np.linspace(0, 6, 7), atol=1e-12)


def test_law2_a_matrix_forms():
    """A_i entries: derived [[a - c^2, mu c + c'], [-(mu c + c'), a - c^2]] and the printed
    [[a - c^2, mu c + c'], [-mu c, a - c^2 - c']], read off as Jacobians in q."""
    from jaxquad._guidance import law2_matrices_apply

    c, cdd, a, mu = 0.4, 0.3, 5.0, 2.0
    ref = jq.RefSample(jnp.zeros(3), jnp.zeros(3), jnp.zeros(3), 0.0, c, cdd)
    g = GAINS._replace(alpha_v=a, mu_v=mu)
    for form, expected in (
        ("derived", [[a - c**2, mu * c + cdd], [-(mu * c + cdd), a - c**2]]),
        ("paper", [[a - c**2, mu * c + cdd], [-mu * c, a - c**2 - cdd]]),
    ):
        jac = jax.jacfwd(lambda q, form=form: law2_matrices_apply(jnp.zeros(2), q, ref, g, form))
        np.testing.assert_allclose(jac(jnp.zeros(2)), expected, atol=1e-14)
    with pytest.raises(ValueError, match=r"config\.law2_a_form"):
        jq.Config(law2_a_form="printed")
