"""``jaxquad robustness``: delay margin and mass/drag corners of a gain set."""

from __future__ import annotations

import json

from jaxquad.cli._common import LAWS, add_batch_command, batch_inputs


def register(sub) -> None:
    add_batch_command(
        sub,
        "robustness",
        run,
        "one JSON list, one object per law",
        help="delay margin and mass/drag corners of a gain set",
        description="Per law: the delay margin (grid 0-100 ms in 5 ms steps, sampled control) "
        "and the plant corners mass x {0.8, 1.2}, drag x {0.6, 1.6} (the controller keeps the "
        "nominal model), over every wind speed x gust seed (docs/model.md §20).",
    )


def run(args) -> None:
    import jaxquad as jq
    from jaxquad import robustness

    speeds, seeds, cfg, gains = batch_inputs(args, nonnegative_speeds=True)
    robustness.delay_grid(cfg.dt)  # fail before any flight
    winds = jq.wind_batch(speeds, seeds, direction=args.wind_direction, turbulence=args.turbulence)
    report = robustness.assess(gains, cfg, winds, tuple(LAWS[args.law]), detail=not args.json)
    if args.json:
        print(json.dumps(report, allow_nan=False))
        return
    header = (
        f"robustness of gains {args.gains!r} ({args.scenario} scenario, "
        f"{cfg.duration:g} s at dt = {cfg.dt:g} s): {len(speeds) * len(seeds)} flights per "
        f"plant (W = {', '.join(f'{w:g}' for w in speeds)} m/s x {len(seeds)} seeds, I_h = "
        f"{args.turbulence:g}); ISE mean and peak pitch over the flights that flew"
    )
    print(robustness.format_report(report, header))
