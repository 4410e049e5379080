"""CPU devices: one JAX device per core, chosen by the application, never on import."""

from __future__ import annotations

import os


def use_cpu_cores(n: int | None = None) -> int:
    """Expose CPU cores as JAX CPU devices, so :func:`jaxquad.evaluate` shards across them.

    XLA runs one device's kernels on one core. Call it before JAX's first computation, as
    the ``jaxquad`` command does; afterwards JAX keeps the devices it has. An
    ``XLA_FLAGS`` setting of ``--xla_force_host_platform_device_count`` wins.

    Args:
        n: the number of devices (default: ``JAXQUAD_CPU_DEVICES``, else every usable
            core).

    Returns:
        The number of CPU devices requested, or, when JAX has already initialised its
        backends, the number it keeps.

    Raises:
        ValueError: for ``n`` < 1.
    """
    import jax

    from jaxquad._io import usable_cores

    if n is None:
        n = int(os.environ.get("JAXQUAD_CPU_DEVICES", usable_cores()))
    if n < 1:
        raise ValueError(f"use_cpu_cores: n must be >= 1, got {n}")
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return n
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # JAX has already initialised its backends: keep its devices
        return len(jax.devices("cpu"))
    return n
