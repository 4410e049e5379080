"""The RK4 scan against its order and against a high-accuracy reference solver."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq

scipy_integrate = pytest.importorskip("scipy.integrate")
GAINS = jq.Gains.paper()


@pytest.mark.slow
def test_rk4_observed_order():
    winds = jq.wind_batch([5.0], [0], turbulence=0.0)
    ise = []
    for dt in (0.02, 0.01, 0.005):
        cfg = jq.Config(duration=4.0, dt=dt)
        ise.append(float(jq.evaluate(GAINS, cfg, winds).ise[0]))
    order = np.log2((ise[0] - ise[1]) / (ise[1] - ise[2]))
    assert abs(order - 4.0) < 0.3, (ise, order)


def _scan_and_dop853(speed, direction):
    cfg = jq.Config(duration=6.0, dt=0.00125)
    wind = jq.Wind.create(speed, direction=direction, turbulence=0.0)
    grid = jq.wind_grid(wind, cfg)
    ref0 = jq.reference(jq._paths.helix, jnp.asarray(0.0))
    x0, delta0 = jq.initial_state(ref0, grid[0], GAINS, cfg, jnp.float64)
    f = jax.jit(lambda t, x: jq.vector_field(t, x, GAINS, cfg, grid, delta0))
    sol = scipy_integrate.solve_ivp(
        lambda t, x: np.asarray(f(t, x)), (0.0, cfg.duration), np.asarray(x0),
        method="DOP853", rtol=1e-10, atol=1e-12,
    )  # fmt: skip
    assert sol.success
    tr = jq.rollout(GAINS, cfg, wind)
    return float(tr.ise), sol.y[-3, -1] / cfg.duration, float(tr.speed_command.min())


@pytest.mark.parametrize(
    "speed, direction", [(0.0, np.pi / 2), (10.0, -np.pi / 2), (10.0, 0.0)],
    ids=["calm", "10-lateral-minus-Y", "10-headwind"],
)  # fmt: skip
@pytest.mark.slow
def test_scan_matches_dop853(speed, direction):
    """ISE of the scan at dt = 1.25 ms equals solve_ivp(DOP853, rtol 1e-10) of the same
    vector field to 1e-6 relative."""
    ise_scan, ise_ref, _ = _scan_and_dop853(speed, direction)
    assert ise_scan == pytest.approx(ise_ref, rel=1e-6)


@pytest.mark.slow
def test_dop853_near_zero_speed_command():
    """With 10 m/s along +Y (the default direction) the commanded velocity V_c passes within
    2 mm/s of zero near t = 1.5 s, where ||V_c|| has a corner of the spec's model: RK4 then
    converges at reduced order and agrees with DOP853 to about 3e-5 at dt = 1.25 ms (not
    1e-6). This test pins that finding: the passage exists, and the agreement is 1e-4."""
    ise_scan, ise_ref, min_cmd = _scan_and_dop853(10.0, np.pi / 2)
    assert min_cmd < 2e-3
    assert ise_scan == pytest.approx(ise_ref, rel=1e-4)
    assert abs(ise_scan / ise_ref - 1) > 1e-6
