"""jaxquad's benchmarks, run from a checkout (not installed): ``python -m benchmarks
SUBCOMMAND`` (:mod:`benchmarks.__main__` lists them). One module per subcommand
(``throughput``, ``jax_peers``, ``profile``, ``digest``, ``gpu``), ``_util`` for what they
share, and :mod:`benchmarks.peers`, the other tools' versions of jaxquad's loop.
"""
