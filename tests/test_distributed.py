"""JAX's distributed runtime: two processes on localhost (one CPU device each, JAX's CPU
collectives) run a sharded ``evaluate`` and one GA generation across both, and agree with
this single process."""

import json
import pathlib
import socket
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad._ga import GAParams, ga_init, ga_step

pytestmark = pytest.mark.slow

SCRIPT = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
jax.distributed.initialize(sys.argv[1], num_processes=2, process_id=int(sys.argv[2]))
from jax.experimental import multihost_utils
import tests.test_distributed as t
ise, fitness, best = t.compute()
gather = lambda a: multihost_utils.process_allgather(a, tiled=True).tolist()
print(json.dumps({"devices": jax.device_count(), "local": jax.local_device_count(),
                  "ise": gather(ise), "fitness": gather(fitness), "best": gather(best)}))
"""

ROOT = pathlib.Path(__file__).resolve().parents[1]
CFG = jq.Config(duration=1.0, dt=0.01)
PARAMS = GAParams(pop_size=4, n_elite=1)


def compute():
    """A sharded evaluate of 6 flights and one GA generation whose fitness is the mean ISE
    over the same 6 flights; the same code runs in one process and in two."""
    winds = jq.wind_batch([1.0, 5.0], [0, 1, 2])
    ise = jq.evaluate(jq.Gains.paper(), CFG, winds).ise

    def fitness(pop):
        return jq.evaluate(jq.Gains(*jnp.exp(pop).T), CFG, winds).ise.mean(axis=1)

    lower = jnp.log(jnp.full(6, 0.5))
    upper = jnp.log(jnp.full(6, 40.0))
    state = ga_init(jax.random.PRNGKey(0), lower, upper, PARAMS)
    state, f = ga_step(state, fitness, lower, upper, PARAMS)
    return ise, f, state.best_x


def _free_port():
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def test_two_processes_match_one():
    address = f"localhost:{_free_port()}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", SCRIPT, address, str(i)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )  # fmt: skip
        for i in (0, 1)
    ]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
        outs.append(json.loads(out.strip().splitlines()[-1]))
    ise, fitness, best = (np.asarray(a) for a in compute())
    for r in outs:
        assert r["devices"] == 2 and r["local"] == 1  # one global mesh over both processes
        np.testing.assert_allclose(r["ise"], ise, rtol=1e-12)
        np.testing.assert_allclose(r["fitness"], fitness, rtol=1e-12)
        np.testing.assert_allclose(r["best"], best, rtol=1e-12)
    assert outs[0] == outs[1]
