"""The control delay read at a traced index (docs/model.md §14): ``config.delay`` sizes the
delay line, and one compiled loop flies every delay up to it (``delay=`` of ``rollout`` and
``evaluate``) bitwise as the Config with that delay flies it, on every delay of the
robustness grid (§20); the ``delay`` argument's checks; the gradient through the traced
path; one compile per law in ``robustness.assess``. Flights of 0.5-1 s, the flight preset
(rotors: the line feeds the mixer) unless said otherwise."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad import _actuators as act
from jaxquad import robustness
from jaxquad._evaluate import _evaluate_jit

GRID = robustness.delay_grid(0.005)  # 0, 5, ..., 100 ms
FLIGHT = jq.Config.flight(duration=1.0, law=2)  # its own delay: 20 ms
LINE = FLIGHT.replace(delay=GRID[-1])  # the delay line of the whole grid (21 rows)
WIND = jq.Wind.create(5.0, turbulence=0.2, seed=1)
WINDS = jq.wind_batch([5.0], [0, 1])
CORNER = (1.2, 1.6)  # a plant corner (mass, drag scale) of robustness


def _gains(dtype=jnp.float64):
    return jq.Gains.paper(dtype)._replace(mu_v=jnp.asarray(3.13, dtype))  # law 2 flies


def _assert_bitwise(a, b, fields):
    for name, x, y in zip(fields, a, b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)


# --------------------------------------------------------------------------- the line


def test_delay_line_reads_every_delay_up_to_its_length_at_a_traced_index():
    n_max, n = 6, 20
    u = (1.0 + jnp.arange(n, dtype=float))[:, None] * jnp.asarray([1.0, -2.0, 3.0, 0.5])

    def line(steps):
        def body(buf, ku):
            out, buf = act.delay_push(buf, ku[0], ku[1], steps)
            return buf, out

        buf0 = act.delay_init(u[0], act.delay_rows(n_max, traced=True))
        return jax.lax.scan(body, buf0, (jnp.arange(n), u))[1]

    assert act.delay_rows(n_max, traced=True) == n_max + 1 and act.delay_rows(n_max) == n_max
    out = jax.jit(jax.vmap(line))(jnp.arange(n_max + 1))  # one trace, every delay
    for d in range(n_max + 1):
        np.testing.assert_array_equal(out[d], u[np.maximum(np.arange(n) - d, 0)], err_msg=d)
    # without a delay there is no buffer: the demand passes straight through
    assert act.delay_rows(0) == act.delay_rows(0, traced=True) == 0
    empty = act.delay_init(u[0], 0)
    assert empty.shape == (0, 4)
    passed, buf = act.delay_push(empty, 3, u[3], 0)
    np.testing.assert_array_equal(passed, u[3])
    assert buf.shape == (0, 4)


@pytest.mark.parametrize(
    ("delay", "needle"),
    [
        (0.105, r"delay: accepted range \[0, config\.delay\] = \[0, 0\.1\] s .* got 0\.105 s"),
        (-0.005, r"delay: accepted range \[0, config\.delay\]"),
        (np.array([0.01, 0.2]), r"delay: accepted range .* got 0\.2 s"),
        (0.0123, r"delay: must be a whole multiple of dt = 0\.005 s, got 0\.0123 s"),
        (float("nan"), "delay: must be a whole multiple of dt"),
        (np.full(3, 0.01), r"delay: must be a scalar or have the wind batch's shape \(2,\)"),
    ],
)
def test_delay_outside_the_line_is_an_error(delay, needle):
    with pytest.raises(ValueError, match=needle):
        jq.evaluate(_gains(), LINE, WINDS, delay=delay)


def test_delay_needs_a_line_and_rollout_takes_one_delay():
    # no delay line (continuous control, or no delay): only 0 is accepted
    with pytest.raises(ValueError, match=r"= \[0, 0\.0\] s"):
        jq.evaluate(_gains(), jq.Config(duration=1.0), WINDS, delay=0.005)
    with pytest.raises(ValueError, match=r"config\.delay\] = \[0, 0\.02\] s"):
        jq.rollout(_gains(), FLIGHT, WIND, delay=0.025)
    with pytest.raises(ValueError, match=r"wind batch's shape \(\)"):
        jq.rollout(_gains(), LINE, WIND, delay=np.zeros(2))


def test_traced_delay_applies_the_demand_of_exactly_d_steps_ago():
    """Ideal actuators: what reaches the plant is the delayed demand itself."""
    cfg = jq.Config(
        duration=0.5, control="sampled", delay=GRID[-1], initial_offset=(0.3, -0.2, 0.1)
    )
    for d in GRID:  # one compile
        tr = jq.rollout(jq.Gains.paper(), cfg, delay=d)
        applied, demand = np.asarray(tr.applied_inputs), np.asarray(tr.inputs)
        steps = np.maximum(np.arange(len(demand)) - round(d / cfg.dt), 0)
        np.testing.assert_array_equal(applied, demand[steps], err_msg=d)
        assert d == 0 or not np.array_equal(applied, demand)


# --------------------------------------------------------------------------- bitwise


@pytest.mark.parametrize(
    "delay", [pytest.param(d, marks=() if d == FLIGHT.delay else pytest.mark.slow) for d in GRID]
)
def test_traced_delay_equals_the_static_one_bitwise(delay):
    """Every Trajectory field (the costs among them), float64, every grid delay."""
    static = jq.rollout(_gains(), FLIGHT.replace(delay=delay), WIND)  # one compile per delay
    traced = jq.rollout(_gains(), LINE, WIND, delay=delay)  # one compile for the grid
    _assert_bitwise(static, traced, jq.Trajectory._fields)
    assert float(static.ise) > 0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("dtype", "delay"),
    [(jnp.float64, d) for d in (0.0, 0.005, 0.02, 0.1)]
    + [(jnp.float32, d) for d in (0.0, 0.02, 0.1)],
)
def test_evaluate_at_a_traced_delay_equals_the_static_config_bitwise(dtype, delay):
    """What the robustness walk flies (the grid's line at ``delay=d``, one compile for the
    grid) gives every Costs field of the Config with that delay, bitwise; so do a delay
    per flight in the batch (vmapped) and, at the Config's delay, a plant corner."""
    gains = _gains(dtype)
    alone = jq.evaluate(gains, FLIGHT.replace(delay=delay), WINDS)  # one compile per delay
    assert alone.ise.dtype == dtype
    _assert_bitwise(alone, jq.evaluate(gains, LINE, WINDS, delay=delay), jq.Costs._fields)
    mixed = jq.evaluate(gains, LINE, WINDS, delay=np.asarray([delay, 0.055]))
    first = [a[0] for a in mixed]
    _assert_bitwise([a[0] for a in alone], first, jq.Costs._fields)
    second = [a[1] for a in jq.evaluate(gains, LINE, WINDS, delay=0.055)]
    _assert_bitwise(second, [a[1] for a in mixed], jq.Costs._fields)
    if delay == FLIGHT.delay:
        plant = jq.scaled_physical(FLIGHT.physical(dtype), *CORNER)
        corner = jq.evaluate(gains, FLIGHT, WINDS, plant)
        _assert_bitwise(
            corner, jq.evaluate(gains, LINE, WINDS, plant, delay=delay), jq.Costs._fields
        )


