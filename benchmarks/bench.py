"""The benchmark: jaxquad ``evaluate`` against NumPy, numba and SciPy peers of the same loop.

``python -m benchmarks.bench`` (from a checkout) prints a table and writes
``results/bench.json`` in one run, on one machine, for the one closed loop the peers
implement (the defaults: nonholonomic plant, along-heading wind, helix, derived I&I, 30 s at
dt = 5 ms, turbulence I_h = 0.2), law 1 and law 2:

- jaxquad ``evaluate`` (jitted) at each batch size and dtype: rollout-steps per second
  (batch x steps / wall seconds, the median of ``--repeats`` timed calls after one warm-up
  call); the compile time is the warm-up call minus that median;
- the NumPy peer (vectorised over the batch, a Python loop over the steps), the fast numba
  peer (SIMD across flights, float32 and float64), the naive scalar numba peer, and
  ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-6) per rollout at batch 1;
- before any timing, every implementation is checked against jaxquad's float64 ISE
  (:mod:`benchmarks._agreement`); one that fails is not timed and the run exits with 1;
- the ratios jaxquad / peer, the float32-vs-float64 ISE difference, ``jax.grad`` of the
  batch-mean ISE, and the seconds of one GA generation of ``tuning/paper.toml``.

Default sizes: batches 1, 64, 1024, 8192, both laws up to 1024 and law 1 alone above
(``--large-laws 1,2`` adds law 2); roughly 12-15 minutes on 2 idle cores, ``--quick`` about 2.
Timings are never asserted anywhere; they mean something only on an otherwise idle machine
(the json records the load average before and after the run). The JAX peers (diffrax,
crazyflow; the optional ``peers`` extra) have their own command, ``python -m
benchmarks.jax_peers``: they need a process per device count and crazyflow's SciPy setting.
"""

from __future__ import annotations

import sys

from benchmarks._settings import UsageError, build_parser, settings_from


def main(argv=None) -> int:
    """The command: parse, run, print the table. Exit status 0, 1 (an agreement check
    failed), 2 (bad input: one line on stderr) or 130 (interrupted)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        s = settings_from(build_parser(description=__doc__.splitlines()[0]).parse_args(argv))
    except UsageError as e:
        print(str(e), file=sys.stderr)
        return 2
    s.argv = tuple(argv)
    import jax

    import jaxquad
    from benchmarks._report import format_report
    from benchmarks._runs import run

    jax.config.update("jax_enable_x64", True)  # float64 gains need it; float32 stays float32
    jaxquad.use_cpu_cores()  # as the jaxquad command does: one JAX CPU device per core
    try:
        data = run(s)
    except KeyboardInterrupt:
        print("bench: interrupted", file=sys.stderr)
        return 130
    print(format_report(data))
    print(f"wrote {s.out}")
    if data["failed"]:
        print("bench: agreement check FAILED: " + "; ".join(data["failed"]), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
