"""The human-readable table of a bench.json dict (:func:`format_report`)."""

from __future__ import annotations

from benchmarks._extras import fmt_bytes
from benchmarks._flights import TURBULENCE
from benchmarks._scaling import report as scaling_report

LABELS = {
    "jaxquad": "jaxquad",
    "numpy": "NumPy",
    "numba": "numba (SIMD across flights)",
    "numba-scalar": "naive scalar numba",
    "scipy": "scipy RK45",
}


def _num(x):
    return "n/a" if x is None else f"{x:.1e}"


def _load(la):
    return "n/a" if not la else f"{la[0]:.2f}"


def _header(data) -> list[str]:
    m, st = data["machine"], data["settings"]
    lines = [
        f"jaxquad bench: {m['summary']}, {m['device_count']} JAX device(s) ({m['backend']}), "
        f"jax {m['jax']}, numba {m.get('numba')} ({m.get('numba_threads')} threads), "
        f"XLA_FLAGS={m['XLA_FLAGS']}",
        f"closed loop: {st['plant']} plant, helix, {st['duration']:g} s at dt = {st['dt']:g} s "
        f"({st['n_steps']} steps), turbulence I_h = {TURBULENCE}; load average start "
        f"{_load(data.get('load_average_start'))}, end {_load(data.get('load_average_end'))}",
        "",
    ]
    if m["device_count"] > 1:
        sh = sorted({bool(r["sharded"]) for r in data.get("forward", []) if "sharded" in r})
        lines.insert(2, f"{m['device_count']} devices; jaxquad batch sharded across them: {sh}")
    return lines


def _agreement(data) -> list[str]:
    ag = data.get("agreement", {})
    if not ag:
        return []
    lines = ["agreement before timing (max relative ISE difference; tolerance 1e-6):"]
    for law, a in ag.items():
        parts = [
            f"{n} {max(r['max_rel'].values()):.1e} {'ok' if r['passed'] else 'FAIL'}"
            for n, r in a["peers"].items()
        ]
        parts += [f"{n} {max(r['max_rel'].values()):.1e} (info)" for n, r in a["info"].items()]
        sc = a.get("scipy")
        if sc:
            parts.append(f"scipy DOP853 gate {sc['rel']:.1e} {'ok' if sc['passed'] else 'FAIL'}")
            if "timed_rk45_vs_rk4_rel" in sc:
                parts.append(f"(RK45 rtol 1e-6 vs RK4: {sc['timed_rk45_vs_rk4_rel']:.1e}, info)")
        lines.append(f"  {law} vs jaxquad f64 on {a['n_flights']} flights: " + ", ".join(parts))
    return [*lines, ""]


def _throughput(rows, law) -> list[str]:
    batches = sorted({r["batch"] for r in rows})
    lines = [
        f"law {law}: M rollout-steps/s (median)      "
        + "".join(f"{'B=' + str(b):>10s}" for b in batches)
    ]
    keys = list(dict.fromkeys((r["impl"], r["dtype"]) for r in rows if r["law"] == law))
    cell = {(r["impl"], r["dtype"], r["batch"]): r for r in rows if r["law"] == law}
    for impl, dtype in keys:
        hits = [cell.get((impl, dtype, b)) for b in batches]
        cells = "".join(f"{h['steps_per_s'] / 1e6:10.3f}" if h else f"{'-':>10s}" for h in hits)
        lines.append(f"  {LABELS.get(impl, impl) + ' ' + dtype:37s}" + cells)
    comp = [r for r in rows if r["law"] == law and r["impl"] == "jaxquad"]
    if comp:
        lines.append(
            "  compile s (jaxquad): "
            + ", ".join(f"f{r['dtype'][-2:]} B={r['batch']} {r['compile_s']:.1f}" for r in comp)
        )
    return lines


def _ratios(ratios, law) -> list[str]:
    rat = [r for r in ratios if r["law"] == law]
    if not rat:
        return []
    lines = ["  jaxquad / peer:"]
    for peer in sorted({r["peer"] for r in rat}):
        for dt in sorted({r["jaxquad_dtype"] for r in rat}):
            sel = [r for r in rat if r["peer"] == peer and r["jaxquad_dtype"] == dt]
            if sel:
                cells = ", ".join(f"B={r['batch']} {r['ratio']:.3g}x" for r in sel)
                lines.append(f"    jaxquad {dt} vs {LABELS.get(peer, peer)} "
                             f"{sel[0]['peer_dtype']}: {cells}")  # fmt: skip
    return lines


def _extras(data) -> list[str]:
    lines = []
    acc = data.get("float32_accuracy", [])
    if acc:
        cells = [
            f"law {a['law']} B={a['batch']} max {_num(a['max_rel'])}, "
            f"median {_num(a['median_rel'])}"
            for a in acc
        ]
        lines += ["float32 vs float64 ISE (relative): " + "; ".join(cells), ""]
    grads = data.get("gradient", [])
    if grads:
        lines.append("jax.grad of the batch-mean ISE (memory: XLA memory_analysis, temp+arg+out):")
    for g in grads:
        mem, fmem = (
            g[k]["total"] if g.get(k) else None for k in ("memory_bytes", "forward_memory_bytes")
        )
        lines.append(
            f"  law {g['law']} {g['dtype']} B={g['batch']}: {g['median_s']:.3g} s = "
            f"{g['multiple_of_forward']:.2f}x forward ({g['forward_s']:.3g} s), compile "
            f"{g['compile_s']:.1f} s, memory {fmt_bytes(mem)} (forward {fmt_bytes(fmem)})"
        )
    ga = data.get("ga_generation")
    if ga:
        lines.append(
            f"GA generation of {ga['job']}: {ga['median_s']:.3g} s (median of {ga['repeats']}; "
            f"{ga['rollouts_per_generation']} rollouts of {ga['n_steps']} steps, {ga['dtype']}, "
            f"{ga['steps_per_s'] / 1e6:.2f} M steps/s), compile {ga['compile_s']:.1f} s"
        )
    return lines


def format_report(data: dict) -> str:
    """The human-readable table of a bench.json dict."""
    lines = _header(data) + _agreement(data)
    rows = data.get("forward", [])
    for law in sorted({r["law"] for r in rows}):
        lines += [*_throughput(rows, law), *_ratios(data.get("ratios", []), law), ""]
    lines += _extras(data)
    lines += scaling_report(data)
    lines += [f"skipped {sk['what']}: {sk['why']}" for sk in data.get("skipped", [])]
    lines += [f"FAILED {f}" for f in data.get("failed", [])]
    return "\n".join(lines)
