"""Batching, gradients and NaN safety of the rollout."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq

GAINS = jq.Gains.paper()
FLY2 = GAINS._replace(mu_v=jnp.asarray(5.0))  # law 2 flies with mu_v = 5
CFG1 = jq.Config(law=1, duration=2.0, dt=0.01)
CFG2 = CFG1.replace(law=2)
WINDS = jq.wind_batch([1.0, 5.0], [0, 1], turbulence=0.2)


def _batch_mean(cfg):
    return jax.jit(lambda g: jq.evaluate(g, cfg, WINDS).ise.mean())


@pytest.mark.slow
@pytest.mark.parametrize("cfg, gains", [(CFG1, GAINS), (CFG2, FLY2)], ids=["law1", "law2"])
def test_gradient_matches_central_differences(cfg, gains):
    f = _batch_mean(cfg)
    grad = jax.grad(f)(gains)
    unused = {"alpha_v", "mu_v"} if cfg.law == 1 else {"lambda_v"}
    for name in gains._fields:
        g = float(getattr(grad, name))
        if name in unused:
            assert g == 0.0, name
            continue
        x = float(getattr(gains, name))
        h = 1e-5 * x
        up = f(gains._replace(**{name: jnp.asarray(x + h)}))
        dn = f(gains._replace(**{name: jnp.asarray(x - h)}))
        fd = float((up - dn) / (2 * h))
        assert g == pytest.approx(fd, rel=1e-5), name


def test_evaluate_equals_loop_of_rollouts():
    costs = jq.evaluate(GAINS, CFG1, WINDS)
    for i in range(WINDS.speed.shape[0]):
        w = jax.tree.map(lambda a, i=i: a[i], WINDS)
        tr = jq.rollout(GAINS, CFG1, w)
        assert float(costs.ise[i]) == pytest.approx(float(tr.ise), rel=1e-12)
        assert float(costs.ise_planar[i]) == pytest.approx(float(tr.ise_planar), rel=1e-12)
        assert float(costs.ise_heading[i]) == pytest.approx(float(tr.ise_heading), rel=1e-12)


@pytest.mark.slow
def test_batched_gains_and_vmap_agree():
    batch = jax.tree.map(lambda a: jnp.stack([a, 1.3 * a]), GAINS)
    both = jq.evaluate(batch, CFG1, WINDS)
    assert both.ise.shape == (2, 4)
    vm = jax.vmap(lambda g: jq.evaluate(g, CFG1, WINDS).ise)(batch)
    np.testing.assert_allclose(both.ise, vm, rtol=1e-12)
    np.testing.assert_allclose(both.ise[0], jq.evaluate(GAINS, CFG1, WINDS).ise, rtol=1e-12)
    # multi-axis wind batches keep their shape
    w2 = jax.tree.map(lambda a: a.reshape(2, 2, *a.shape[1:]), WINDS)
    assert jq.evaluate(GAINS, CFG1, w2).ise.shape == (2, 2)


@pytest.mark.slow
def test_mixed_healthy_and_diverged_batch():
    """A flight in a 300 m/s wind diverges; its neighbours keep their own values, and the
    batch gradient stays finite."""
    winds = jq.wind_batch([1.0, 300.0, 5.0], [0], turbulence=0.0)
    mixed = jq.evaluate(GAINS, CFG1, winds)
    assert mixed.diverged.tolist() == [False, True, False]
    assert float(mixed.ise[1]) == float(mixed.ise_planar[1]) == CFG1.penalty == 1e4
    # the heading ISE of a diverged flight is its bound pi^2 rad^2, not the penalty in m^2;
    # every flight that flew stays below max_position_error^2 < penalty
    assert float(mixed.ise_heading[1]) == pytest.approx(np.pi**2, rel=1e-15)
    assert float(np.asarray(mixed.ise)[[0, 2]].max()) < CFG1.max_position_error**2 < CFG1.penalty
    for i in (0, 2):
        w = jax.tree.map(lambda a, i=i: a[i : i + 1], winds)
        alone = jq.evaluate(GAINS, CFG1, w)
        # its own value: alone or beside a diverged flight, to the last bits that XLA:CPU's
        # vectorised kernels may round differently with a flight's place in the batch
        assert float(alone.ise[0]) == pytest.approx(float(mixed.ise[i]), rel=1e-14, abs=0)
    grad = jax.grad(lambda g: jq.evaluate(g, CFG1, winds).ise.sum())(GAINS)
    assert all(np.isfinite(float(v)) for v in grad)
    tr = jq.rollout(GAINS, CFG1, jax.tree.map(lambda a: a[1], winds))
    assert bool(tr.diverged) and 0 < float(tr.diverged_at) < CFG1.duration
    assert np.all(np.isfinite(np.asarray(tr.position)))
    # frozen after divergence
    k = int(round(float(tr.diverged_at) / CFG1.dt))
    np.testing.assert_array_equal(tr.position[k], tr.position[-1])


@pytest.mark.slow
def test_diverging_gains_give_finite_gradient():
    """Law 2 with the paper's gains diverges (docs/model.md §22): penalty, zero gradient."""
    cfg = jq.Config(law=2, duration=16.0, dt=0.02)
    winds = jq.wind_batch([0.0], [0], turbulence=0.0)
    c = jq.evaluate(GAINS, cfg, winds)
    assert bool(c.diverged[0]) and float(c.ise[0]) == cfg.penalty
    grad = jax.grad(lambda g: jq.evaluate(g, cfg, winds).ise.sum())(GAINS)
    assert all(float(v) == 0.0 for v in grad)


