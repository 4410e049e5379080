"""The benchmark's scaling sections: jaxquad against the fast numba peer alternated in one
process, throughput against batch size (1 to 65,536) and wall time against flight length,
jaxquad on one device (a subprocess), single flights, and the ``jaxquad simulate`` command
cold and warm (:data:`SECTIONS`, in order). Each writes its part of bench.json under
``scaling``; :func:`plot` draws ``results/scaling.png`` from it."""

from __future__ import annotations

import functools
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from benchmarks._flights import flight_call, gains_for
from benchmarks._timing import timed

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _mps(row) -> str:
    return f"{row['steps_per_s'] / 1e6:8.3f} M steps/s"


def _load():
    return round(os.getloadavg()[0], 2)


def _config(s, duration):
    import jaxquad as jq

    return jq.Config(law=1, duration=duration, dt=s.dt)


def alternated(bench) -> None:
    """jaxquad ``evaluate`` and the fast numba peer timed in turn, ``alt_rounds`` rounds
    per batch and dtype, in this process: the ratio of each round and their median."""
    s, rec = bench.s, bench.rec
    cfg = bench.configs[1]
    for batch in s.alt_batches:
        for dtype in s.dtypes:
            calls = {impl: flight_call(impl, cfg, dtype, batch) for impl in ("jaxquad", "numba")}
            for call in calls.values():
                timed(call, 0)  # compile, start threads
            load0, times = _load(), {k: [] for k in calls}
            for _ in range(s.alt_rounds):
                for name, call in calls.items():
                    times[name] += timed(call, 1, warmup=False)[1]
            ratio = [p / j for j, p in zip(times["jaxquad"], times["numba"], strict=True)]
            row = {"law": 1, "batch": batch, "dtype": dtype, "n_steps": cfg.n_steps,
                   "rounds": s.alt_rounds, "jaxquad_s": times["jaxquad"], "numba_s": times["numba"],
                   "ratio_per_round": ratio, "ratio_median": statistics.median(ratio),
                   "jaxquad_steps_per_s": batch * cfg.n_steps / statistics.median(times["jaxquad"]),
                   "numba_steps_per_s": batch * cfg.n_steps / statistics.median(times["numba"]),
                   "load_average_before": load0, "load_average_after": _load()}  # fmt: skip
            rec.data["scaling"]["alternated"].append(row)
            rec.log(
                f"alternated B={batch} {dtype}: jaxquad / numba = {row['ratio_median']:.3f}x "
                f"(rounds {', '.join(f'{r:.3f}' for r in ratio)}; load {load0} -> {_load()})"
            )
            rec.save()


def batch_sweep(bench) -> None:
    """Throughput against batch size at ``sweep_duration``: jaxquad and the fast numba peer
    in each dtype, the NumPy peer up to batch 1024."""
    s, rec = bench.s, bench.rec
    cfg = _config(s, s.sweep_duration)
    for batch in s.sweep_batches:
        for impl in ("jaxquad", "numba", "numpy"):
            for dtype in s.dtypes if impl != "numpy" else ("float64",):
                if impl == "numpy" and batch > 1024:
                    continue
                call = flight_call(impl, cfg, dtype, batch)
                first, times, _ = timed(call, s.sweep_repeats, warmup=impl != "numpy")
                med = statistics.median(times)
                row = {"impl": impl, "dtype": dtype, "batch": batch, "n_steps": cfg.n_steps,
                       "duration": cfg.duration, "median_s": med, "times_s": times,
                       "steps_per_s": batch * cfg.n_steps / med, "first_call_s": first}  # fmt: skip
                rec.data["scaling"]["batch"].append(row)
                rec.log(f"sweep    {impl:8s} {dtype} B={batch:<6d} {_mps(row)}")
        rec.save()


def duration_sweep(bench) -> None:
    """Wall seconds of one batch of ``duration_batch`` flights against the flight length."""
    s, rec = bench.s, bench.rec
    for duration in s.durations:
        cfg = _config(s, duration)
        for impl in ("jaxquad", "numba"):
            for dtype in s.dtypes:
                call = flight_call(impl, cfg, dtype, s.duration_batch)
                first, times, _ = timed(call, s.sweep_repeats)
                med = statistics.median(times)
                rec.data["scaling"]["duration"].append(
                    {
                        "impl": impl,
                        "dtype": dtype,
                        "batch": s.duration_batch,
                        "duration": duration,
                        "n_steps": cfg.n_steps,
                        "median_s": med,
                        "times_s": times,
                        "steps_per_s": s.duration_batch * cfg.n_steps / med,
                        "first_call_s": first,
                    }  # fmt: skip
                )
                rec.log(
                    f"duration {impl:8s} {dtype} T={duration:g} s B={s.duration_batch}: {med:.3g} s"
                )
        rec.save()


