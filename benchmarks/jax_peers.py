"""jaxquad against the JAX peers (diffrax, crazyflow), timed in turn in one process per device
count: ``python -m benchmarks.jax_peers`` (from a checkout, with the ``peers`` extra).

For each device count (``--devices``, default 1,2) and dtype group, a fresh process is
started with ``XLA_FLAGS=--xla_force_host_platform_device_count=D`` (set before JAX starts)
and ``SCIPY_ARRAY_API=1`` (crazyflow needs it before SciPy loads); it compiles every
implementation, then times them in turn for ``--rounds`` rounds (jaxquad, peer, jaxquad,
peer, ...) and takes the median of the rounds (:mod:`benchmarks._jax_peers_run`):

- float32: jaxquad ``evaluate`` on the default ``Config()`` and on ``Config.flight()``,
  diffrax RK4 on jaxquad's own field (default Config; :mod:`benchmarks.peers.diffrax_loop`),
  crazyflow's Mellinger cascade with RK4 (:mod:`benchmarks.peers.crazyflow_loop`);
- float64: jaxquad on the default Config, diffrax RK4 and adaptive Tsit5.

Every flight: the benchmark's winds (``benchmarks._flights.bench_winds``: mean 5, 1, 10,
0 m/s in turn, gusts I_h = 0.2, seed i), batch ``--batch`` (default 1024) sharded across
the devices as ``jaxquad.evaluate`` shards it, ``--duration`` s (default 30) at jaxquad's
dt = 5 ms (crazyflow at ``--crazyflow-freq`` Hz, default 200: the same step). It prints
rollout-steps per second, the ratios jaxquad / peer and the kernels per step of each
compiled program (:mod:`benchmarks._hlo`), and writes ``results/jax_peers.json``. A peer
that is not installed is skipped with a one-line note; with none installed nothing runs.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import subprocess
import sys
import tempfile

from benchmarks._settings import Parser, UsageError, _dtypes, _ints

DEFAULT_OUT = os.path.join("results", "jax_peers.json")
PEERS = ("diffrax", "crazyflow")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="python -m benchmarks.jax_peers", description=__doc__.splitlines()[0])
    a = p.add_argument
    a("--devices", default="1,2", help="JAX CPU device counts, one process each (default 1,2)")
    a("--groups", default="float32,float64", help="dtype groups (default float32,float64)")
    a("--peers", default=",".join(PEERS), help="peers to time (default diffrax,crazyflow)")
    a("--batch", type=int, default=1024, help="flights per call (default 1024)")
    a("--duration", type=float, default=30.0, help="flight length [s] (default 30)")
    a("--rounds", type=int, default=5, help="alternated rounds (default 5)")
    a("--crazyflow-freq", type=int, default=200, help="crazyflow's step rate [Hz] (200)")
    a("--rtol", type=float, default=1e-6, help="Tsit5 rtol (default 1e-6)")
    a("--atol", type=float, default=1e-9, help="Tsit5 atol (default 1e-9)")
    a("--no-hlo", dest="hlo", action="store_false", help="skip the kernel counts")
    a("--quick", action="store_true", help="smoke run: batch 16, 0.5 s flights, 2 rounds")
    a("--out", default=DEFAULT_OUT, help=f"json path (default {DEFAULT_OUT})")
    a("--worker", action="store_true", help=argparse.SUPPRESS)
    a("--group", default="float32", help=argparse.SUPPRESS)
    return p


def parse(argv):
    args = build_parser().parse_args(argv)
    if args.quick:
        args.batch, args.duration, args.rounds = 16, 0.5, 2
    args.device_counts = _ints(args.devices, "devices")
    args.group_list = _dtypes(args.groups, "groups")
    args.peers = tuple(v.strip() for v in args.peers.split(",") if v.strip())
    if any(v not in PEERS for v in args.peers):
        raise UsageError(f"--peers: accepted {', '.join(PEERS)}, got {','.join(args.peers)!r}")
    if min(args.batch, args.rounds, args.crazyflow_freq) < 1 or not args.duration > 0:
        raise UsageError("--batch, --rounds, --crazyflow-freq must be >= 1, --duration > 0")
    if any(args.batch % d for d in args.device_counts):
        raise UsageError(f"--batch {args.batch} must divide by every --devices count")
    return args


def _worker_cmd(args, devices, group, peers) -> list[str]:
    return [sys.executable, "-m", "benchmarks.jax_peers", "--worker", "--group", group,
            "--devices", str(devices), "--peers", ",".join(peers), "--batch", str(args.batch),
            "--duration", repr(args.duration), "--rounds", str(args.rounds),
            "--crazyflow-freq", str(args.crazyflow_freq), "--rtol", repr(args.rtol),
            "--atol", repr(args.atol)] + ([] if args.hlo else ["--no-hlo"])  # fmt: skip


def _run_worker(args, devices, group, peers) -> dict:
    """One worker process; it runs in a temporary folder (MuJoCo writes MUJOCO_LOG.TXT
    into the working folder) with this checkout on its path."""
    path = os.pathsep.join(p for p in (ROOT, os.environ.get("PYTHONPATH")) if p)
    env = {**os.environ, "SCIPY_ARRAY_API": "1", "PYTHONPATH": path,
           "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}"}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(_worker_cmd(args, devices, group, peers), env=env, cwd=tmp,
                              stdout=subprocess.PIPE, text=True)  # fmt: skip
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        return {"devices": devices, "group": group, "failed": f"worker exit {proc.returncode}"}
    return json.loads(lines[-1])


def format_report(data) -> str:
    """The table: one line per implementation and device count, then the ratios."""
    s = data["settings"]
    lines = [f"jax peers: {data['machine']}, batch {s['batch']}, {s['duration']:g} s flights, "
             f"median of {s['rounds']} alternated rounds"]  # fmt: skip
    lines += [f"  skipped: {n}" for n in data["notes"]]
    for part in data["runs"]:
        if "failed" in part:
            lines.append(f"{part['devices']} device(s) {part['group']}: FAILED ({part['failed']})")
            continue
        load = f"{part['load_average_before']} -> {part['load_average_after']}"
        lines.append(f"{part['devices']} device(s), {part['group']} (load {load}):")
        for r in part["rows"]:
            hlo = r.get("hlo")
            k = f"{hlo['kernels_per_step']:6.0f}" if hlo else f"{'-':>6s}"
            lines.append(f"  {r['impl']:15s} {r['steps_per_s'] / 1e6:8.3f} M steps/s "
                         f"(dt {r['dt'] * 1e3:g} ms, kernels/step {k})  {r['what']}")  # fmt: skip
        for q in part["ratios"]:
            rounds = ", ".join(f"{v:.2f}" for v in q["ratio_per_round"])
            lines.append(f"  {q['jaxquad']} / {q['peer']} = {q['ratio_median']:.2f}x "
                         f"(flight s per wall s; rounds {rounds})")  # fmt: skip
        for name, c in part.get("checks", {}).items():
            lines.append(f"  check {name}: {json.dumps(c)}")
    return "\n".join(lines)


def main(argv=None) -> int:
    """Exit status 0, 1 (a worker failed) or 2 (bad input: one line on stderr)."""
    try:
        args = parse(sys.argv[1:] if argv is None else list(argv))
    except UsageError as e:
        print("jax_peers: " + str(e).removeprefix("bench: "), file=sys.stderr)
        return 2
    if args.worker:
        from benchmarks import _jax_peers_run

        return _jax_peers_run.main(args)
    peers = [p for p in args.peers if importlib.util.find_spec(p) is not None]
    notes = [f"{p} not installed (pip install -e '.[peers]')" for p in args.peers if p not in peers]
    for n in notes:
        print(f"jax_peers: skip {n}", file=sys.stderr)
    if not peers:
        print("jax_peers: no JAX peer installed; nothing to time", file=sys.stderr)
        return 0
    from jaxquad._io import _cpu_model, usable_cores, write_json

    data = {"command": ["python -m benchmarks.jax_peers", *(argv or sys.argv[1:])],
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "machine": f"{usable_cores()}-core {_cpu_model()}", "notes": notes,
            "settings": {k: v for k, v in vars(args).items() if k not in ("worker", "group")},
            "versions": _versions(), "runs": []}  # fmt: skip
    for devices in args.device_counts:
        for group in args.group_list:
            data["runs"].append(_run_worker(args, devices, group, peers))
            write_json(args.out, data, allow_nan=True, indent=1)
    print(format_report(data))
    print(f"wrote {args.out}")
    return 1 if any("failed" in r for r in data["runs"]) else 0


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("jax", "jaxlib", "diffrax", "equinox", "crazyflow", "mujoco"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


if __name__ == "__main__":
    sys.exit(main())
