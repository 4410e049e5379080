"""One worker of ``python -m benchmarks.jax_peers``: jaxquad and the JAX peers timed in turn
in this process, on the devices its ``XLA_FLAGS`` made (the parent sets them before JAX
starts). Prints one JSON object on stdout.

Groups: ``float32`` flies jaxquad on the default Config and on ``Config.flight()``, the
diffrax peer (RK4 on jaxquad's field, the default Config) and the crazyflow peer;
``float64`` flies jaxquad on the default Config, the diffrax peer with RK4 and with
adaptive Tsit5. A peer that is not installed is skipped with a one-line note.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import statistics
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLIGHT_GAINS = os.path.join(ROOT, "results", "tuning", "flight", "best_gains.json")


@dataclasses.dataclass
class Impl:
    """One timed implementation: a no-argument call, what it flies, and how it compares."""

    name: str
    call: object
    batch: int
    n_steps: int
    dt: float
    what: str
    pair: str  # the jaxquad row its ratio is taken against ("" for jaxquad itself)
    compiled: object = None  # a thunk returning a compiled object, for the HLO count
    unknown_trip: tuple | None = None  # trips of loops XLA counts none for (benchmarks._hlo)
    info: dict = dataclasses.field(default_factory=dict)


def _log(msg: str) -> None:
    print(f"jax_peers[{os.getpid()}]: {msg}", file=sys.stderr, flush=True)


def _jaxquad(name, cfg, gains, winds, what) -> Impl:
    import jax

    import jaxquad as jq

    def call():
        return jq.evaluate(gains, cfg, winds).ise

    def compiled():
        return jax.jit(lambda g, w: jq.evaluate(g, cfg, w).ise).lower(gains, winds).compile()

    return Impl(name, call, winds.speed.shape[0], cfg.n_steps, cfg.dt, what, "", compiled)


def _flight_gains(dtype):
    import jaxquad as jq
    from jaxquad._io import read_gains

    if os.path.exists(FLIGHT_GAINS):
        return read_gains(FLIGHT_GAINS, dtype), os.path.relpath(FLIGHT_GAINS, ROOT)
    return jq.Gains.paper(dtype), "paper (no results/tuning/flight/best_gains.json)"


def _diffrax(cfg, gains, winds, solver, rtol, atol):
    from benchmarks.peers import diffrax_loop

    fn = diffrax_loop.make_evaluate(cfg, solver, rtol, atol)
    name = "diffrax-" + solver
    what = ("RK4 (classical tableau on diffrax's AbstractERK), ConstantStepSize dt"
            if solver == "rk4" else f"Tsit5, PIDController rtol {rtol:g} atol {atol:g}, "
            "jump_ts at the wind grid")  # fmt: skip
    return Impl(name, functools.partial(fn, gains, winds), winds.speed.shape[0], cfg.n_steps,
                cfg.dt, f"diffrax {what} on jaxquad's field, default Config", "jaxquad",
                lambda: fn.lower(gains, winds).compile())  # fmt: skip


def _crazyflow(batch, duration, freq, devices):
    import jax

    from benchmarks.peers import crazyflow_loop

    n = round(duration * freq)
    _, data0, run = crazyflow_loop.make_flight(batch, n, freq=freq, devices=devices)
    impl = Impl("crazyflow", functools.partial(run, data0), batch, n, 1.0 / freq,
                f"crazyflow Sim: Mellinger state cascade at {freq} Hz, first_principles, RK4, "
                "helix setpoint and gusty wind-force stages", "jaxquad-flight",
                lambda: jax.jit(run).lower(data0).compile())  # fmt: skip
    impl.info["reference_at_T"] = crazyflow_loop.reference_position(n / freq).tolist()
    return impl


def _optional(name, build, skipped):
    try:
        return build()
    except ImportError as e:
        note = f"{name} not installed ({e}); pip install -e '.[peers]' to run it"
        skipped.append({"what": name, "why": note})
        _log("skip " + note)
        return None


def build(args, skipped) -> list[Impl]:
    """The group's implementations, jaxquad first."""
    import jax.numpy as jnp

    import jaxquad as jq
    from benchmarks._flights import bench_winds

    dtype = jnp.dtype(args.group)
    winds = bench_winds(args.batch)
    cfg = jq.Config(law=1, duration=args.duration)
    paper = jq.Gains.paper(dtype)
    impls = [_jaxquad("jaxquad", cfg, paper, winds, "jaxquad.evaluate, default Config(), law 1")]
    if args.group == "float32":
        fcfg = jq.Config.flight(law=1, duration=args.duration)
        fg, src = _flight_gains(dtype)
        impls.append(_jaxquad("jaxquad-flight", fcfg, fg, winds,
                              f"jaxquad.evaluate, Config.flight(law=1), gains {src}"))  # fmt: skip
    if "diffrax" in args.peers:
        solvers = ("rk4",) if args.group == "float32" else ("rk4", "tsit5")
        for solver in solvers:
            impls.append(_optional("diffrax", lambda s=solver: _diffrax(
                cfg, paper, winds, s, args.rtol, args.atol), skipped))  # fmt: skip
    if "crazyflow" in args.peers and args.group == "float32":
        fly = (args.batch, args.duration, args.crazyflow_freq, args.device_counts[0])
        impls.append(_optional("crazyflow", lambda: _crazyflow(*fly), skipped))
    return [i for i in impls if i is not None]