def one_device(bench) -> None:
    """jaxquad ``evaluate`` on one JAX CPU device (``benchmarks/throughput.py`` in a
    subprocess, which leaves JAX's default of one CPU device), at the sweep's batches up
    to 8192 and flight length."""
    s, rec = bench.s, bench.rec
    batches = [b for b in s.sweep_batches if b <= 8192]
    for dtype in s.dtypes:
        cmd = [sys.executable, os.path.join(ROOT, "benchmarks", "throughput.py"), "--devices", "1",
               "--json", "--dtype", dtype, "--duration", str(s.sweep_duration),
               "--repeats", str(s.sweep_repeats),
               "--batches", ",".join(map(str, batches))]  # fmt: skip
        env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
        out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, check=True)
        for line in out.stdout.splitlines():
            if line.startswith("{"):
                row = json.loads(line)
                row["winds"] = "throughput.py: 5 m/s mean, I_h 0.2, seeds 0..B-1"
                rec.data["scaling"]["one_device"].append(row)
                rec.log(f"1 device jaxquad {dtype} B={row['batch']:<6d} {_mps(row)}")
    rec.save()


def single_flights(bench) -> None:
    """``jaxquad.rollout`` (one flight with its time series) and ``evaluate`` at batch 1 and
    16, at the benchmark's flight length; then ``jaxquad simulate`` in a fresh process with
    an empty compilation cache and again with it filled."""
    import jaxquad as jq

    s, rec = bench.s, bench.rec
    cfg = bench.configs[1]
    rows = rec.data["scaling"]["single"]
    for dtype in s.dtypes:
        g = gains_for(1, dtype=np.dtype(dtype))
        w = jq.Wind.create(speed=5.0, turbulence=0.2)
        calls = {"rollout B=1": (functools.partial(jq.rollout, g, cfg, w), 1)}
        for batch in (1, 16):
            calls[f"evaluate B={batch}"] = (flight_call("jaxquad", cfg, dtype, batch), batch)
        for what, (call, batch) in calls.items():
            first, times, _ = timed(call, s.repeats)
            med = statistics.median(times)
            rows.append({"what": what, "dtype": dtype, "n_steps": cfg.n_steps, "median_s": med,
                         "first_call_s": first,
                         "steps_per_s": batch * cfg.n_steps / med})  # fmt: skip
            rec.log(f"single   {what:12s} {dtype}: {med * 1e3:.1f} ms ({_mps(rows[-1])})")
    rec.save()


def cli_times(bench) -> None:
    """Wall seconds of ``jaxquad simulate`` (defaults) in fresh processes: with an empty
    compilation cache, then with the cache it filled, then with the cache turned off."""
    exe = os.path.join(os.path.dirname(sys.executable), "jaxquad")
    out = {"command": "jaxquad simulate", "load_average_before": _load()}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "XDG_CACHE_HOME": cache}
        env.pop("XLA_FLAGS", None)
        for key, extra in (
            ("cold_s", {}),
            ("warm_s", {}),
            ("cache_off_s", {"JAXQUAD_COMPILE_CACHE": "0"}),
        ):
            t0 = time.perf_counter()
            subprocess.run([exe, "simulate"], env={**env, **extra}, capture_output=True, check=True)
            out[key] = time.perf_counter() - t0
    bench.rec.data["scaling"]["cli"] = out
    bench.rec.log("jaxquad simulate: " + ", ".join(f"{k} {out[k]:.2f} s" for k in SIM_KEYS))
    bench.rec.save()


SIM_KEYS = ("cold_s", "warm_s", "cache_off_s")


