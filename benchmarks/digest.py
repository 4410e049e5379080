"""``python -m benchmarks digest``: fingerprints of jaxquad's results, to compare revisions.

For float32 and float64 it prints a SHA-256 prefix of the ISE of ``--batch`` of the
benchmark's flights (:func:`benchmarks._util.bench_winds`; law 1 with the paper's gains,
law 2 with mu_v = 3) on each case of :data:`CASES`, and the gradient of the batch-mean ISE
over 5 s flights of ``Config(law=1)``. ``--save FILE.npz`` stores the arrays;
``--compare FILE.npz`` prints, per case, "bitwise equal" or the largest relative difference
(``--rtol R``: exit 1 if a case differs by more); ``--cases`` and ``--dtypes`` pick some.
``--flight-set FIELD=VALUE`` (repeatable) overrides a field of the flight cases' preset,
e.g. to fly an older revision's preset on this one (``law2_integral=paper``).
It uses only jaxquad's public API, so it runs on other revisions too (a case a revision
cannot build is reported as such): ``PYTHONPATH=<worktree>/src python -m benchmarks digest
--save a.npz``, then ``python -m benchmarks digest --compare a.npz`` for this one. It flies
on JAX's default one CPU device (how a batch is split can change a flight's last bits).
"""

from __future__ import annotations

import hashlib
import json
import sys

import numpy as np

CASES = {  # name -> (Config constructor, keyword arguments)
    "paper-law1": ("Config", {"law": 1}),
    "paper-law2": ("Config", {"law": 2}),
    "flight-rigid-law1": ("flight", {"law": 1}),
    "flight-rigid-law2": ("flight", {"law": 2}),
    "flight-rigid-law2-figure8": ("flight", {"law": 2, "path": "figure8"}),  # chi_ref_ddot != 0
    "flight-nonholonomic-law1": ("flight", {"plant": "nonholonomic", "law": 1}),
    "flight-nonholonomic-law2": ("flight", {"plant": "nonholonomic", "law": 2}),
}
GRAD_SECONDS = 5.0
DTYPES = ("float32", "float64")


def compute(
    batch: int, duration: float, cases=(*CASES, "grad"), dtypes=DTYPES, flight_set=None
) -> dict:
    """{"<dtype>.<case>": ISE array, "<dtype>.grad": gradient (6,)}, printed as computed;
    ``flight_set`` ({field: value}) overrides fields of the flight cases' preset."""
    import jax

    import jaxquad as jq
    from benchmarks._util import bench_winds, gains_for

    jax.config.update("jax_enable_x64", True)
    winds, out = bench_winds(batch), {}
    for dtype in dtypes:
        for name, (ctor, kw) in ((n, CASES[n]) for n in cases if n in CASES):
            key = f"{dtype}.{name}"
            try:
                make = jq.Config if ctor == "Config" else jq.Config.flight
                extra = {} if ctor == "Config" else dict(flight_set or {})
                cfg = make(**kw, **extra, duration=duration)
                ise = jq.evaluate(gains_for(cfg.law, dtype), cfg, winds).ise
            except (TypeError, ValueError, AttributeError) as e:  # an older revision
                print(f"{key:32s} not built by this revision ({type(e).__name__}: {e})")
                continue
            out[key] = np.asarray(ise)
            print(f"{key:32s} ISE sha256 {hashlib.sha256(out[key].tobytes()).hexdigest()[:16]}")
        if "grad" not in cases:
            continue
        cfg = jq.Config(law=1, duration=min(GRAD_SECONDS, duration))
        grad = jax.grad(lambda g, c=cfg: jq.evaluate(g, c, winds).ise.mean())(gains_for(1, dtype))
        out[f"{dtype}.grad"] = np.asarray([float(v) for v in grad])
        print(f"{dtype}.grad (law 1, {cfg.duration:g} s): "
              + " ".join(f"{v:.9e}" for v in out[f"{dtype}.grad"]))  # fmt: skip
    return out


def compare(now: dict, path: str, rtol: float | None) -> int:
    """Print each case's agreement with the arrays saved in ``path``."""
    with np.load(path) as f:
        then = {k: f[k] for k in f.files if k != "meta"}
    worst = 0.0
    for key in sorted(set(now) | set(then)):
        if key not in now or key not in then:
            print(f"{key:32s} only in {'this run' if key in now else path}")
            continue
        a, b = now[key], then[key]
        if a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes():
            print(f"{key:32s} bitwise equal")
            continue
        a, b = a.astype(np.float64), b.astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(a == b, 0.0, np.abs(a - b) / np.maximum(np.abs(b), 1e-300))
        worst = max(worst, float(rel.max()))
        print(f"{key:32s} max relative difference {rel.max():.3e} "
              f"({int(np.sum(a != b))} of {a.size} values differ)")  # fmt: skip
    if rtol is not None:
        print(f"largest difference {worst:.3e}: {'within' if worst <= rtol else 'OVER'} "
              f"--rtol {rtol:g}")  # fmt: skip
        return 0 if worst <= rtol else 1
    return 0


def run(args) -> int:
    import jaxquad as jq

    meta = {"batch": args.batch, "duration": args.duration}
    flight_set = dict(args.flight_set or [])
    if flight_set:
        print(f"digest: the flight cases fly Config.flight(**{flight_set})")
    if args.compare:
        with np.load(args.compare) as f:
            saved = json.loads(str(f["meta"])) if "meta" in f.files else {}
        if {k: saved.get(k) for k in meta} != meta:
            print(f"digest: {args.compare} was made with {saved}, not {meta}", file=sys.stderr)
            return 2
    print(f"digest: jaxquad from {jq.__file__}, batch {args.batch}, {args.duration:g} s flights")
    arrays = compute(args.batch, args.duration, args.cases, args.dtypes, flight_set)
    if args.save:
        np.savez(args.save, meta=np.asarray(json.dumps(meta)), **arrays)
        print(f"wrote {args.save}")
    return compare(arrays, args.compare, args.rtol) if args.compare else 0
