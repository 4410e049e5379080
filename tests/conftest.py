"""Numerical tests run in float64 (the library itself never flips x64)."""

import jax

jax.config.update("jax_enable_x64", True)
