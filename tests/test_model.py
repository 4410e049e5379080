"""The model against analytic results: linearised poles and a wind steady state."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad._closed_loop import Blocks, join, split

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


def _drag_trim(ii_drag="nominal", **fields):
    """The equilibrium of the I&I law with its drag model (``ii_drag="nominal"``, d = dx =
    0.35) flying the line at V = 1 m/s with theta* = 0: (f(x*), df/dx(x*), the blocks'
    indices).

    The design model (docs/model.md §7) is small-angle with rho = m / u1 held constant;
    the plant's V_dot = g tan(theta) - d V_air and the law's rho = cos(theta) / g agree
    with it to first order only at theta = 0 (in calm air the drag trim
    theta* = atan(d V / g) = 0.036 rad moves the poles by 4e-3). The along-heading plant's
    drag acts on V_air = V - w . h, so a tailwind w = 1 m/s along +X makes theta* = 0 while
    the drag's rate dV_dot/dV = -d and all three drag terms of the law stay in the
    Jacobian. The vehicle is on the line (p = p_ref(0), V = 1 along +X, level, rates zero,
    filters at rest, law 1). The law believes in a drag d V that the tailwind cancels, so
    it holds V_d < V: Newton steps on the position x (whose lag eps_x sets ||V_c||) and
    the speed filter's rest value V_d zero theta_ddot and the filter's V_d_dddot.
    """
    cfg = jq.Config(path="line", ii_drag=ii_drag, duration=1.0, **fields)
    wind = jnp.tile(jnp.asarray([1.0, 0.0, 0.0]), (cfg.n_steps + 1, 1))  # steady tailwind
    vehicle = jnp.asarray([0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # at p_ref(0), V = 1
    rest = jnp.asarray([1.0, 0.0, 0.0])
    z2, z3, empty = jnp.zeros(2), jnp.zeros(3), jnp.zeros(0)
    # the observer at rest: a_f = theta u1 / m = 0, so delta_hat = xi + gamma V = 0
    observer = jnp.asarray([-cfg.observer_bandwidth * 1.0]) if ii_drag == "observer" else empty
    x = join(Blocks(vehicle, empty, z2, empty, rest, z3, observer, z3))
    idx = split(np.arange(x.shape[0]), cfg)
    unknown = np.array([idx.vehicle[0], idx.speed[0]])
    residual = np.array([idx.vehicle[6], idx.speed[2]])
    f = lambda x: jq.vector_field(0.0, x, GAINS, cfg, wind, z2)  # noqa: E731
    field_and_jacobian = jax.jit(lambda x: (f(x), jax.jacfwd(f)(x)))
    for _ in range(3):
        fx, jac = map(np.asarray, field_and_jacobian(x))
        x = x.at[unknown].add(-np.linalg.solve(jac[np.ix_(residual, unknown)], fx[residual]))
    return (*map(np.asarray, field_and_jacobian(x)), idx)


def test_ii_law_with_its_drag_model_has_designed_poles():
    """Linearised at the drag trim of :func:`_drag_trim`, the V, theta, theta_dot block
    of ``ii_drag="nominal"`` has the roots of (s + lambda)(s^2 + kQ s + kV), which holds
    only if every drag term cancels (docs/model.md §7). Fails if the bracket's d x3 term
    flips sign or becomes -5 d x3 (the s^2 coefficient moves by 2 d or 6 d), or if a
    drag term's coefficient in x2 or V changes."""
    lam, kv, kq = float(GAINS.lam), float(GAINS.k_v), float(GAINS.k_q)
    fx, jac, idx = _drag_trim()
    steady = np.zeros_like(fx)
    steady[idx.vehicle[0]] = 1.0  # x_dot = V_ref: eps steady, every other rate zero
    held = np.concatenate([idx.vehicle, idx.q, idx.speed, idx.heading])  # not the costs
    np.testing.assert_allclose(fx[held], steady[held], rtol=0, atol=1e-12)
    eig = np.sort_complex(np.linalg.eigvals(_block(jac, SPEED_PITCH)))
    designed = np.sort_complex(np.roots(np.polymul([1, lam], [1, kq, kv])))
    np.testing.assert_allclose(eig, designed, rtol=0, atol=1e-8)


@pytest.mark.parametrize("gamma", [0.5, 2.0, 8.0])
def test_observer_law_has_the_poles_of_its_linear_model(gamma):
    """``ii_drag="observer"`` linearised at the trim of :func:`_drag_trim` (rho = 1/g,
    the plant's drag rate d = 0.35 on V): the V, theta, theta_dot, xi block has the
    eigenvalues of the (x1, x2, x3, delta_hat) model of docs/model.md §7 (xi = delta_hat -
    gamma V is a change of coordinates), which at d = 0 factors into the designed
    (s + lambda)(s^2 + kQ s + kV) and the observer's s + gamma. Fails if the law's
    -(kV + lambda kQ) rho delta_hat term changes sign or coefficient, if the observer's
    rate misses its a_f, or if the estimate is not xi + gamma V."""
    lam, kv, kq = float(GAINS.lam), float(GAINS.k_v), float(GAINS.k_q)
    base = jq.Config(path="line", ii_drag="observer", observer_bandwidth=gamma)
    fx, jac, idx = _drag_trim("observer", observer_bandwidth=gamma)
    block = [*SPEED_PITCH, int(idx.observer[0])]
    assert abs(fx[idx.observer[0]]) < 1e-12  # the observer at rest
    eig = np.sort_complex(np.linalg.eigvals(_block(jac, block)))
    d, rho, k = base.drag_x, 1 / base.gravity, kv + lam * kq
    model = np.array([
        [-d, 1 / rho, 0, 0], [0, 0, 1, 0],
        [-lam * rho * kv, -k, -(kq + lam), -k * rho], [-gamma * d, 0, 0, -gamma],
    ])  # fmt: skip
    np.testing.assert_allclose(eig, np.sort_complex(np.linalg.eigvals(model)), atol=1e-8)
    model[:, 0] = [0, 0, -lam * rho * kv, 0]  # d = 0: the designed poles and the observer's
    designed = np.polymul(np.polymul([1, lam], [1, kq, kv]), [1, gamma])
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(model)), np.sort_complex(np.roots(designed)),
        atol=1e-9,
    )  # fmt: skip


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
