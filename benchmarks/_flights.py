"""The benchmark's flights: its gain sets, its gusty winds, and the wind grids the peers fly.

Flight i of a batch has mean wind SPEEDS[i % 4] along +Y (so batch 1 already has gusts),
turbulence I_h = 0.2 (I_v = 0.1) and gust seed i. Law 2 flies with mu_v = 3 by default:
with the paper's mu_v = 0.5 it diverges on the default path (docs/model.md §5), which would
make its agreement check vacuous (every ISE the penalty) and its timings unfair (the naive
numba peer stops stepping a diverged flight).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from benchmarks.peers import GAIN_ORDER

PAPER_GAINS = (5.0, 5.0, 0.5, 30.0, 7.0, 3.0)  # jaxquad.Gains field order (= GAIN_ORDER)
LAW2_FLYING_GAINS = (5.0, 5.0, 3.0, 30.0, 7.0, 3.0)  # mu_v = 3: law 2 flies the 30 s
SPEEDS = (5.0, 1.0, 10.0, 0.0)
DIRECTION = math.pi / 2
TURBULENCE = 0.2


def gains_for(law: int, law2_gains: str = "flying", dtype=None):
    """The benchmark's gain set for ``law`` as a ``jaxquad.Gains`` of ``dtype``."""
    import jaxquad as jq

    values = LAW2_FLYING_GAINS if (law == 2 and law2_gains == "flying") else PAPER_GAINS
    return jq.Gains.from_values(values, dtype=dtype)


def peer_gains(gains) -> tuple[float, ...]:
    """A ``jaxquad.Gains`` as the six floats the peers take (``GAIN_ORDER``)."""
    return tuple(float(getattr(gains, name)) for name in GAIN_ORDER)


def bench_winds(batch: int):
    """``batch`` wind realisations: flight i has mean speed SPEEDS[i % 4], gust seed i."""
    import jax
    import jax.numpy as jnp

    import jaxquad as jq

    speeds = np.resize(np.asarray(SPEEDS), batch)
    full = functools.partial(jnp.full, (batch,), dtype=float)
    return jq.Wind(
        jnp.asarray(speeds, dtype=float),
        full(DIRECTION),
        full(TURBULENCE),
        full(TURBULENCE / 2),
        jax.vmap(jax.random.PRNGKey)(jnp.arange(batch)),
    )


def wind_grids(winds, config) -> np.ndarray:
    """(B, N + 1, 3) float64 grid of the gusts the core flies (``jaxquad.wind_grid``), for
    the peers. Needs float64 JAX (x64 on)."""
    import jax.numpy as jnp

    if jnp.asarray(1.0).dtype != jnp.float64:
        raise ValueError("wind_grids: needs float64 JAX (jax_enable_x64)")
    return np.asarray(_wind_grid_fn(config)(winds), dtype=np.float64)


@functools.cache
def _wind_grid_fn(config):
    import jax
    import jax.numpy as jnp

    import jaxquad as jq

    return jax.jit(jax.vmap(lambda w: jq.wind_grid(w, config, jnp.float64)))


def flight_call(impl: str, config, dtype: str, batch: int, law2_gains: str = "flying"):
    """A no-argument call that flies the benchmark's ``batch`` winds with ``impl``
    ("jaxquad": ``jaxquad.evaluate`` in ``dtype``; "numba": the fast peer in ``dtype`` on
    its time-major grid; "numpy": the NumPy peer, float64), for the timed sections."""
    from benchmarks import peers

    law, winds = config.law, bench_winds(batch)
    if impl == "jaxquad":
        import jaxquad as jq

        return functools.partial(
            jq.evaluate, gains_for(law, law2_gains, np.dtype(dtype)), config, winds
        )
    grid = wind_grids(winds, config)
    fn = {"numba": peers.numba_evaluate, "numpy": peers.numpy_evaluate}[impl]
    if impl == "numba":
        grid = peers.time_major(grid, dtype)
    g = peer_gains(gains_for(law, law2_gains, np.float64))
    return functools.partial(fn, g, grid, law=law, dt=config.dt, duration=config.duration)
