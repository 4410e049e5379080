"""``jaxquad reproduce``: the paper's Table II and figures, in float64."""

from __future__ import annotations

from jaxquad.cli._common import require_matplotlib


def register(sub) -> None:
    r = sub.add_parser(
        "reproduce",
        help="regenerate Table II and Figs. 7-11 into results/",
        description="Regenerate the paper's Table II (all model variants) and Figs. 7-11 "
        "from the committed tuning outputs (running the paper job only if they are missing).",
    )
    r.add_argument("--out", default="results", help="output folder")
    r.add_argument("--quick", action="store_true", help="2 seeds, 15 s flights: a smoke check")
    r.add_argument("--retune", action="store_true", help="rerun the tuning job first")
    r.add_argument("--tuning-dir", default=None, help="tuning job outputs")
    r.add_argument("--job", default=None, help="tuning job file")
    r.add_argument("--flight-tuning-dir", default=None, help="flight tuning job outputs")
    r.set_defaults(func=run, x64=True)  # the reproduction computes in float64


def run(args) -> None:
    from jaxquad import reproduce

    require_matplotlib("reproduce")
    argv = ["jaxquad reproduce", f"--out {args.out}"]
    argv += ["--quick"] * args.quick + ["--retune"] * args.retune
    for flag in ("tuning_dir", "job", "flight_tuning_dir"):
        if getattr(args, flag):
            argv.append(f"--{flag.replace('_', '-')} {getattr(args, flag)}")
    meta = reproduce.run(
        args.out, quick=args.quick, retune=args.retune, tuning_dir=args.tuning_dir,
        job_file=args.job, command=" ".join(argv), flight_tuning_dir=args.flight_tuning_dir,
    )  # fmt: skip
    print(f"reproduce: {len(meta['outputs'])} outputs in {args.out}; {meta['wall_seconds']:.1f} s")