def test_corner_costs_check_the_line():
    with pytest.raises(ValueError, match="robustness.line"):
        robustness.corner_costs(_gains(), FLIGHT, WINDS, line=LINE.replace(law=1))
    with pytest.raises(ValueError, match=r"delay: accepted range .* = \[0, 0\.01\] s"):
        robustness.corner_costs(_gains(), FLIGHT, WINDS, line=FLIGHT.replace(delay=0.01))


@pytest.mark.slow
def test_gradient_through_the_traced_delay_equals_the_static_one():
    cfg = jq.Config.flight(duration=0.5, dt=0.01, law=2)  # 20 ms: 2 steps
    line = cfg.replace(delay=0.05)

    def mean_ise(g, c, **kw):
        return jq.evaluate(g, c, WINDS, **kw).ise.mean()

    static = jax.grad(mean_ise)(_gains(), cfg)
    traced = jax.grad(lambda g: mean_ise(g, line, delay=0.02))(_gains())
    assert all(np.isfinite(float(v)) and float(v) != 0 for v in static[1:])  # law 2: not lambda_v
    _assert_bitwise(static, traced, jq.Gains._fields)


@pytest.mark.slow
def test_assess_compiles_one_loop_per_law():
    """The delay walk and the corners of a sampled Config: one evaluate compile per law."""
    cfg = jq.Config.flight(duration=0.5, dt=0.005)
    winds = jq.wind_batch([1.0], [0, 1, 2])
    before = _evaluate_jit._cache_size()
    report = robustness.assess(_gains(), cfg, winds, laws=(1, 2), max_delay=0.02)
    assert _evaluate_jit._cache_size() - before == 2
    assert [e["law"] for e in report] == [1, 2] and all(len(e["corners"]) == 4 for e in report)
