"""Bad input: a clear ValueError naming the field and the accepted values."""

import jax
import jax.numpy as jnp
import pytest

import jaxquad as jq

GAINS = jq.Gains.paper()
CFG = jq.Config(duration=1.0, dt=0.01)
WINDS = jq.wind_batch([1.0], [0, 1])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"dt": 0.0}, r"config\.dt: .*\(0, inf\)"),
        ({"dt": -0.01}, r"config\.dt"),
        (
            {"duration": 1.0, "dt": 0.3},
            r"config\.duration: duration / dt must be a positive integer",
        ),
        ({"duration": float("nan")}, r"config\.duration"),
        (
            {"plant": "quad"},
            r"config\.plant: unknown value 'quad'; accepted: 'nonholonomic', 'rigid-body'",
        ),
        ({"law": 3}, r"config\.law: unknown value 3; accepted: 1, 2"),
        ({"path": "circle"}, r"config\.path: unknown value 'circle'"),
        ({"ii_form": "printed"}, r"config\.ii_form: .*'derived', 'paper'"),
        ({"law2_start": "zero"}, r"config\.law2_start: .*'reference', 'bumpless'"),
        ({"wind_coupling": "both"}, r"config\.wind_coupling"),
        ({"plant": "rigid-body", "wind_coupling": "air-relative"}, r"config\.wind_coupling"),
        (
            {"path_params": {"radius": 2.0, "pitch": 1.0}},
            r"config\.path_params: unknown parameter 'pitch'",
        ),
        ({"drag_x": -0.1}, r"config\.drag_x: .*\[0, inf\)"),
        ({"filter_bandwidth": 0}, r"config\.filter_bandwidth"),
        ({"max_tilt": float("inf")}, r"config\.max_tilt"),
        ({"penalty": 2500.0}, r"config\.penalty: must exceed max_position_error\^2 = 2500"),
        ({"max_position_error": 200.0}, r"config\.penalty: must exceed .* 40000"),
    ],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jq.Config(**kwargs)


@pytest.mark.parametrize(
    "field, value", [("lambda_v", 0.0), ("k_q", -1.0), ("lam", float("nan")), ("k_v", float("inf"))]
)
def test_bad_gains(field, value):
    bad = GAINS._replace(**{field: jnp.asarray(value)})
    with pytest.raises(ValueError, match=rf"gains\.{field}: must be finite and > 0"):
        jq.evaluate(bad, CFG, WINDS)
    with pytest.raises(ValueError, match=rf"gains\.{field}"):
        jq.rollout(bad, CFG)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"speed": -1.0}, r"wind\.speed: must be >= 0"),
        ({"speed": float("nan")}, r"wind\.speed: must be finite"),
        ({"speed": 1.0, "turbulence": -0.2}, r"wind\.intensity_h"),
        ({"speed": 1.0, "direction": float("inf")}, r"wind\.direction"),
    ],
)
def test_bad_wind(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jq.Wind.create(**kwargs)


def test_bad_shapes():
    with pytest.raises(ValueError, match=r"wind\.direction: batch shape"):
        jq.evaluate(GAINS, CFG, WINDS._replace(direction=jnp.zeros(3)))
    with pytest.raises(ValueError, match=r"wind\.key: expected shape"):
        jq.evaluate(GAINS, CFG, WINDS._replace(key=jnp.zeros((2, 3), jnp.uint32)))
    with pytest.raises(ValueError, match=r"gains: every field must have the same batch shape"):
        jq.evaluate(GAINS._replace(lam=jnp.ones(3) * 30), CFG, WINDS)
    with pytest.raises(ValueError, match=r"rollout: expects scalar gains and one unbatched wind"):
        jq.rollout(GAINS, CFG, WINDS)
    with pytest.raises(ValueError, match=r"wind_batch: mean_speeds and seeds must be non-empty"):
        jq.wind_batch([], [0])
    with pytest.raises(ValueError, match=r"gains: unknown field 'lambda'"):
        jq.Gains.from_dict({"lambda": 1.0})
    with pytest.raises(ValueError, match=r"config: expected a jaxquad.Config"):
        jq.evaluate(GAINS, {"dt": 0.01}, WINDS)


@pytest.mark.slow
def test_checks_skip_traced_values():
    """Under grad the gain check must not touch tracers (and still computes)."""
    g = jax.grad(lambda lam: jq.evaluate(GAINS._replace(lam=lam), CFG, WINDS).ise.sum())(30.0)
    assert jnp.isfinite(g)
