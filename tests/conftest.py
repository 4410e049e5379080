"""Numerical tests run in float64 (the library itself never flips x64).

No persistent compilation cache: on jax/jaxlib 0.10.1 a worker segfaulted, now and then,
inside XLA:CPU's ``deserialize_executable`` while reading an entry another worker had
written (seen twice in ~1000 reads: in CI and here). Each worker compiles its own loops,
and CLI subprocesses run with ``JAXQUAD_COMPILE_CACHE=0`` unless a test sets a cache of its
own.
"""

import os

os.environ.setdefault("JAXQUAD_COMPILE_CACHE", "0")  # inherited by CLI subprocesses

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
