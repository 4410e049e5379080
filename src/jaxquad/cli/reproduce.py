"""``jaxquad reproduce``: the paper's Table II and figures, in float64."""

from __future__ import annotations

from jaxquad.cli._common import require_matplotlib
from jaxquad.reproduce import DEFAULT_FLIGHT_TUNING_DIR, DEFAULT_TUNING_DIR

_DEFAULTS = {"tuning_dir": DEFAULT_TUNING_DIR, "flight_tuning_dir": DEFAULT_FLIGHT_TUNING_DIR}


def register(sub) -> None:
    r = sub.add_parser(
        "reproduce",
        help="regenerate Table II and Figs. 7-11 into results/",
        description="Regenerate the paper's Table II (all model variants) and Figs. 7-11 "
        "from the tuning outputs (running the tuning job first only if they are missing).",
    )
    r.add_argument(
        "--out", metavar="DIR",
        help="output folder (default: results; under --quick a new temporary folder, and "
        "never a folder that holds a full reproduction)",
    )  # fmt: skip
    r.add_argument("--quick", action="store_true", help="2 seeds, 15 s flights: a smoke check")
    r.add_argument("--retune", action="store_true", help="rerun the tuning job first")
    r.add_argument(
        "--tuning-dir", default=DEFAULT_TUNING_DIR, metavar="DIR",
        help="the tuning job's outputs (best_gains.json, history.csv, ...)",
    )  # fmt: skip
    r.add_argument(
        "--job", metavar="NAME_OR_FILE",
        help="the tuning job run where its outputs are missing or with --retune, into "
        "OUT/tuning/<name> (default: paper; under --quick: smoke)",
    )  # fmt: skip
    r.add_argument(
        "--flight-tuning-dir", default=DEFAULT_FLIGHT_TUNING_DIR, metavar="DIR",
        help="the flight tuning job's outputs (the flight-tuned rows are skipped without)",
    )  # fmt: skip
    r.set_defaults(func=run, x64=True)  # the reproduction computes in float64


def run(args) -> None:
    from jaxquad import reproduce

    require_matplotlib("reproduce")
    argv = ["jaxquad reproduce"] + [f"--out {args.out}"] * (args.out is not None)
    argv += ["--quick"] * args.quick + ["--retune"] * args.retune
    for flag in ("tuning_dir", "job", "flight_tuning_dir"):
        value = getattr(args, flag)
        if value is not None and value != _DEFAULTS.get(flag):
            argv.append(f"--{flag.replace('_', '-')} {value}")
    meta = reproduce.run(
        args.out, quick=args.quick, retune=args.retune, tuning_dir=args.tuning_dir,
        job=args.job, command=" ".join(argv), flight_tuning_dir=args.flight_tuning_dir,
    )  # fmt: skip
    print(
        f"reproduce: {len(meta['outputs'])} outputs in {meta['out']}; {meta['wall_seconds']:.1f} s"
    )
