"""Where the gradient's kernels go: the compiled forward pass and ``jax.grad`` of the
batch-mean ISE, their kernels per step, and, for each loop of the compiled program, what
one iteration of its body launches (docs/performance.md, "The gradient and the GA").

    python -m benchmarks.profile_grad [--batch 1024] [--devices 2] [--dtype float32]
        [--top 8]

Counts only, from the optimised HLO (``benchmarks._hlo``): nothing is timed, so the figures
do not depend on the machine's load. A fusion is named by the instruction at its root
(``fusion:pad`` is a fused kernel whose result is a ``pad``); loops are listed with their
trip count (the 64-step noise block inside the 94 blocks of a 30 s flight).
"""

from __future__ import annotations

import argparse
import collections
import re
import sys


def _body_histogram(comps, body):
    """Kernel kinds one iteration of a loop body launches (its nested loops not opened)."""
    from benchmarks._hlo import FREE, _opcode

    hist = collections.Counter()
    for line in comps[body]:
        op = _opcode(line)
        if op is None or op in FREE:
            continue
        if op == "fusion":
            called = re.search(r"calls=%([\w.-]+)", line).group(1)
            root = [x for x in comps.get(called, []) if x.lstrip().startswith("ROOT")]
            op = f"fusion:{_opcode(root[0]) if root else '?'}"
        hist[op] += 1
    return hist


def loops(hlo: str):
    """``[(trip count or None, body name, Counter)]`` for every while loop of the program."""
    from benchmarks._hlo import _opcode, computations, while_parts

    comps, _ = computations(hlo)
    out = []
    for lines in comps.values():
        for line in lines:
            if _opcode(line) == "while":
                body, _, trip = while_parts(line)
                out.append((trip, body, _body_histogram(comps, body)))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.profile_grad", description=__doc__)
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--devices", type=int, default=2)
    p.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    p.add_argument("--top", type=int, default=8, help="kernel kinds shown per loop body")
    args = p.parse_args(argv)
    if min(args.batch, args.devices, args.top) < 1:
        print("profile_grad: --batch, --devices and --top must be >= 1", file=sys.stderr)
        return 2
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

    def loss(g):
        return jq.evaluate(g, config, winds).ise.mean()

    print(f"jax {jax.__version__}, {len(jax.devices())} devices, batch {args.batch}, {args.dtype}")
    for name, fn in (("forward", loss), ("grad", jax.grad(loss))):
        compiled = jax.jit(fn).lower(gains).compile()
        per_step = kernels_per_step(compiled, config.n_steps)["kernels_per_step"]
        mem = compiled.memory_analysis()
        print(
            f"{name}: {per_step:.0f} kernels per step, "
            f"XLA temp {mem.temp_size_in_bytes / 1e6:.0f} MB"
        )
        for trip, _, hist in loops(compiled.as_text()):
            if sum(hist.values()) < 20:  # the gust draw's small loops
                continue
            kinds = ", ".join(f"{v} {k}" for k, v in hist.most_common(args.top))
            print(f"  loop x{trip if trip else '?'}: {sum(hist.values())} per iteration ({kinds})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
