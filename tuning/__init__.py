"""The bundled tuning jobs, installed as the package data ``jaxquad.jobs``:
``jaxquad tune NAME`` runs ``NAME.toml`` from here (docs/tuning.md lists them)."""
