"""The benchmark's timed runs: the agreement checks first, then jaxquad ``evaluate`` at each
batch and dtype, the float32-vs-float64 ISE difference, the peers, and the ratios."""

from __future__ import annotations

import functools
import time

import numpy as np

from benchmarks import peers
from benchmarks._agreement import check_agreement, check_scipy, peer_fn
from benchmarks._flights import (
    PAPER_GAINS,
    bench_winds,
    flight_call,
    gains_for,
    peer_gains,
    wind_grids,
)
from benchmarks._record import Record
from benchmarks._timing import rel, timed


def ratios(rows) -> list[dict]:
    """jaxquad / peer throughput at the same law and batch, against the peer's row of
    jaxquad's dtype where it has one (the numba peer), else its float64 row."""
    by_key = {(r["impl"], r["law"], r["batch"], r["dtype"]): r for r in rows}
    peer_impls = sorted({r["impl"] for r in rows} - {"jaxquad"})
    out = []
    for j in (r for r in rows if r["impl"] == "jaxquad"):
        for impl in peer_impls:
            key = (impl, j["law"], j["batch"])
            p = by_key.get((*key, j["dtype"])) or by_key.get((*key, "float64"))
            if p is not None:
                out.append({"law": j["law"], "batch": j["batch"], "jaxquad_dtype": j["dtype"],
                            "peer": impl, "peer_dtype": p["dtype"],
                            "ratio": j["steps_per_s"] / p["steps_per_s"]})  # fmt: skip
    return out


def _is_sharded(arr) -> bool:
    try:
        return len(arr.sharding.device_set) > 1
    except AttributeError:
        return False