def _block(x):
    import jax

    return jax.block_until_ready(x)


def _ise_agreement(ise, ref) -> dict:
    """|ISE / jaxquad's ISE - 1|: median, max, flights above 1e-4, max per mean wind."""
    from benchmarks._flights import SPEEDS

    rel = np.abs(ise / ref - 1)
    speed = np.resize(np.asarray(SPEEDS), rel.size)
    return {"ise_rel_vs_jaxquad_median": float(np.median(rel)),
            "ise_rel_vs_jaxquad_max": float(rel.max()),
            "flights_above_1e-4": int(np.sum(rel > 1e-4)),
            "max_by_mean_wind": {f"{w:g}": float(rel[speed == w].max())
                                 for w in sorted(set(SPEEDS)) if np.any(speed == w)}}  # fmt: skip


def _checks(impls, outs) -> dict:
    """The diffrax ISE against jaxquad's (same field, same winds, same dtype) and the
    crazyflow drones' distance to p_ref(T)."""
    out = {}
    ref = np.asarray(outs["jaxquad"], dtype=np.float64)
    for impl in impls:
        o = outs[impl.name]
        if impl.name.startswith("diffrax"):
            out[impl.name] = _ise_agreement(np.asarray(o[0], dtype=np.float64), ref)
            out[impl.name]["solver_steps_max"] = int(np.max(o[1]))
        if impl.name == "crazyflow":
            p = np.asarray(o.states.pos[:, 0], dtype=np.float64)
            err = np.linalg.norm(p - np.asarray(impl.info["reference_at_T"]), axis=-1)
            out[impl.name] = {"final_distance_to_reference_m": {
                "median": float(np.median(err)), "max": float(err.max())}}  # fmt: skip
    return out


def run(args) -> dict:
    """Compile every implementation, check them, time them in turn for ``args.rounds``
    rounds, and count their kernels per step."""
    import jax

    from benchmarks._hlo import kernels_per_step

    skipped: list = []
    impls = build(args, skipped)
    rows, outs = {}, {}
    for impl in impls:
        t0 = time.perf_counter()
        outs[impl.name] = _block(impl.call())
        rows[impl.name] = {"first_call_s": time.perf_counter() - t0, "times_s": []}
        _log(f"{impl.name}: first call {rows[impl.name]['first_call_s']:.1f} s")
    checks = _checks(impls, outs)
    for impl in impls:  # diffrax's step and stage loops have no trip count XLA knows
        if impl.name.startswith("diffrax"):
            stages = 4 if impl.name == "diffrax-rk4" else 6  # Tsit5: 7 stages, FSAL
            impl.unknown_trip = (checks[impl.name]["solver_steps_max"], stages)
    load0 = os.getloadavg()[0]
    for r in range(args.rounds):
        for impl in impls:
            t0 = time.perf_counter()
            _block(impl.call())
            rows[impl.name]["times_s"].append(time.perf_counter() - t0)
        _log(f"round {r + 1}/{args.rounds}: " + ", ".join(
            f"{i.name} {rows[i.name]['times_s'][-1]:.2f} s" for i in impls))  # fmt: skip
    for impl in impls:
        row = rows[impl.name]
        med = statistics.median(row["times_s"])
        row.update(impl=impl.name, what=impl.what, batch=impl.batch, n_steps=impl.n_steps,
                   dt=impl.dt, median_s=med, steps_per_s=impl.batch * impl.n_steps / med,
                   flight_s_per_s=impl.batch * impl.n_steps * impl.dt / med,
                   pair=impl.pair, **impl.info)  # fmt: skip
        if args.hlo and impl.compiled is not None:
            row["hlo"] = kernels_per_step(impl.compiled(), impl.n_steps, impl.unknown_trip)
    return {"devices": jax.device_count(), "group": args.group, "rows": list(rows.values()),
            "ratios": ratios(rows), "checks": checks, "skipped": skipped,
            "load_average_before": round(load0, 2),
            "load_average_after": round(os.getloadavg()[0], 2)}  # fmt: skip


def ratios(rows) -> list[dict]:
    """jaxquad / peer in flight seconds per wall second, per round and their median, against
    the jaxquad row each peer pairs with (and against the default-Config jaxquad row)."""
    out = []
    for name, row in rows.items():
        for base in dict.fromkeys((row.get("pair"), "jaxquad")):
            if not base or base not in rows or base == name or name.startswith("jaxquad"):
                continue
            j = rows[base]
            per = [(j["batch"] * j["n_steps"] * j["dt"] / tj) / (
                row["batch"] * row["n_steps"] * row["dt"] / tp)
                for tj, tp in zip(j["times_s"], row["times_s"], strict=True)]  # fmt: skip
            out.append({"jaxquad": base, "peer": name, "ratio_per_round": per,
                        "ratio_median": statistics.median(per)})  # fmt: skip
    return out


def main(args) -> int:
    """Run and print the result as one JSON line."""
    if args.group == "float64":
        import jax

        jax.config.update("jax_enable_x64", True)
    print(json.dumps(run(args)))
    return 0
