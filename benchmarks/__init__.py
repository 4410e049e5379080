"""jaxquad's benchmark, run from a checkout (it is not part of the installed package):

    python -m benchmarks.bench [--quick] [--out FILE]      # the benchmark -> results/bench.json
    python -m benchmarks.numba_speed [--batch 1024]        # the fast numba peer's steps/s
    python benchmarks/throughput.py                        # jaxquad alone (any revision)
    python -m benchmarks.jax_peers                         # against diffrax and crazyflow

:mod:`benchmarks.peers` re-implements the default closed loop in NumPy, numba and SciPy (the
competitors, and the tests' cross-check of the core). The harness: ``_settings`` (command
line), ``_flights`` (gains, winds, wind grids), ``_agreement`` (the checks before timing),
``_runs`` (the timed runs), ``_extras`` (gradient, GA generation), ``_record`` (bench.json),
``_report`` (the table). Needs the ``bench`` extra: ``pip install -e '.[test,bench]'``.
The JAX peers (``peers/diffrax_loop.py``, ``peers/crazyflow_loop.py``) are optional, in the
``peers`` extra, and timed by ``jax_peers`` (``_jax_peers_run``: one worker process per
device count; ``_hlo``: kernels per step from the compiled HLO).
"""