class Bench:
    """One benchmark run with settings ``s`` (x64 must be on); see :func:`run`."""

    def __init__(self, s):
        import jaxquad as jq

        self.s = s
        self.configs = {law: jq.Config(law=law, duration=s.duration, dt=s.dt) for law in s.laws}
        self.n_steps = self.configs[s.laws[0]].n_steps
        self.rec = Record(s, self.configs)
        self.ise: dict = {}  # (law, dtype, batch) -> (ise, diverged) of the last timed call
        self.forward_median: dict = {}  # (law, dtype, batch) -> seconds

    def peer_names(self) -> list[str]:
        s = self.s
        return (
            ["numpy"]
            + (["numba"] if s.numba else [])
            + (["numba-scalar"] if s.numba_scalar else [])
        )

    # ---- checks
    def checks(self) -> None:
        s, rec = self.s, self.rec
        if s.numba:  # compile outside the checks' time
            t0 = time.perf_counter()
            peer_fn("numba")(PAPER_GAINS, np.zeros((1, 2, 3)), dt=s.dt, duration=s.dt)
            rec.data["numba_compile_s"] = time.perf_counter() - t0
        info = ("numba-float32",) if s.numba and "float32" in s.dtypes else ()
        for law in s.laws:
            g64 = gains_for(law, s.law2_gains, np.float64)
            res = check_agreement(
                self.configs[law], g64, s.check_batch, self.peer_names(), info=info
            )
            if s.scipy:
                res["scipy"] = check_scipy(law, g64)
            rec.data["agreement"][f"law{law}"] = res
            for name, r in res["peers"].items():
                if not r["passed"]:
                    rec.failed.append(f"agreement law {law}: {name} vs jaxquad {r['max_rel']}")
            if s.scipy and not res["scipy"]["passed"]:
                rec.failed.append(f"agreement law {law}: scipy gate rel {res['scipy']['rel']:.3g}")
            shown = ", ".join(
                f"{n} {max(r['max_rel'].values()):.1e}" for n, r in res["peers"].items()
            )
            if s.scipy:
                shown += f", scipy DOP853 gate {res['scipy']['rel']:.1e}"
            rec.log(f"agreement law {law} ({s.check_batch} flights, max rel): {shown}")
        rec.save()

    def passed(self, law, peer) -> bool:
        a = self.rec.data["agreement"].get(f"law{law}", {})
        if peer == "scipy":
            return a.get("scipy", {}).get("passed", False)
        return a.get("peers", {}).get(peer, {}).get("passed", False)

    # ---- jaxquad forward
    def forward(self) -> None:
        s = self.s
        for law in s.laws:
            for batch in s.batches:
                if batch > 1024 and law not in s.large_laws:
                    self.rec.skip(f"jaxquad law {law} B={batch}", "not in --large-laws")
                    continue
                for dtype in s.dtypes:
                    call = flight_call("jaxquad", self.configs[law], dtype, batch, s.law2_gains)
                    first, times, out = timed(call, s.repeats)
                    ise = np.asarray(out.ise, dtype=np.float64)
                    self.ise[(law, dtype, batch)] = (ise, np.asarray(out.diverged))
                    extra = {
                        "sharded": _is_sharded(out.ise),
                        "n_diverged": int(np.sum(out.diverged)),
                    }
                    row = self.rec.forward_row(
                        "jaxquad", law, dtype, batch, self.n_steps, first, times, extra
                    )
                    self.forward_median[(law, dtype, batch)] = row["median_s"]
                self._accuracy(law, batch)
                self.rec.save()

    def _accuracy(self, law, batch) -> None:
        a, b = self.ise.get((law, "float32", batch)), self.ise.get((law, "float64", batch))
        if a is None or b is None:
            return
        (i32, d32), (i64, d64) = a, b
        ok = ~(d32 | d64)
        r = rel(i32[ok], i64[ok]) if ok.any() else np.zeros(0)
        self.rec.data["float32_accuracy"].append(
            {
                "law": law,
                "batch": batch,
                "max_rel": float(r.max()) if r.size else None,
                "median_rel": float(np.median(r)) if r.size else None,
                "n_compared": int(ok.sum()),
                "diverged_mismatch": int(np.sum(d32 != d64)),
            }
        )
        for dt in ("float32", "float64"):  # keep the float64 ISE of batch 1 (scipy's reference)
            if batch != 1 or dt == "float32":
                self.ise.pop((law, dt, batch), None)

    # ---- peers
    def peers(self) -> None:
        s = self.s
        for law in s.laws:
            for peer in self.peer_names():
                if not self.passed(law, peer):
                    self.rec.skip(f"{peer} law {law}", "failed its agreement check")
                    continue
                batches = s.numpy_batches if peer == "numpy" else s.numba_batches
                for batch in sorted(batches):
                    self._peer(peer, law, batch)
                self.rec.save()
            if s.scipy:
                self._scipy(law)

    def _peer(self, peer, law, batch) -> None:
        cfg = self.configs[law]
        if peer == "numba":  # the fast peer in each dtype, on its own layout of the grid
            for dtype in self.s.dtypes:
                call = flight_call("numba", cfg, dtype, batch, self.s.law2_gains)
                _, times, _ = timed(call, self.s.peer_repeats)  # warm-up: compile, threads
                self.rec.forward_row("numba", law, dtype, batch, self.n_steps, None, times)
            return
        kw = {"law": law, "dt": cfg.dt, "duration": cfg.duration}
        g = peer_gains(gains_for(law, self.s.law2_gains, np.float64))
        grids = wind_grids(bench_winds(batch), cfg)
        if peer == "numpy" and not self._numpy_fits(g, grids, kw, batch):
            return
        call = functools.partial(peer_fn(peer), g, grids, **kw)
        _, times, _ = timed(call, self.s.peer_repeats, warmup=peer == "numba-scalar")
        self.rec.forward_row(peer, law, "float64", batch, self.n_steps, None, times)

    def _numpy_fits(self, g, grids, kw, batch) -> bool:
        """Estimate the NumPy peer's run from a 1/20-length probe (its cost per step is far
        from linear in the batch); skip it above ``--numpy-max-seconds``."""
        if batch == 1:
            return True
        n_probe = max(self.n_steps // 20, 1)
        t0 = time.perf_counter()
        probe = {**kw, "duration": n_probe * kw["dt"]}
        peers.numpy_evaluate(g, grids[:, : n_probe + 1], **probe)
        est = (time.perf_counter() - t0) * self.n_steps / n_probe
        if est > self.s.numpy_max_seconds:
            self.rec.skip(
                f"numpy law {kw['law']} B={batch}",
                f"estimated {est:.0f} s per run > --numpy-max-seconds {self.s.numpy_max_seconds:g}",
            )
            return False
        return True

    def _scipy(self, law) -> None:
        import jaxquad as jq

        if not self.passed(law, "scipy"):
            self.rec.skip(f"scipy law {law}", "failed its agreement check")
            return
        cfg, winds = self.configs[law], bench_winds(1)
        g64 = gains_for(law, self.s.law2_gains, np.float64)
        ise = self.ise.get((law, "float64", 1))
        ref = float(ise[0][0] if ise is not None else jq.evaluate(g64, cfg, winds).ise[0])
        kw = {"law": law, "dt": cfg.dt, "duration": cfg.duration, "method": "RK45", "rtol": 1e-6}
        grid = wind_grids(winds, cfg)[0]
        call = functools.partial(peers.scipy_solve_ivp_ise, peer_gains(g64), grid, **kw)
        _, times, rk45 = timed(call, self.s.peer_repeats, warmup=False)
        extra = {"method": "RK45", "rtol": 1e-6, "atol": 1e-9, "ise": rk45,
                 "ise_rel_vs_jaxquad_rk4": float(rel(rk45, ref))}  # fmt: skip
        self.rec.forward_row("scipy", law, "float64", 1, self.n_steps, None, times, extra)
        self.rec.data["agreement"][f"law{law}"]["scipy"].update(
            timed_rk45_ise=rk45,
            timed_rk4_ise_jaxquad_f64=ref,
            timed_rk45_vs_rk4_rel=float(rel(rk45, ref)),
        )
        self.rec.save()

    def ratios(self) -> None:
        self.rec.data["ratios"] = ratios(self.rec.data["forward"])


def run(s) -> dict:
    """Run the whole benchmark with settings ``s``: checks, timings, extras; writes
    ``s.out`` after every section and returns the bench.json dict. Needs x64 on (the
    float64 reference and peers; float32 rows stay float32)."""
    import jax.numpy as jnp

    from benchmarks import _extras, _scaling

    if jnp.asarray(1.0).dtype != jnp.float64:
        raise ValueError("the benchmark needs float64 JAX: enable jax_enable_x64 first")
    bench = Bench(s)
    m = bench.rec.data["machine"]
    load, cores = m["load_average"], m["cores"]
    if load and load[0] > 0.25 * cores:
        bench.rec.log(f"WARNING: load average {load[0]:.2f} on {cores} cores before the run: "
                      "timings will not be representative")  # fmt: skip
    bench.rec.log(f"devices: {m['device_count']} x {m['devices'][0]} ({m['backend']})")
    bench.checks()
    bench.forward()
    bench.peers()
    bench.ratios()
    bench.rec.save()
    if s.grad_batches:
        _extras.gradient(bench)
    if s.ga:
        _extras.ga_generation(bench)
    if s.scaling:
        for section in _scaling.SECTIONS:
            section(bench)
    data = bench.rec.finish()
    if s.scaling:
        _scaling.plot(data, s.plot)
        bench.rec.log(f"wrote {s.plot}")
    return data