@pytest.mark.slow
def test_zero_velocity_command_is_nan_free():
    """Bumpless law-2 start: V_c(0) = v_xy(0) = 0 at hover, the heading gate's corner."""
    cfg = CFG2.replace(law2_start="bumpless")
    tr = jq.rollout(FLY2, cfg, jq.Wind.calm())
    assert float(tr.speed_command[0]) == 0.0
    assert np.all(np.isfinite(np.asarray(tr.position))) and not bool(tr.diverged)
    grad = jax.grad(lambda g: jq.evaluate(g, cfg, WINDS).ise.mean())(FLY2)
    assert all(np.isfinite(float(v)) and float(v) != 0.0 for v in (grad.alpha_v, grad.mu_v))
    from jaxquad._guidance import speed_and_heading_input

    jac = jax.jacfwd(lambda v: jnp.stack(speed_and_heading_input(v, 0.3, 0.05)))(jnp.zeros(2))
    assert np.all(np.isfinite(np.asarray(jac)))


@pytest.mark.slow
def test_float32_keeps_its_dtype_and_agrees():
    g32 = jq.Gains.paper(jnp.float32)
    c32 = jq.evaluate(g32, CFG1, WINDS)
    c64 = jq.evaluate(GAINS, CFG1, WINDS)
    assert c32.ise.dtype == jnp.float32 and c64.ise.dtype == jnp.float64
    np.testing.assert_allclose(c32.ise, c64.ise, rtol=2e-3)
    tr = jq.rollout(g32, CFG1)
    assert tr.position.dtype == jnp.float32


@pytest.mark.slow
def test_rigid_body_diverges_on_default_path_but_flies_gentle_turns():
    """Spec section 1: with roll at zero the rigid-body plant builds side-slip in turns."""
    cfg = jq.Config(plant="rigid-body", duration=20.0, dt=0.01)
    assert bool(jq.rollout(GAINS, cfg).diverged)
    gentle = cfg.replace(path_params={"radius": 10.0, "omega": 0.1})
    tr = jq.rollout(GAINS, gentle)
    assert not bool(tr.diverged) and float(tr.ise) < 1.0
    assert np.abs(np.asarray(tr.attitude[:, 0])).max() < 1e-6  # roll held at zero


@pytest.mark.slow
def test_chunked_evaluation_equals_one_pass_bitwise():
    """Flying a batch in chunks (lax.map over passes of ``chunk`` flights, the last one
    padded) gives bitwise the costs of one pass: for one gain set, a population, and one
    plant per flight."""
    winds = jq.wind_batch([1.0, 5.0], [0, 1, 2])  # 6 flights: chunks of 4 = 4 + 2 (padded)
    pop = jax.tree.map(lambda a: jnp.stack([a, 1.1 * a]), GAINS)
    plants = jq.scaled_physical(CFG1.physical(), jnp.linspace(0.9, 1.1, 6), 1.0)
    for gains, phys in ((GAINS, None), (pop, None), (GAINS, plants)):
        whole = jq.evaluate(gains, CFG1, winds, phys)
        parts = jq.evaluate(gains, CFG1, winds, phys, chunk=4)
        assert whole.ise.shape == parts.ise.shape
        for a, b in zip(whole, parts, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(ValueError, match="evaluate: chunk must be a positive integer"):
        jq.evaluate(GAINS, CFG1, winds, chunk=0)


def _batch_reductions_in_scans(jaxpr, n, in_scan=False):
    """reduce_sum equations inside scan bodies that sum over an axis of length n."""
    from jax.extend import core

    found = 0
    for eqn in jaxpr.eqns:
        if in_scan and eqn.primitive.name == "reduce_sum":
            shape = eqn.invars[0].aval.shape
            found += any(shape[a] == n for a in eqn.params["axes"])
        inner = in_scan or eqn.primitive.name == "scan"
        for v in eqn.params.values():
            for sub in v if isinstance(v, (list, tuple)) else [v]:
                if isinstance(sub, core.ClosedJaxpr):
                    found += _batch_reductions_in_scans(sub.jaxpr, n, inner)
                elif isinstance(sub, core.Jaxpr):
                    found += _batch_reductions_in_scans(sub, n, inner)
    return found


def test_gradient_sums_the_batch_once_after_the_scan():
    """The batch gradient equals the mean of the single-flight gradients (the unbatched
    rollout, an independent path), and its reverse pass sums the gains' cotangents over
    the batch only outside the scan: each flight carries its own copy of the gains
    (docs/model.md §10). With the gains shared across the vmap, every step reduced them
    over the batch."""
    cfg = jq.Config(law=1, duration=0.64, dt=0.01)  # one noise block
    winds = jq.wind_batch([1.0, 4.0, 7.0, 2.0, 5.0], [0], turbulence=0.2)  # 5 flights
    n = winds.speed.shape[0]
    grad = jax.grad(lambda g: jq.evaluate(g, cfg, winds).ise.mean())
    assert _batch_reductions_in_scans(jax.make_jaxpr(grad)(GAINS).jaxpr, n) == 0
    shared = jax.grad(lambda g: jax.vmap(lambda w: jq.rollout(g, cfg, w).ise)(winds).mean())
    assert _batch_reductions_in_scans(jax.make_jaxpr(shared)(GAINS).jaxpr, n) > 0  # can fail
    single = [
        jax.grad(lambda g, i=i: jq.rollout(g, cfg, jax.tree.map(lambda a: a[i], winds)).ise)(GAINS)
        for i in range(n)
    ]
    got = grad(GAINS)
    for name in GAINS._fields:
        want = np.mean([float(getattr(s, name)) for s in single])
        assert float(getattr(got, name)) == pytest.approx(want, rel=1e-10, abs=1e-14), name
