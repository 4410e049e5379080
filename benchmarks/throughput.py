"""``python -m benchmarks throughput``: jaxquad ``evaluate`` against its peers, alternated in
one process.

Timed on ``--batch`` of the benchmark's flights (:mod:`benchmarks._util`), in each of
``--dtypes`` (default float32 and float64): jaxquad's ``--loops`` (default all three: the
paper's ``Config(law=1)``, "default"; the flight preset on the nonholonomic plant,
``Config.flight(plant="nonholonomic", law=2)``; the flight preset on the rigid body,
``Config.flight(law=2)``; the presets fly the flight job's tuned gains where results/ has
them), the fast numba peer (the default loop, same flights and dtype, on the wind grid
jaxquad flies), the NumPy peer (float64, the first ``--numpy-batch`` flights) and SciPy's
``solve_ivp`` (RK45, rtol 1e-6, flight 0). Every call runs once untimed (compile, threads),
then ``--rounds`` rounds time every implementation in turn, each the best of ``--best-of``
calls: a rate is the median over rounds, a ratio the median of the per-round ratios, so a
change in the machine's load between rounds cancels. jaxquad flies on ``--devices`` CPU
devices (default: one per core, as the jaxquad command does) and the numba peer on as many
threads. The peers' ISE is checked against jaxquad's float64 default loop on the same
flights (from the untimed calls).

``--grad``: ``jax.grad`` of the batch-mean ISE of the default loop (each dtype) and
``jax.value_and_grad`` of the flight tuning job's objective (with the rigid-body loop:
both laws, its two training paths, its 45 ms delay, randomised plants, ``--duration``
flights), each against its forward pass, alternated the same way, with XLA's memory
analysis of the compiled gradient. Writes what it prints, with the machine, to ``--out``.
"""

from __future__ import annotations

import functools

import numpy as np

from benchmarks import _util as u


def _calls(args) -> tuple[dict, dict]:
    """({(implementation, dtype): no-argument call}, {same key: (batch, steps)})."""
    import jax

    import jaxquad as jq
    from benchmarks.peers import numba_loop, numpy_loop

    winds, calls, size = u.bench_winds(args.batch), {}, {}
    default = u.loop_config("default", args.duration)
    grid = u.wind_grids(winds, default) if args.peers else None
    if "numba" in args.peers:  # as many threads as jaxquad has devices (cores)
        numba = numba_loop.numba
        numba.set_num_threads(min(jax.device_count(), numba.config.NUMBA_NUM_THREADS))
    fly = {"law": 1, "dt": default.dt, "duration": default.duration}
    for dtype in args.dtypes:
        for loop in args.loops:
            cfg = u.loop_config(loop, args.duration)
            gains = u.gains_for(1, dtype) if loop == "default" else u.flight_gains(dtype)[0]
            calls[(f"jaxquad {loop}", dtype)] = functools.partial(jq.evaluate, gains, cfg, winds)
            size[(f"jaxquad {loop}", dtype)] = (args.batch, cfg.n_steps)
        if "numba" in args.peers:
            wind = numba_loop.time_major(grid, dtype)
            calls[("numba", dtype)] = functools.partial(
                numba_loop.evaluate, u.PAPER_GAINS, wind, **fly
            )
            size[("numba", dtype)] = (args.batch, default.n_steps)
    nb = min(args.batch, args.numpy_batch)
    if "numpy" in args.peers:
        calls[("numpy", "float64")] = functools.partial(
            numpy_loop.evaluate, u.PAPER_GAINS, grid[:nb], **fly
        )
        size[("numpy", "float64")] = (nb, default.n_steps)
    if "scipy" in args.peers:
        calls[("scipy", "float64")] = functools.partial(
            numpy_loop.solve_ivp_ise, u.PAPER_GAINS, grid[0], **fly
        )
        size[("scipy", "float64")] = (1, default.n_steps)
    return calls, size


def _agreement(args, outs) -> dict:
    """Each peer's largest relative ISE difference from jaxquad's float64 default loop."""
    import jaxquad as jq

    ref = outs.get(("jaxquad default", "float64"))
    if ref is None and args.peers:  # not timed: fly it for the check
        winds, cfg = u.bench_winds(args.batch), u.loop_config("default", args.duration)
        ref = jq.evaluate(u.gains_for(1, "float64"), cfg, winds)
    out = {}
    for (impl, dtype), o in outs.items():
        if impl in ("numba", "numpy", "scipy"):
            got = np.atleast_1d(np.asarray(o if impl == "scipy" else o["ise"], np.float64))
            want = np.asarray(ref.ise, np.float64)[: got.size]
            out[f"{impl} {dtype}" + (" (RK45 vs RK4)" if impl == "scipy" else "")] = float(
                np.max(np.abs(got - want) / np.abs(want))
            )
    return out


