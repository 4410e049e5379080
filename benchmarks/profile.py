"""``python -m benchmarks profile``: what the compiled step spends its time on.

From the optimised HLO of what ``jaxquad.evaluate`` runs (``jaxquad.lower``, the
documented seam), or with ``--job flight`` of the flight tuning job's objective (both
laws, its two training paths, its 45 ms training delay, randomised plants; its population
version on a GA population, and ``jax.value_and_grad`` of its one-genome version): the
kernels launched per step (every loop body counted times its trip count; for the job,
summed over its rollouts), and for each loop what one iteration launches, by kind (a
fusion is named by the instruction at its root), marked where it runs once per step (its
trip count times its parents' is ``--steps``, up to a whole block): the forward scan's body
is one RK4 step; a gradient adds the backward pass's. XLA:CPU runs each fusion and each
unfused instruction as a kernel of its own, one after another. Then, from JAX's profiler
(XLA:CPU's trace events, ``--xla_cpu_enable_xprof_traceme``, set before JAX starts), the
time per step of each kernel kind: the events add their own overhead, so these times rank
kernels, they do not measure throughput (``throughput`` does).
"""

from __future__ import annotations

import collections
import functools
import glob
import re
import tempfile

FREE = {"parameter", "constant", "get-tuple-element", "tuple", "bitcast", "after-all",
        "partition-id", "replica-id", "opt-barrier"}  # fmt: skip
CONTROL = {"while", "conditional", "call"}
RUNTIME = ("$", "Thunk", "while", "Pjit", "PjRt")  # trace events that are not kernels


def _opcode(line: str) -> str | None:
    """The opcode of ``%x = SHAPE opcode(...)`` (SHAPE may be a tuple with spaces)."""
    m = re.match(r"\s*(?:ROOT )?%\S+ = ", line)
    if not m:
        return None
    rest = line[m.end() :]
    if rest.startswith("("):
        depth = 0
        for i, ch in enumerate(rest):
            depth += {"(": 1, ")": -1}.get(ch, 0)
            if depth == 0:
                rest = rest[i + 1 :]
                break
    else:
        rest = rest.split(" ", 1)[1] if " " in rest else ""
    op = re.match(r"\s*([\w-]+)\(", rest)
    return op.group(1) if op else None


def computations(hlo: str) -> tuple[dict, str]:
    """({name: instruction lines}, entry name) of an HLO module's text."""
    comps, entry, name = {}, None, None
    for line in hlo.splitlines():
        head = re.match(r"(ENTRY )?%([\w.-]+) ", line)
        if head and line.rstrip().endswith("{"):
            name = head.group(2)
            comps[name] = []
            entry = name if head.group(1) else entry
        elif name is not None and line.startswith(" "):
            comps[name].append(line)
    if entry is None:
        raise ValueError("HLO text without an ENTRY computation")
    return comps, entry


def _while(line: str) -> tuple[str, str, int | None]:
    body = re.search(r"body=%([\w.-]+)", line).group(1)
    cond = re.search(r"condition=%([\w.-]+)", line).group(1)
    trip = re.search(r'known_trip_count":\{"n":"(\d+)"', line)
    return body, cond, int(trip.group(1)) if trip else None


def kernels_per_call(hlo: str, unknown_trip=(1,)) -> int:
    """Kernels one call launches, loop bodies times their trip counts (a loop XLA knows no
    count for, inside d such loops, runs ``unknown_trip[d]`` times; the last entry for
    deeper ones), the largest branch of a conditional."""
    comps, entry = computations(hlo)
    trips = (unknown_trip,) if isinstance(unknown_trip, int) else tuple(unknown_trip)

    @functools.cache
    def count(name: str, depth: int = 0) -> int:
        kernels = 0
        for line in comps[name]:
            op = _opcode(line)
            if op is None or op in FREE:
                continue
            if op not in CONTROL:
                kernels += 1
            elif op == "while":
                body, cond, trip = _while(line)
                n = trip if trip is not None else trips[min(depth, len(trips) - 1)]
                inner = depth if trip is not None else depth + 1
                kernels += n * count(body, inner) + (n + 1) * count(cond, inner)
            else:
                called = [n for n in _called(line) if n in comps]
                kernels += max((count(n, depth) for n in called), default=0)
        return kernels

    return count(entry)


def _called(line: str) -> list[str]:
    """The computations a ``call`` or ``conditional`` line runs."""
    attrs = re.findall(r"(?:to_apply|branch_computations|true_computation|"
                       r"false_computation)=(\{[^}]*\}|%[\w.-]+)", line)  # fmt: skip
    return [n for a in attrs for n in re.findall(r"%([\w.-]+)", a)]


def loops(hlo: str) -> list[tuple]:
    """[(trip count or None, runs per call, {kernel kind: count} of one iteration of its
    body)] for every while loop reached from the entry (runs: the trip counts of the loop
    and of the loops around it multiplied, an unknown one counted 1)."""
    comps, entry = computations(hlo)
    out = []

    def walk(name: str, runs: int) -> None:
        for line in comps[name]:
            op = _opcode(line)
            if op in ("call", "conditional"):
                for c in (c for c in _called(line) if c in comps):
                    walk(c, runs)
            if op != "while":
                continue
            body, _, trip = _while(line)
            hist = collections.Counter()
            for inner in comps[body]:
                kind = _opcode(inner)
                if kind is None or kind in FREE or kind in CONTROL:
                    continue
                if kind == "fusion":
                    called = re.search(r"calls=%([\w.-]+)", inner).group(1)
                    root = [x for x in comps.get(called, []) if x.lstrip().startswith("ROOT")]
                    kind = f"fusion:{_opcode(root[0]) if root else '?'}"
                hist[kind] += 1
            out.append((trip, runs * (trip or 1), hist))
            walk(body, runs * (trip or 1))

    walk(entry, 1)
    return out


