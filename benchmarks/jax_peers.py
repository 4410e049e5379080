"""``python -m benchmarks jax-peers``: jaxquad against the JAX tools a user might pick
instead, timed in turn in this process. The peers are optional (pyproject's ``peers``
extra, kept out of the main venv: ``python3 -m venv .venv-peers && .venv-peers/bin/pip
install -e '.[test,bench,peers]'``, then ``.venv-peers/bin/python -m benchmarks
jax-peers``); where neither is installed it says so and times nothing (exit 1).

``--dtype float32``: jaxquad's default loop and its rigid-body flight preset, the diffrax
peer (RK4 on jaxquad's own field, the default loop; :mod:`benchmarks.peers.diffrax_loop`)
and the crazyflow peer (its Mellinger cascade with RK4 at ``--crazyflow-freq`` Hz;
:mod:`benchmarks.peers.crazyflow_loop`). ``--dtype float64``: jaxquad's default loop, the
diffrax peer with RK4 and with adaptive Tsit5 (``--rtol``, ``--atol``). One process per
device count and dtype (``--devices`` sets the CPU devices before JAX starts; crazyflow
needs ``SCIPY_ARRAY_API=1`` before SciPy loads, which this command sets). Rates are in
flight seconds per wall second (crazyflow's step may differ from jaxquad's), ratios the
median of the per-round ratios; each compiled program's kernels per step come from its
HLO (:func:`benchmarks.profile.kernels_per_call`). Writes ``--out``
(default results/jax_peers.json).
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import sys
import tempfile

import numpy as np

from benchmarks._util import (
    SPEEDS,
    bench_winds,
    flight_gains,
    fmt_rounds,
    gains_for,
    log,
    loop_config,
    ratio,
    round_robin,
    write_json,
)

PEERS = ("diffrax", "crazyflow")


def _build(args) -> list[dict]:
    """The implementations, jaxquad first: {name, call, compiled, batch, n_steps, dt}."""
    import jax

    import jaxquad as jq

    winds, out = bench_winds(args.batch), []

    def jaxquad(name, cfg, gains):
        out.append({"name": name, "call": functools.partial(jq.evaluate, gains, cfg, winds),
                    "compiled": lambda: jq.lower(gains, cfg, winds).compile(), "batch": args.batch,
                    "n_steps": cfg.n_steps, "dt": cfg.dt})  # fmt: skip

    cfg, paper = loop_config("default", args.duration), gains_for(1, args.dtype)
    jaxquad("jaxquad default", cfg, paper)
    if args.dtype == "float32":
        jaxquad("jaxquad flight-rigid-body", loop_config("flight-rigid-body", args.duration),
                flight_gains(args.dtype)[0])  # fmt: skip
    if "diffrax" in args.peers:
        from benchmarks.peers import diffrax_loop

        for solver in ("rk4",) if args.dtype == "float32" else ("rk4", "tsit5"):
            fn = diffrax_loop.make_evaluate(cfg, solver, args.rtol, args.atol)
            out.append({"name": f"diffrax {solver}", "call": functools.partial(fn, paper, winds),
                        "compiled": lambda fn=fn: fn.lower(paper, winds).compile(),
                        "batch": args.batch, "n_steps": cfg.n_steps, "dt": cfg.dt})  # fmt: skip
    if "crazyflow" in args.peers and args.dtype == "float32":
        from benchmarks.peers import crazyflow_loop

        n = round(args.duration * args.crazyflow_freq)
        with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):  # MUJOCO_LOG.TXT
            _, data0, fly = crazyflow_loop.make_flight(
                args.batch, n, args.crazyflow_freq, args.devices
            )
        out.append({"name": "crazyflow", "call": functools.partial(fly, data0),
                    "compiled": lambda: jax.jit(fly).lower(data0).compile(), "batch": args.batch,
                    "n_steps": n, "dt": 1.0 / args.crazyflow_freq})  # fmt: skip
        out[-1]["p_ref_T"] = crazyflow_loop.reference_position(n * out[-1]["dt"])
    return out


def _checks(impls, outs) -> dict:
    """diffrax's ISE against jaxquad's (same field, winds, dtype); crazyflow's distance to
    p_ref(T)."""
    ref = np.asarray(outs["jaxquad default"].ise, np.float64)
    speed = np.resize(np.asarray(SPEEDS), ref.size)
    checks = {}
    for i in impls:
        o = outs[i["name"]]
        if i["name"].startswith("diffrax"):
            rel = np.abs(np.asarray(o[0], np.float64) / ref - 1)
            checks[i["name"]] = {
                "ise_rel_median": float(np.median(rel)), "ise_rel_max": float(rel.max()),
                "ise_rel_max_by_mean_wind": {f"{w:g}": float(rel[speed == w].max())
                                             for w in SPEEDS if np.any(speed == w)},
                "solver_steps_max": int(np.max(o[1]))}  # fmt: skip
        elif i["name"] == "crazyflow":
            p = np.asarray(o.states.pos[:, 0], np.float64)
            err = np.linalg.norm(p - i["p_ref_T"], axis=-1)
            checks["crazyflow"] = {"distance_to_p_ref_T_median_m": float(np.median(err)),
                                   "distance_to_p_ref_T_max_m": float(err.max())}  # fmt: skip
    return checks


def _fmt(v) -> str:
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_fmt(x)}" for k, x in v.items()) + "}"
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def run(args, argv) -> int:
    args.peers = [p for p in args.peers if importlib.util.find_spec(p) is not None]
    missing = [p for p in PEERS if p not in args.peers]
    if missing:
        where = f"not installed in {sys.executable}"
        log(f"jax-peers: {' and '.join(missing)} {where} (the 'peers' extra, in .venv-peers)")
    if not args.peers:
        print("jax-peers: no JAX peer installed here, nothing timed; run it as "
              ".venv-peers/bin/python -m benchmarks jax-peers (pip install -e '.[peers]')",
              file=sys.stderr)  # fmt: skip
        return 1
    import jax

    from benchmarks.profile import kernels_per_call

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    impls = _build(args)
    first, times, outs = round_robin(
        {i["name"]: i["call"] for i in impls}, args.rounds, args.best_of
    )
    checks = _checks(impls, outs)
    rows = []
    for i in impls:
        flown = i["batch"] * i["n_steps"] * i["dt"]
        trip = i["n_steps"]
        if i["name"].startswith("diffrax"):  # diffrax's step and stage loops have no known count
            trip = (checks[i["name"]]["solver_steps_max"], 4 if i["name"].endswith("rk4") else 6)
        kernels = (
            kernels_per_call(i["compiled"]().as_text(), trip) / i["n_steps"] if args.hlo else None
        )
        rows.append({"impl": i["name"], "batch": i["batch"], "n_steps": i["n_steps"], "dt": i["dt"],
                     "flight_s_per_s": [flown / t for t in times[i["name"]]],
                     "first_call_s": first[i["name"]], "kernels_per_step": kernels})  # fmt: skip
    rate = {r["impl"]: r["flight_s_per_s"] for r in rows}
    ratios = []
    for r in (r for r in rows if not r["impl"].startswith("jaxquad")):
        base = "jaxquad flight-rigid-body" if r["impl"] == "crazyflow" else "jaxquad default"
        med, per = ratio(rate[base], rate[r["impl"]])
        ratios.append({"of": f"{base} / {r['impl']}", "median": med, "per_round": per})
    print(
        f"jax-peers: {jax.device_count()} device(s), {args.dtype}, batch {args.batch}, "
        f"{args.duration:g} s flights, {args.rounds} rounds (best of {args.best_of})"
    )
    for r in rows:
        k = "-" if r["kernels_per_step"] is None else f"{r['kernels_per_step']:.0f}"
        print(
            f"  {r['impl']:26s} {np.median(r['flight_s_per_s']):10.1f} flight s/s "
            f"(dt {r['dt'] * 1e3:g} ms, kernels/step {k}, first call {r['first_call_s']:.1f} s)"
        )
    for q in ratios:
        print(f"  {q['of']}: {q['median']:.2f}x (rounds {fmt_rounds(q['per_round'])})")
    for name, c in checks.items():
        print(f"  check {name}: " + ", ".join(f"{k} {_fmt(v)}" for k, v in c.items()))
    settings = {
        k: getattr(args, k)
        for k in (
            "devices",
            "dtype",
            "peers",
            "batch",
            "duration",
            "rounds",
            "best_of",
            "crazyflow_freq",
            "rtol",
            "atol",
        )
    }
    write_json(args.out, argv, {"settings": settings, "missing": missing, "rows": rows,
                                "ratios": ratios, "checks": checks})  # fmt: skip
    print(f"wrote {args.out}")
    return 0
