"""Reproduce the paper's Table II and Figures 7-11 (``jaxquad reproduce``).

:func:`run` regenerates, from a tuning job's outputs (``results/tuning/paper`` by default;
the bundled ``paper`` job runs first where they are missing, or with ``retune``):

* ``table2.md`` / ``table2.json``: ISE (paper eq. 42) for W = 0, 1, 5, 10 m/s, laws 1
  and 2, mean +- std over gust seeds (default turbulence) and the turbulence-free
  (deterministic mean wind) value, for the paper's gains, the paper's gains with law 2's
  damping raised, and the tuned gains, beside the paper's Table II, for the default model
  and each model variant (:data:`VARIANTS`, docs/model.md §11; "rigid-body": roll held
  at zero, "rigid-body-lateral": the ground side-slip loop); plus the flight section (rows
  "flight": the rigid body with the side-slip loop, ``Config.flight()``;
  "flight-nonholonomic": the nonholonomic idealisation,
  ``Config.flight(plant="nonholonomic")``; each with ISE, peak pitch, peak roll,
  saturation; and "flight-robustness": the rigid body's delay margins and mass/drag
  corners, docs/model.md §7, §17-§21);
* ``fig7`` ... ``fig11``: equivalents of the paper's figures, ``ga_convergence.png``,
  ``ise_vs_wind.png``, ``rigid_body.png`` (roll held at zero diverges, the side-slip loop
  flies the same helix), ``headwind_line.png`` (full run) and ``rigid_body_flight.png``
  (one rigid-body flight under ``Config.flight()`` at W = 10 m/s, flight-tuned gains;
  skipped, and said so, without them);
* ``run.json``: what was run (command, machine, wall time, seeds, gains), the
  steady-state errors, divergence times and the paper's qualitative claims, each
  checked against the numbers (:data:`CLAIMS`).

Everything is computed in float64: :func:`run` requires ``jax_enable_x64`` (the
``jaxquad`` command turns it on; the library never does). ``quick`` is a smoke check (2
seeds, 15 s flights, fewer variants) that writes into a new temporary folder unless told
where, and never over a full reproduction.

Modules: ``_variants`` (winds, seeds, gain sets, model variants), ``_tuned`` (the tuning
outputs), ``_rows`` (flying the variants, the rows), ``_flight`` (the flight section and
its part of table2.md), ``_tables`` (table2.md), ``_claims``, ``_figures`` (every figure,
the rigid body's included), ``_envelope``, ``_run``.
"""

from jaxquad.reproduce._claims import CLAIM_KEYS, CLAIMS, check_claims
from jaxquad.reproduce._figures import FIGURES
from jaxquad.reproduce._rows import ROW_KEYS, steady_state_error, table_winds
from jaxquad.reproduce._run import DEFAULT_OUT, OUTPUTS, QUICK_PREFIX, X64_ERROR, run
from jaxquad.reproduce._tables import table_markdown
from jaxquad.reproduce._tuned import DEFAULT_FLIGHT_TUNING_DIR, DEFAULT_TUNING_DIR
from jaxquad.reproduce._variants import (
    DIRECTION,
    GAIN_SETS,
    PAPER_TABLE2,
    QUICK_DURATION,
    QUICK_VARIANTS,
    SEEDS_FULL,
    SEEDS_QUICK,
    SPEEDS,
    TURBULENCE,
    VARIANTS,
    Variant,
    damped_mu_v,
    make_gain_sets,
)

__all__ = [
    "CLAIMS",
    "CLAIM_KEYS",
    "DEFAULT_FLIGHT_TUNING_DIR",
    "DEFAULT_OUT",
    "DEFAULT_TUNING_DIR",
    "DIRECTION",
    "FIGURES",
    "GAIN_SETS",
    "OUTPUTS",
    "PAPER_TABLE2",
    "QUICK_DURATION",
    "QUICK_PREFIX",
    "QUICK_VARIANTS",
    "ROW_KEYS",
    "SEEDS_FULL",
    "SEEDS_QUICK",
    "SPEEDS",
    "TURBULENCE",
    "VARIANTS",
    "Variant",
    "X64_ERROR",
    "check_claims",
    "damped_mu_v",
    "make_gain_sets",
    "run",
    "steady_state_error",
    "table_markdown",
    "table_winds",
]
