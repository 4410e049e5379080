"""What the subcommands share: the benchmark's flights and gains, the three jaxquad loops,
round-robin timing, the machine's description and the json record.

Flight i of a batch has mean wind SPEEDS[i % 4] along +Y, turbulence I_h = 0.2 (I_v = 0.1)
and gust seed i, so flight i is the same flight at every batch size. Law 2 flies with
mu_v = 3 (the paper's mu_v = 0.5 diverges on the default helix, docs/model.md §5).
"""

from __future__ import annotations

import datetime
import functools
import json
import math
import os
import platform
import statistics
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SPEEDS, DIRECTION, TURBULENCE = (5.0, 1.0, 10.0, 0.0), math.pi / 2, 0.2
PAPER_GAINS = (5.0, 5.0, 0.5, 30.0, 7.0, 3.0)  # jaxquad.Gains field order
LAW2_GAINS = (5.0, 5.0, 3.0, 30.0, 7.0, 3.0)  # mu_v = 3: law 2 flies the 30 s helix
FLIGHT_GAINS = os.path.join(ROOT, "results", "tuning", "flight", "best_gains.json")
LOOPS = ("default", "flight-nonholonomic", "flight-rigid-body")


def log(msg: str) -> None:
    print(f"benchmarks: {msg}", file=sys.stderr, flush=True)


def gains_for(law: int, dtype):
    """The paper's gains (law 1) or law 2's flying set, as a ``jaxquad.Gains`` of dtype."""
    import jaxquad as jq

    return jq.Gains.from_values(LAW2_GAINS if law == 2 else PAPER_GAINS, dtype=np.dtype(dtype))


def flight_gains(dtype):
    """(gains, source): the flight job's tuned gains where results/ has them, else
    :func:`gains_for` law 2."""
    import jaxquad as jq

    if os.path.exists(FLIGHT_GAINS):
        with open(FLIGHT_GAINS) as fh:
            values = json.load(fh)
        return jq.Gains.from_dict(values, dtype=np.dtype(dtype)), "results/tuning/flight"
    return gains_for(2, dtype), "law-2 flying gains"


def loop_config(name: str, duration: float = 30.0):
    """One of :data:`LOOPS`: ``Config(law=1)``, ``Config.flight(plant="nonholonomic",
    law=2)`` or ``Config.flight(law=2)``."""
    import jaxquad as jq

    if name == "default":
        return jq.Config(law=1, duration=duration)
    plant = {"flight-nonholonomic": "nonholonomic", "flight-rigid-body": "rigid-body"}[name]
    return jq.Config.flight(plant=plant, law=2, duration=duration)


def bench_winds(batch: int):
    """``batch`` winds: flight i has mean speed SPEEDS[i % 4], gust seed i."""
    import jax
    import jax.numpy as jnp

    import jaxquad as jq

    speeds = jnp.asarray(np.resize(np.asarray(SPEEDS), batch), dtype=float)
    full = jnp.full((batch,), 1.0, dtype=float)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(batch))
    return jq.Wind(speeds, DIRECTION * full, TURBULENCE * full, TURBULENCE / 2 * full, keys)


def wind_grids(winds, config) -> np.ndarray:
    """(B, N + 1, 3) float64 grid of the gusts jaxquad flies (``jaxquad.wind_grid``), the
    wind the peers are given. Needs x64."""
    return np.asarray(_wind_grid_fn(config)(winds), dtype=np.float64)


@functools.cache
def _wind_grid_fn(config):
    import jax
    import jax.numpy as jnp

    import jaxquad as jq

    return jax.jit(jax.vmap(lambda w: jq.wind_grid(w, config, jnp.float64)))


def best_of(fn, k: int) -> float:
    """The fastest of ``k`` timed calls of ``fn`` [s], each waiting for JAX's results."""
    import jax

    best = math.inf
    for _ in range(k):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best


def round_robin(calls: dict, rounds: int, k: int, label=str) -> tuple[dict, dict, dict]:
    """Every call once untimed (compile, threads), then ``rounds`` rounds that time each
    call in turn (best of ``k``). Returns ({name: first-call seconds}, {name: [seconds per
    round]}, {name: the first call's output})."""
    import jax

    first, outs = {}, {}
    for name, fn in calls.items():
        t0 = time.perf_counter()
        outs[name] = jax.block_until_ready(fn())
        first[name] = time.perf_counter() - t0
        log(f"{label(name)}: first call {first[name]:.1f} s")
    times = {name: [] for name in calls}
    for r in range(rounds):
        for name, fn in calls.items():
            times[name].append(best_of(fn, k))
        log(f"round {r + 1}/{rounds} done (load {load()})")
    return first, times, outs


def ratio(a: list, b: list) -> tuple[float, list]:
    """(median, per round) of a[i] / b[i]."""
    per = [x / y for x, y in zip(a, b, strict=True)]
    return statistics.median(per), per


def fmt_rounds(values) -> str:
    return ", ".join(f"{v:.3f}" for v in values)


def load() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine() -> dict:
    """Cores, CPU model, JAX devices, versions, XLA_FLAGS and load of this machine."""
    import jax

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    out = {"cores": cores, "cpu": _cpu_model(), "platform": platform.platform(),
           "python": platform.python_version(), "jax": jax.__version__,
           "backend": jax.default_backend(), "devices": [d.device_kind for d in jax.devices()],
           "XLA_FLAGS": os.environ.get("XLA_FLAGS"), "load_average": load()}  # fmt: skip
    if "numba" in sys.modules:
        numba = sys.modules["numba"]
        out.update(numba=numba.__version__, numba_threads=numba.get_num_threads())
    out["summary"] = (f"{cores}-core {out['cpu']}, {len(out['devices'])} JAX {out['backend']} "
                      f"device(s), jax {jax.__version__}")  # fmt: skip
    return out


def write_json(path: str, command: list, data: dict) -> None:
    """``data`` with the command, the time and the machine, written atomically to ``path``."""
    record = {"command": ["python -m benchmarks", *command],
              "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
              "machine": machine(), **data}  # fmt: skip
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as fh:
        json.dump(record, fh, indent=1, default=float)
    os.replace(tmp, path)


def flight_job(duration: float):
    """(job, single, population, genomes): the flight tuning job (``jaxquad.tuning``) at
    flight length ``duration``, its jitted objective J(genome) and population version, and
    a (P, D) population of the job's dtype inside its log-bounds (every genome the
    log-bound nearest 0, i.e. gains nearest 1)."""
    import dataclasses

    import jax.numpy as jnp

    from jaxquad import tuning

    job = tuning.find_job("flight")
    job = dataclasses.replace(job, config=job.config.replace(duration=duration))
    single, population = tuning.make_objective(job)
    genomes = np.clip(
        np.zeros((job.ga.pop_size, len(job.tune))), np.log(job.lower), np.log(job.upper)
    )
    return job, single, population, jnp.asarray(genomes, job.dtype)