def trace_kinds(run, calls: int = 3) -> dict:
    """{kernel kind: [summed ns, count]} over ``calls`` runs of ``run`` under the profiler
    (a kind is a kernel's name without its numeric suffix)."""
    import jax

    with tempfile.TemporaryDirectory() as tmp:
        jax.profiler.start_trace(tmp)
        for _ in range(calls):
            run()
        jax.profiler.stop_trace()
        files = glob.glob(f"{tmp}/**/*.xplane.pb", recursive=True)
        data = jax.profiler.ProfileData.from_file(files[-1])
        kinds = collections.defaultdict(lambda: [0, 0])
        for plane in data.planes:
            for line in plane.lines:
                for ev in line.events:
                    if ev.name.startswith(RUNTIME) or " " in ev.name or "::" in ev.name:
                        continue  # the runtime's events, not kernels
                    kind = kinds[re.sub(r"(\.\d+)+$", "", ev.name)]
                    kind[0] += ev.duration_ns
                    kind[1] += 1
    return dict(kinds)


def _programs(args):
    """(what, n_steps, [(name, compiled, no-argument call)]): the forward pass and, with
    ``--grad``, the gradient, of the chosen loop or of the tuning job's objective."""
    import jax

    import jaxquad as jq
    from benchmarks._util import bench_winds, flight_job, gains_for

    lower = getattr(jq, "lower", None)
    if lower is None:  # a revision before jaxquad.lower: the public function, jitted whole

        def lower(gains, cfg, winds):
            return jax.jit(jq.evaluate).lower(gains, cfg, winds)

    if args.job:
        job, single, population, genomes = flight_job(args.steps * 0.005)
        progs = [("population objective", population, genomes)]
        if args.grad:
            progs.append(("value_and_grad(single)", jax.value_and_grad(single), genomes[0]))
        with job.precision():
            out = [(name, jax.jit(fn).lower(x).compile(), x) for name, fn, x in progs]
        out = [(name, c, lambda c=c, x=x: jax.block_until_ready(c(x))) for name, c, x in out]
        return f"job {job.name!r} ({job.dtype}, {len(job.laws)} laws)", job.config.n_steps, out
    if args.scenario == "paper":
        cfg = jq.Config(law=args.law, duration=args.steps * 0.005)
    else:
        cfg = jq.Config.flight(plant=args.plant, law=args.law, duration=args.steps * 0.005)
    gains, winds = gains_for(args.law, args.dtype), bench_winds(args.batch)
    out = [("forward", lower(gains, cfg, winds).compile(),
            lambda: jax.block_until_ready(jq.evaluate(gains, cfg, winds)))]  # fmt: skip
    if args.grad:
        loss = jax.jit(jax.grad(lambda g: jq.evaluate(g, cfg, winds).ise.mean()))
        g = loss.lower(gains).compile()
        out.append(("grad of the mean ISE", g, lambda: jax.block_until_ready(g(gains))))
    plant = f" {args.plant}" if args.scenario == "flight" else ""
    return (
        f"{args.scenario}{plant} law {args.law}, batch {args.batch}, {args.dtype}",
        cfg.n_steps,
        out,
    )


def run(args) -> int:
    import jax

    what, n_steps, progs = _programs(args)
    print(
        f"profile: {what}, {n_steps} steps, {jax.device_count()} device(s), jax {jax.__version__}"
    )
    for name, compiled, call in progs:
        hlo, mem = compiled.as_text(), compiled.memory_analysis()
        io = (mem.argument_size_in_bytes + mem.output_size_in_bytes) / 1e6
        print(
            f"{name}: {kernels_per_call(hlo, n_steps) / n_steps:.0f} kernels per step; XLA "
            f"temp {mem.temp_size_in_bytes / 1e6:.1f} MB, arguments+outputs {io:.1f} MB"
        )
        same = collections.Counter(
            (trip, runs, sum(h.values()), ", ".join(f"{v} {k}" for k, v in h.most_common(args.top)))
            for trip, runs, h in loops(hlo)
            if sum(h.values()) >= 20  # the gust draw's small loops aside
        )
        for (trip, runs, n, kinds), times in same.items():
            step = " (once per step)" if trip and 0 <= runs - n_steps < trip else ""
            where = f", {times} such loops" if times > 1 else ""
            print(f"  loop x{trip or '?'} (runs {runs} times per call{where}): {n} kernels per "
                  f"iteration{step}\n    {kinds}")  # fmt: skip
        if args.trace:
            call()
            kinds = trace_kinds(call)
            steps, total = 3 * n_steps, sum(ns for ns, _ in kinds.values())
            print(f"  trace: {total / steps / 1e3:.1f} us per step in kernels, "
                  f"{sum(n for _, n in kinds.values()) / steps:.0f} kernels per step "
                  "(trace overhead included)")  # fmt: skip
            for kind, (ns, n) in sorted(kinds.items(), key=lambda kv: -kv[1][0])[: args.top]:
                print(f"    {ns / steps / 1e3:8.2f} us/step ({100 * ns / max(total, 1):4.1f}%) "
                      f"{n / steps:6.1f} per step  {kind}")  # fmt: skip
    return 0
