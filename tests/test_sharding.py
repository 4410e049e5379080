"""Sharding the batch across two (forced) CPU devices gives the single-device results."""

import json
import os
import subprocess
import sys

import pytest

SCRIPT = r"""
import json, jax, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
import jaxquad as jq
from jaxquad._evaluate import batch_mesh
cfg = jq.Config(duration=1.0, dt=0.01)
winds = jq.wind_batch([1.0, 5.0], [0, 1, 2], turbulence=0.2)   # 6 flights
odd = jq.wind_batch([5.0], [0, 1, 2])                            # 3 flights: padded
gains = jq.Gains.paper()
c = jq.evaluate(gains, cfg, winds)
shards = [s.data.shape for s in jq._evaluate.lower(gains, cfg, winds).compile()(
    *jq._evaluate._call(gains, cfg, winds, None, None, 1024)[0]).ise.addressable_shards]
plants = jq.scaled_physical(cfg.physical(), jnp.linspace(0.8, 1.2, 3), jnp.linspace(0.6, 1.6, 3))
grad = jax.grad(lambda g: jq.evaluate(g, cfg, winds).ise.mean())(gains)
print(json.dumps({"devices": jax.device_count(), "sharded": batch_mesh() is not None,
                  "ise": c.ise.tolist(), "odd": jq.evaluate(gains, cfg, odd).ise.tolist(),
                  "shards": [list(s) for s in shards],
                  "grad": [float(v) for v in grad],
                  "plants": jq.evaluate(gains, cfg, odd, plants).ise.tolist(),
                  "pop": jq.evaluate(jax.tree.map(lambda a: jnp.stack([a, 1.2 * a]), gains),
                                     cfg, winds).ise.tolist()}))
"""


def _start(n_devices):
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n_devices}")
    return subprocess.Popen(
        [sys.executable, "-c", SCRIPT], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip


def _result(proc):
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-2000:]
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.slow
def test_two_devices_match_one():
    procs = _start(1), _start(2)  # the two processes run side by side
    one, two = (_result(p) for p in procs)
    assert one["devices"] == 1 and not one["sharded"]
    assert two["devices"] == 2 and two["sharded"]
    assert two["shards"] == [[3], [3]]  # the 6-flight batch really is split 3 + 3
    assert two["ise"] == pytest.approx(one["ise"], rel=1e-6)
    assert two["odd"] == pytest.approx(one["odd"], rel=1e-6)
    assert one["odd"] == pytest.approx(one["ise"][3:], rel=1e-12)  # same winds, same costs
    assert two["grad"] == pytest.approx(one["grad"], rel=1e-6)  # gradients through shard_map
    assert two["pop"][1] == pytest.approx(one["pop"][1], rel=1e-6)  # a batch of gain sets
    assert two["plants"] == pytest.approx(one["plants"], rel=1e-6)  # one plant per flight
    assert len(set(one["plants"])) == 3
