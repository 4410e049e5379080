"""The benchmark's extras: ``jax.grad`` of the batch-mean ISE (its cost as a multiple of the
forward pass and XLA's buffer sizes) and the seconds of one GA generation of a tuning job."""

from __future__ import annotations

import dataclasses
import functools
import math
import statistics
import time

import numpy as np

from benchmarks._flights import bench_winds, gains_for
from benchmarks._timing import timed


def memory(compiled):
    """XLA's buffer sizes of a compiled function (bytes), or None where the backend has none."""
    try:
        m = compiled.memory_analysis()
    except Exception:  # backend without it
        return None
    if m is None:
        return None
    keys = ("temp", "argument", "output", "alias", "generated_code")
    out = {k: int(getattr(m, f"{k}_size_in_bytes", 0) or 0) for k in keys}
    out["total"] = out["temp"] + out["argument"] + out["output"] - out["alias"]
    return out


def _device_peak():
    import jax

    try:
        stats = jax.devices()[0].memory_stats()
    except Exception:  # CPU devices have none
        return None
    return None if not stats else stats.get("peak_bytes_in_use")


def fmt_bytes(n) -> str:
    if n is None:
        return "n/a"
    for unit in ("B", "KB", "MB", "GB"):
        if abs(n) < 1024 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024.0
    return f"{n:.1f} GB"


def _gradient_row(bench, law, dtype, batch) -> dict:
    import jax

    import jaxquad as jq

    cfg = bench.configs.get(law) or jq.Config(law=law, duration=bench.s.duration, dt=bench.s.dt)
    gains, winds = gains_for(law, bench.s.law2_gains, np.dtype(dtype)), bench_winds(batch)

    def loss(g, w):
        return jq.evaluate(g, cfg, w).ise.mean()

    t0 = time.perf_counter()
    grad_c = jax.jit(jax.grad(loss)).lower(gains, winds).compile()
    compile_s = time.perf_counter() - t0
    fwd_c = jax.jit(loss).lower(gains, winds).compile()
    # AOT-compiled: no warm-up call needed, compile_s is the compile alone
    _, times, grad = timed(functools.partial(grad_c, gains, winds), bench.s.grad_repeats, False)
    fwd, fwd_how = bench.forward_median.get((law, dtype, batch)), "jaxquad.evaluate median"
    if fwd is None:
        _, ft, _ = timed(functools.partial(fwd_c, gains, winds), bench.s.grad_repeats)
        fwd, fwd_how = statistics.median(ft), "compiled mean-ISE forward, median"
    med, gvals = statistics.median(times), {k: float(v) for k, v in grad._asdict().items()}
    return {
        "law": law, "dtype": dtype, "batch": batch, "n_steps": bench.n_steps,
        "of": "jax.grad of the batch-mean ISE w.r.t. the six gains",
        "timing": "AOT lower().compile(), then the timed calls (no warm-up)",
        "compile_s": compile_s, "repeats": len(times), "median_s": med, "times_s": times,
        "forward_s": fwd, "forward_from": fwd_how, "multiple_of_forward": med / fwd,
        "memory_bytes": memory(grad_c), "forward_memory_bytes": memory(fwd_c),
        "memory_method": "compiled.memory_analysis(): temp + argument + output - alias",
        "grad_finite": all(math.isfinite(v) for v in gvals.values()), "grad": gvals,
        "device_peak_bytes_in_use": _device_peak(),
    }  # fmt: skip


def gradient(bench) -> None:
    """Time ``jax.grad`` at the settings' gradient laws, dtypes and batches."""
    s = bench.s
    for law in s.grad_laws:
        for dtype in s.grad_dtypes:
            for batch in s.grad_batches:
                row = _gradient_row(bench, law, dtype, batch)
                bench.rec.data["gradient"].append(row)
                total = row["memory_bytes"]["total"] if row["memory_bytes"] else None
                bench.rec.log(
                    f"grad     law {law} {dtype} B={batch:<6d} {row['median_s']:.3g} s = "
                    f"{row['multiple_of_forward']:.2f}x forward, compile "
                    f"{row['compile_s']:.1f} s, memory {fmt_bytes(total)}"
                )
                bench.rec.save()


def ga_generation(bench) -> None:
    """Time one GA generation (``jaxquad._ga.ga_step``: ask, the job's population objective,
    tell) of the settings' tuning job."""
    import jax
    import jax.numpy as jnp

    from jaxquad import tuning
    from jaxquad._ga import ga_init, ga_step

    s = bench.s
    job = tuning.load_job(s.ga_job)
    if s.horizon_override:
        job = dataclasses.replace(job, config=job.config.replace(duration=s.duration, dt=s.dt))
    dtype = jnp.float64 if job.x64 else jnp.float32
    lower = jnp.log(jnp.asarray(job.lower, dtype))
    upper = jnp.log(jnp.asarray(job.upper, dtype))
    _, population = tuning.make_objective(job)

    def fitness(genomes):  # one object: ga_step compiles it once
        return population(genomes)[0]

    state = [ga_init(jax.random.PRNGKey(job.seed), lower, upper, job.ga)]

    def one():
        state[0], fit = ga_step(state[0], fitness, lower, upper, job.ga)
        return fit

    # two warm-up calls: with several devices the state ga_step returns is replicated over
    # them, unlike ga_init's, so the second call compiles again
    first, _, _ = timed(one, 0)
    second, times, fit = timed(one, s.ga_repeats)
    rollouts = job.ga.pop_size * len(job.mean_speeds) * len(job.train_seeds) * len(job.laws)
    med = statistics.median(times)
    compile_s = max(first + second - 2 * med, 0.0)
    bench.rec.data["ga_generation"] = {
        "job": s.ga_job, "name": job.name, "dtype": np.dtype(dtype).name,
        "population": job.ga.pop_size, "n_winds": len(job.mean_speeds) * len(job.train_seeds),
        "laws": list(job.laws), "tuned": list(job.tune), "lower": list(job.lower),
        "upper": list(job.upper), "n_steps": job.config.n_steps,
        "duration": job.config.duration, "dt": job.config.dt,
        "rollouts_per_generation": rollouts, "of": "jaxquad._ga.ga_step (ask, objective, tell)",
        "repeats": len(times), "median_s": med, "times_s": times, "first_call_s": first,
        "second_call_s": second, "compile_s": compile_s,
        "steps_per_s": rollouts * job.config.n_steps / med,
        "last_best_fitness": float(np.nanmin(np.asarray(fit))),
    }  # fmt: skip
    bench.rec.log(
        f"GA generation of {s.ga_job} ({rollouts} rollouts, {np.dtype(dtype).name}): "
        f"{med:.3g} s (median of {len(times)}), compile {compile_s:.1f} s"
    )
    bench.rec.save()
