"""The benchmark's record: the bench.json dict, written again (atomically) after every
section, so an interrupted run leaves what it measured."""

from __future__ import annotations

import dataclasses
import datetime
import os
import statistics
import time

from benchmarks._flights import DIRECTION, SPEEDS, TURBULENCE, gains_for, peer_gains
from benchmarks._timing import log
from jaxquad import _io

SCHEMA_VERSION = 2
NOTES = [
    "steps_per_s = batch * n_steps / median wall seconds of the timed calls",
    "jaxquad: one warm-up call (trace + compile + run), then `repeats` timed calls of "
    "jaxquad.evaluate; compile_s = warm-up seconds - median",
    "peers run on the wind grid jaxquad flies (jaxquad.wind_grid, float64; the numba peer "
    "also in float32); NumPy and numba are timed on the same batches, solve_ivp per rollout "
    "at batch 1; 'numba' is the fast peer (SIMD across flights; it gets the grid time-major, "
    "(N + 1, 3, B), converted before timing), 'numba-scalar' the naive one",
    "ratio = jaxquad steps_per_s / peer steps_per_s (> 1: jaxquad faster), against the "
    "peer's row of the same dtype where it has one, else its float64 row",
    "gradient memory: XLA memory_analysis() of the compiled function "
    "(temp + argument + output - alias bytes), not process RSS",
]


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("scipy", "numba"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    import numba

    out["numba_threads"] = int(numba.config.NUMBA_NUM_THREADS)
    out["JAX_PLATFORMS"] = os.environ.get("JAX_PLATFORMS")
    return out


def _loadavg():
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def _settings_json(s, configs) -> dict:
    import jaxquad as jq

    d = dataclasses.asdict(s)
    cfg = next(iter(configs.values()))
    d.update(
        n_steps=cfg.n_steps, plant=cfg.plant, wind_coupling=cfg.wind_coupling, path=cfg.path,
        ii_form=cfg.ii_form,
        wind={"mean_speeds_cycle": list(SPEEDS), "direction": DIRECTION,
              "intensity_h": TURBULENCE, "intensity_v": TURBULENCE / 2,
              "seeds": "flight i has gust seed i"},
        gains={f"law{law}": dict(zip(jq.Gains._fields, peer_gains(gains_for(law, s.law2_gains)),
                                     strict=True)) for law in s.laws},
    )  # fmt: skip
    return d


class Record:
    """The bench.json being built: ``data``, the failures, the log and the file."""

    def __init__(self, s, configs):
        self.s, self.t0, self.failed = s, time.perf_counter(), []
        self.data = {
            "schema": SCHEMA_VERSION,
            "complete": False,
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "command": ["python -m benchmarks.bench", *s.argv],
            "machine": {**_io.machine_info(), **_versions()},
            "load_average_start": _loadavg(),
            "settings": _settings_json(s, configs),
            "agreement": {},
            "forward": [],
            "ratios": [],
            "float32_accuracy": [],
            "gradient": [],
            "ga_generation": None,
            "scaling": {
                "alternated": [],
                "batch": [],
                "duration": [],
                "one_device": [],
                "single": [],
                "cli": None,
            },  # fmt: skip
            "skipped": [],
            "notes": NOTES,
        }

    def log(self, msg: str) -> None:
        log(msg, self.t0)

    def save(self) -> None:
        self.data["elapsed_s"] = time.perf_counter() - self.t0
        self.data["failed"] = list(self.failed)
        _io.write_json(self.s.out, self.data, allow_nan=True, indent=1)

    def skip(self, what: str, why: str) -> None:
        self.data["skipped"].append({"what": what, "why": why})
        self.log(f"skip {what}: {why}")

    def finish(self) -> dict:
        self.data["load_average_end"] = _loadavg()
        self.data["max_rss_mb"] = _maxrss_mb()
        self.data["complete"] = True
        self.save()
        return self.data

    def forward_row(self, impl, law, dtype, batch, n_steps, first, times, extra=None) -> dict:
        """Append (and log) one throughput row of ``data["forward"]``."""
        med = statistics.median(times)
        row = {
            "impl": impl, "law": law, "dtype": dtype, "batch": batch, "n_steps": n_steps,
            "repeats": len(times), "median_s": med, "min_s": min(times), "max_s": max(times),
            "times_s": times, "steps_per_s": batch * n_steps / med, "first_call_s": first,
            "compile_s": None if first is None else max(first - med, 0.0), **(extra or {}),
        }  # fmt: skip
        self.data["forward"].append(row)
        compile_note = "" if first is None else f", compile {row['compile_s']:.2f} s"
        self.log(
            f"{impl:12s} law {law} {dtype} B={batch:<6d} {row['steps_per_s'] / 1e6:8.3f} M "
            f"steps/s (median {med:.3g} s of {len(times)}){compile_note}"
        )
        return row


def _maxrss_mb():
    try:
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    except (ImportError, OSError):
        return None
