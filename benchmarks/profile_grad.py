"""Where the gradient's kernels go: the compiled forward pass and ``jax.grad`` of the
batch-mean ISE, their kernels per step, and, for each loop of the compiled program, what
one iteration of its body launches (docs/performance.md, "The gradient and the GA").

    python -m benchmarks.profile_grad [--batch 1024] [--devices 2] [--dtype float32]
        [--top 8] [--trace [--trace-steps 256]]

Counts only, from the optimised HLO (``benchmarks._hlo``): nothing is timed, so the figures
do not depend on the machine's load. A fusion is named by the instruction at its root
(``fusion:pad`` is a fused kernel whose result is a ``pad``); loops are listed with their
trip count (the 64-step noise block inside the 94 blocks of a 30 s flight); a loop body
with 20 or more copies also lists the shapes they copy.

``--trace`` then times the gradient's kernels with JAX's profiler (XLA:CPU's trace events,
``--xla_cpu_enable_xprof_traceme``) on ``--trace-steps``-step flights, and prints the time
per step of each kernel kind (a kernel's name without its numeric suffix) and its share.
The trace events add their own overhead, so these times are for ranking only.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import sys
import tempfile


def _body_histogram(comps, body):
    """Kernel kinds one iteration of a loop body launches (its nested loops not opened)."""
    from benchmarks._hlo import FREE, _opcode

    hist, copies = collections.Counter(), collections.Counter()
    for line in comps[body]:
        op = _opcode(line)
        if op is None or op in FREE:
            continue
        if op == "copy":
            copies[re.search(r"= (\w+\[[\d,]*\])", line).group(1)] += 1
        if op == "fusion":
            called = re.search(r"calls=%([\w.-]+)", line).group(1)
            root = [x for x in comps.get(called, []) if x.lstrip().startswith("ROOT")]
            op = f"fusion:{_opcode(root[0]) if root else '?'}"
        hist[op] += 1
    return hist, copies


def loops(hlo: str):
    """``[(trip count or None, body name, kernel kinds, copied shapes)]`` (Counters) for
    every while loop of the program."""
    from benchmarks._hlo import _opcode, computations, while_parts

    comps, _ = computations(hlo)
    out = []
    for lines in comps.values():
        for line in lines:
            if _opcode(line) == "while":
                body, _, trip = while_parts(line)
                out.append((trip, body, *_body_histogram(comps, body)))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.profile_grad", description=__doc__)
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--devices", type=int, default=2)
    p.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    p.add_argument("--top", type=int, default=8, help="kernel kinds shown per loop body")
    p.add_argument("--trace", action="store_true", help="also time the kernels (profiler)")
    p.add_argument("--trace-steps", type=int, default=256)
    args = p.parse_args(argv)
    if min(args.batch, args.devices, args.top, args.trace_steps) < 1:
        print(
            "profile_grad: --batch, --devices, --top and --trace-steps must be >= 1",
            file=sys.stderr,
        )
        return 2
    if args.trace:  # before JAX starts its backend
        flags = os.environ.get("XLA_FLAGS", "")
        os.environ["XLA_FLAGS"] = f"{flags} --xla_cpu_enable_xprof_traceme=true".strip()
    import jaxquad as jq

    jq.use_cpu_cores(args.devices)
    import jax
    import numpy as np

    from benchmarks._flights import bench_winds, gains_for
    from benchmarks._hlo import kernels_per_step

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    config = jq.Config(law=1)
    winds = bench_winds(args.batch)
    gains = gains_for(1, dtype=np.dtype(args.dtype))

    def loss_for(cfg):
        return lambda g: jq.evaluate(g, cfg, winds).ise.mean()

    loss = loss_for(config)

    print(f"jax {jax.__version__}, {len(jax.devices())} devices, batch {args.batch}, {args.dtype}")
    for name, fn in (("forward", loss), ("grad", jax.grad(loss))):
        compiled = jax.jit(fn).lower(gains).compile()
        per_step = kernels_per_step(compiled, config.n_steps)["kernels_per_step"]
        mem = compiled.memory_analysis()
        print(
            f"{name}: {per_step:.0f} kernels per step, "
            f"XLA temp {mem.temp_size_in_bytes / 1e6:.0f} MB"
        )
        for trip, _, hist, copies in loops(compiled.as_text()):
            if sum(hist.values()) < 20:  # the gust draw's small loops
                continue
            kinds = ", ".join(f"{v} {k}" for k, v in hist.most_common(args.top))
            print(f"  loop x{trip if trip else '?'}: {sum(hist.values())} per iteration ({kinds})")
            if sum(copies.values()) >= 20:
                print("    copies: " + ", ".join(f"{v} {k}" for k, v in copies.most_common(4)))
    if args.trace:
        short = jq.Config(law=1, duration=args.trace_steps * config.dt)
        _trace(jax, loss_for(short), gains, short.n_steps, args.top)
    return 0


def _trace(jax, loss, gains, n_steps: int, top: int) -> None:
    """The gradient's kernel time per step by kernel kind, from the profiler's trace."""
    from benchmarks.profile_step import RUNTIME, trace_events

    grad = jax.jit(jax.grad(loss))
    jax.block_until_ready(grad(gains))  # compile outside the trace
    with tempfile.TemporaryDirectory() as tmp:
        tot, cnt = trace_events(lambda: jax.block_until_ready(grad(gains)), tmp)
    kinds = collections.defaultdict(lambda: [0, 0])  # kind -> [ns, count]
    for name, ns in tot.items():
        if name.startswith(RUNTIME) or " " in name:
            continue
        kind = kinds[re.sub(r"(\.\d+)+$", "", name)]
        kind[0] += ns
        kind[1] += cnt[name]
    steps = 3 * n_steps
    total = sum(ns for ns, _ in kinds.values())
    print(
        f"trace, grad of {n_steps}-step flights: {total / steps / 1e3:.0f} us per step in "
        f"kernels, {sum(c for _, c in kinds.values()) / steps:.0f} kernels per step "
        "(trace overhead included)"
    )
    for kind, (ns, c) in sorted(kinds.items(), key=lambda kv: -kv[1][0])[:top]:
        print(
            f"  {ns / steps / 1e3:7.1f} us/step ({100 * ns / total:4.1f}%)  "
            f"{c / steps:6.1f} per step  {kind}"
        )


if __name__ == "__main__":
    sys.exit(main())
