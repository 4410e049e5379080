"""Where the compiled rollout step spends its time: ``python -m benchmarks.profile_step``.

Compiles ``jaxquad.evaluate`` (default scenario, float32, one device) and prints

- from the optimised HLO: the instructions and fused kernels of the inner scan body (one
  RK4 step; the body that holds the state), and the kinds of its kernels;
- from JAX's profiler (XLA:CPU's per-kernel trace events, ``--xla_cpu_enable_xprof_traceme``):
  the kernels run per step, their summed time per step, and the most expensive ones.

The trace events add their own overhead, so the per-kernel times are for ranking, not for
throughput (``benchmarks/throughput.py`` measures that). Host-level shares (libm's scalar
trig calls, the runtime's thread pool) need a sampling profiler: ``--loop S`` compiles,
prints ``ready, pid N`` and then only calls ``evaluate`` for S seconds; attach with
``perf record -g -p N -- sleep 10`` and read ``perf report --no-children --sort dso``.
"""

from __future__ import annotations

import argparse
import collections
import glob
import os
import re
import sys
import tempfile


def _body(hlo: str) -> str:
    """The computation with the most fused kernels: the inner scan body (one step)."""
    comps = re.split(r"\n(?=\S)", hlo)
    return max(comps, key=lambda c: len(re.findall(r" fusion\(", c)))


def hlo_summary(hlo: str) -> dict:
    body = _body(hlo)
    instrs = re.findall(r"^\s*(?:ROOT )?%\S+ = \S+ ([\w-]+)\(", body, flags=re.M)
    kinds = collections.Counter(re.findall(r"kind=(k\w+)", body))
    skip = {"parameter", "constant", "get-tuple-element", "tuple", "bitcast"}
    return {
        "instructions": len([i for i in instrs if i not in skip]),
        "fusions": len(re.findall(r" fusion\(", body)),
        "kinds": dict(kinds),
        "ops": collections.Counter(i for i in instrs if i not in skip and i != "fusion"),
    }


RUNTIME = ("$", "Thunk", "while", "Pjit", "PjRt")  # trace events that are not kernels


def trace_events(run, tmp: str, calls: int = 3):
    """Summed duration [ns] and count of each trace event name over ``calls`` runs of
    ``run`` (XLA_FLAGS must hold ``--xla_cpu_enable_xprof_traceme=true``)."""
    import jax

    jax.profiler.start_trace(tmp)
    for _ in range(calls):
        run()
    jax.profiler.stop_trace()
    pd = jax.profiler.ProfileData.from_file(glob.glob(f"{tmp}/**/*.xplane.pb", recursive=True)[-1])
    tot, cnt = collections.Counter(), collections.Counter()
    for plane in pd.planes:
        for line in plane.lines:
            for ev in line.events:
                tot[ev.name] += ev.duration_ns
                cnt[ev.name] += 1
    return tot, cnt


def trace_summary(run, steps: int, tmp: str) -> tuple[int, float, list]:
    tot, cnt = trace_events(run, tmp)
    calls = 3 * steps
    kernels = [k for k in tot if cnt[k] >= calls and not k.startswith(RUNTIME)]
    kernels.sort(key=lambda k: -tot[k])
    per_step = sum(tot[k] for k in kernels) / calls / 1e3
    return len(kernels), per_step, [(k, tot[k] / calls / 1e3, cnt[k] // calls) for k in kernels]


def _loop(run, seconds: float) -> int:
    import time

    run()  # compile before the profiler attaches
    print(f"ready, pid {os.getpid()}", flush=True)
    t0, calls = time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        run()
        calls += 1
    print(f"{calls} calls of evaluate in {time.perf_counter() - t0:.1f} s")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--steps", type=int, default=128, help="flight length in 5 ms steps")
    p.add_argument("--top", type=int, default=12)
    p.add_argument(
        "--loop", type=float, default=0.0,
        help="compile, print the pid, then only call evaluate for this many seconds, for a "
             "sampling profiler to attach to (perf record -g -p PID; no HLO, no trace)",
    )  # fmt: skip
    args = p.parse_args(argv)
    if args.batch < 1 or args.steps < 1:
        print("profile_step: --batch and --steps must be >= 1", file=sys.stderr)
        return 2
    flags = os.environ.get("XLA_FLAGS", "")
    if "xprof_traceme" not in flags and not args.loop:  # must be set before JAX starts its backend
        os.environ["XLA_FLAGS"] = f"{flags} --xla_cpu_enable_xprof_traceme=true".strip()
    import jax
    import jax.numpy as jnp

    import jaxquad as jq
    from jaxquad._evaluate import lower

    cfg = jq.Config(duration=args.steps * 0.005)
    g = jq.Gains.paper(jnp.float32)
    w = jq.wind_batch([5.0], range(args.batch), turbulence=0.2)
    if args.loop:
        return _loop(lambda: jax.block_until_ready(jq.evaluate(g, cfg, w).ise), args.loop)
    hlo = lower(g, cfg, w).compile().as_text()
    h = hlo_summary(hlo)
    print(f"jaxquad {jq.__file__}, {jax.device_count()} device(s), batch {args.batch}, float32")
    print(f"inner scan body (one RK4 step): {h['instructions']} HLO instructions, "
          f"{h['fusions']} fused kernels {h['kinds']}")  # fmt: skip
    print("  unfused ops: " + ", ".join(f"{k} {v}" for k, v in h["ops"].most_common()))

    def run():
        jax.block_until_ready(jq.evaluate(g, cfg, w).ise)

    run()
    with tempfile.TemporaryDirectory() as tmp:
        n, per_step, top = trace_summary(run, cfg.n_steps, tmp)
    print(f"profiler: {n} kernels per step, {per_step:.1f} us per step in kernels "
          f"(trace overhead included)")  # fmt: skip
    for name, us, times in top[: args.top]:
        print(f"  {us:8.2f} us/step  x{times}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