def _grad_calls(args) -> tuple[dict, dict]:
    """The ``--grad`` programs, compiled: ({name: call}, {name: XLA memory analysis})."""
    import jax

    import jaxquad as jq

    calls, mem = {}, {}

    def compile_(name, fn, x):
        c = jax.jit(fn).lower(x).compile()
        calls[name], mem[name] = functools.partial(c, x), c.memory_analysis()

    if "default" in args.loops:
        winds, cfg = u.bench_winds(args.batch), u.loop_config("default", args.duration)
        for dtype in args.dtypes:  # the forward pass: the evaluate the table timed
            g = u.gains_for(1, dtype)
            calls[f"default {dtype} forward"] = functools.partial(jq.evaluate, g, cfg, winds)
            compile_(
                f"default {dtype} grad",
                jax.grad(lambda g: jq.evaluate(g, cfg, winds).ise.mean()),
                g,
            )
    if "flight-rigid-body" in args.loops:
        job, single, _, genomes = u.flight_job(args.duration)
        with job.precision():
            compile_("flight job forward", single, genomes[0])
            compile_("flight job grad", jax.value_and_grad(single), genomes[0])
    return calls, mem


def _grad(args) -> list[dict]:
    calls, mem = _grad_calls(args)
    _, times, _ = u.round_robin(calls, args.rounds, args.best_of)
    rows = []
    for name in (k for k in calls if k.endswith(" grad")):
        fwd = name.replace(" grad", " forward")
        med, per = u.ratio(times[name], times[fwd])
        m, (g, f) = mem[name], (float(np.median(times[k])) for k in (name, fwd))
        io = m.argument_size_in_bytes + m.output_size_in_bytes
        rows.append(dict(what=name, grad_over_forward=med, per_round=per, grad_s=g, forward_s=f,
                         xla_temp_bytes=m.temp_size_in_bytes, xla_in_out_bytes=io))  # fmt: skip
    return rows


def _diverged(out) -> int:
    if isinstance(out, float):  # scipy's ISE: the penalty where it diverged
        return int(out >= 1e4)
    return int(np.sum(out["diverged"] if isinstance(out, dict) else out.diverged))


def measure(args) -> dict:
    """The timed runs: {"rows", "agreement", "ratios", "grad"}."""
    calls, size = _calls(args)
    first, times, outs = u.round_robin(calls, args.rounds, args.best_of, " ".join)
    rows, rate = [], {}
    for key, t in times.items():
        batch, n = size[key]
        rate[key] = [batch * n / s / 1e6 for s in t]
        rows.append({"impl": key[0], "dtype": key[1], "batch": batch, "n_steps": n,
                     "msteps_per_s": float(np.median(rate[key])), "per_round": rate[key],
                     "first_call_s": first[key], "diverged": _diverged(outs[key])})  # fmt: skip
    pairs = [("jaxquad flight-rigid-body", "jaxquad flight-nonholonomic", d) for d in args.dtypes]
    pairs += [("jaxquad default", "numba", d) for d in args.dtypes]
    pairs += [("jaxquad default", p, "float64") for p in ("numpy", "scipy")]
    ratios = []
    for a, b, d in pairs:
        if (a, d) in rate and (b, d) in rate:
            med, per = u.ratio(rate[(a, d)], rate[(b, d)])
            ratios.append({"of": f"{a} / {b}", "dtype": d, "median": med, "per_round": per})
    return {"rows": rows, "agreement": _agreement(args, outs), "ratios": ratios,
            "grad": _grad(args) if args.grad else []}  # fmt: skip


def report(data: dict, args) -> str:
    import jax

    m = u.machine()
    threads = f", numba {m['numba_threads']} threads" if "numba" in args.peers else ""
    lines = [
        f"throughput on {m['cpu']}: {jax.device_count()} JAX device(s){threads}; batch "
        f"{args.batch}, {args.duration:g} s flights, {args.rounds} rounds (best of "
        f"{args.best_of}); the flight presets fly {u.flight_gains('float32')[1]} gains"
    ]
    if data["agreement"]:
        lines.append(
            "peer ISE vs jaxquad float64 default loop (max relative difference): "
            + ", ".join(f"{k} {v:.1e}" for k, v in data["agreement"].items())
        )
    lines.append(f"{'implementation':30s} {'dtype':8s} {'batch':>6s} {'M steps/s':>10s}  "
                 f"{'rounds':24s} {'first s':>7s} {'diverged':>8s}")  # fmt: skip
    for r in data["rows"]:
        lines.append(f"{r['impl']:30s} {r['dtype']:8s} {r['batch']:6d} {r['msteps_per_s']:10.3f}  "
                     f"{u.fmt_rounds(r['per_round']):24s} {r['first_call_s']:7.1f} "
                     f"{r['diverged']:8d}")  # fmt: skip
    for q in data["ratios"]:
        lines.append(
            f"{q['of']} {q['dtype']}: {q['median']:.3f}x (rounds {u.fmt_rounds(q['per_round'])})"
        )
    for g in data["grad"]:
        lines.append(f"{g['what']}: {g['grad_over_forward']:.2f}x its forward (rounds "
                     f"{u.fmt_rounds(g['per_round'])}; {g['grad_s']:.3g} s vs {g['forward_s']:.3g} "
                     f"s); XLA temp {g['xla_temp_bytes'] / 1e6:.1f} MB, arguments+outputs "
                     f"{g['xla_in_out_bytes'] / 1e6:.1f} MB")  # fmt: skip
    return "\n".join(lines)


def run(args, argv) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)  # for float64; float32 gains stay float32
    data = measure(args)
    print(report(data, args))
    keys = ("batch", "devices", "dtypes", "loops", "peers", "numpy_batch", "rounds", "best_of",
            "duration", "grad")  # fmt: skip
    u.write_json(args.out, argv, {"settings": {k: getattr(args, k) for k in keys}, **data})
    print(f"wrote {args.out}")
    return 0