def plot(data: dict, path: str) -> None:
    """``results/scaling.png``: throughput against batch, and wall time against duration."""
    from jaxquad.plots import Panel, panels_figure

    sc = data["scaling"]
    styles = {("jaxquad", "float32"): "o-", ("jaxquad", "float64"): "o--",
              ("numba", "float32"): "s-", ("numba", "float64"): "s--",
              ("numpy", "float64"): "^:"}  # fmt: skip
    names = {"jaxquad": "jaxquad", "numba": "numba (fast peer)", "numpy": "NumPy"}

    def series(rows, x, y):
        out = []
        for (impl, dtype), style in styles.items():
            sel = sorted(
                (r for r in rows if (r["impl"], r["dtype"]) == (impl, dtype)), key=lambda r: r[x]
            )
            if sel:
                out.append(
                    (f"{names[impl]} {dtype}", [r[x] for r in sel], [y(r) for r in sel], style)
                )
        return out

    one = sorted(sc.get("one_device", []), key=lambda r: (r["dtype"], r["batch"]))
    by_batch = series(sc["batch"], "batch", lambda r: r["steps_per_s"] / 1e6)
    for dtype, style in (("float32", "x-"), ("float64", "x--")):
        sel = [r for r in one if r["dtype"] == dtype]
        if sel:
            label = f"jaxquad {dtype}, 1 device ({sel[0]['n_steps']} steps)"
            rates = [r["steps_per_s"] / 1e6 for r in sel]
            by_batch.append((label, [r["batch"] for r in sel], rates, style))
    dur = sc["batch"][0]["duration"] if sc["batch"] else 0.0
    n_dev = data["machine"]["device_count"]
    d_batch = sc["duration"][0]["batch"] if sc["duration"] else 0
    panels = [
        Panel(f"throughput vs batch ({dur:g} s flights, {n_dev} devices)", by_batch,
              "batch (flights)", "M rollout-steps / s", logy=True, logx=True),
        Panel(f"wall time vs flight length (batch {d_batch})",
              series(sc["duration"], "duration", lambda r: r["median_s"]), "flight length [s]",
              "wall seconds per batch", logy=True, logx=True),
    ]  # fmt: skip
    panels_figure(panels, f"jaxquad scaling on {data['machine']['summary']}", path, size=(13, 5.5))


SECTIONS = (alternated, batch_sweep, duration_sweep, one_device, single_flights, cli_times)


def report(data: dict) -> list[str]:
    """The scaling sections as lines of the benchmark's table."""
    sc = data.get("scaling") or {}
    lines = []
    for r in sc.get("alternated", []):
        lines.append(
            f"alternated in one process, law 1 B={r['batch']} {r['dtype']}: jaxquad / fast numba "
            f"= {r['ratio_median']:.3f}x (median of {r['rounds']}; jaxquad "
            f"{r['jaxquad_steps_per_s'] / 1e6:.2f}, numba {r['numba_steps_per_s'] / 1e6:.2f} M "
            f"steps/s; load {r['load_average_before']} -> {r['load_average_after']})"
        )
    rows = sc.get("batch", [])
    if rows:
        batches = sorted({r["batch"] for r in rows})
        lines.append(f"throughput sweep, {rows[0]['duration']:g} s flights, M steps/s: "
                     + "".join(f"{'B=' + str(b):>9s}" for b in batches))  # fmt: skip
        cell = {(r["impl"], r["dtype"], r["batch"]): r["steps_per_s"] / 1e6 for r in rows}
        for key in dict.fromkeys((r["impl"], r["dtype"]) for r in rows):
            cells = "".join(f"{cell[(*key, b)]:9.3f}" if (*key, b) in cell else f"{'-':>9s}"
                            for b in batches)  # fmt: skip
            lines.append(f"  {key[0] + ' ' + key[1]:16s}" + cells)
    one = sc.get("one_device", [])
    if one:
        cells = [f"{r['dtype']} B={r['batch']} {r['steps_per_s'] / 1e6:.3f}" for r in one]
        lines.append("jaxquad on one device, M steps/s: " + ", ".join(cells))
    dur = sc.get("duration", [])
    if dur:
        cells = [f"{r['impl']} f{r['dtype'][-2:]} {r['duration']:g} s: {r['median_s']:.3g}"
                 for r in dur]  # fmt: skip
        lines.append(f"wall s vs flight length (batch {dur[0]['batch']}): " + ", ".join(cells))
    for r in sc.get("single", []):
        lines.append(f"single flight: {r['what']} {r['dtype']} {r['median_s'] * 1e3:.1f} ms "
                     f"({r['steps_per_s'] / 1e6:.3f} M steps/s)")  # fmt: skip
    cli = sc.get("cli")
    if cli:
        lines.append("jaxquad simulate, fresh process: " + ", ".join(
            f"{k[:-2].replace('_', ' ')} {cli[k]:.2f} s" for k in SIM_KEYS))  # fmt: skip
    return lines
