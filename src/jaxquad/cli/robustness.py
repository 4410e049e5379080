"""``jaxquad robustness``: delay margin and mass/drag corners of a gain set."""

from __future__ import annotations

import json

from jaxquad.cli._common import (
    LAWS,
    UsageError,
    add_batch_flags,
    add_scenario_flags,
    config_from,
    load_gains,
    parse_list,
    parse_seeds,
)


def register(sub) -> None:
    r = sub.add_parser(
        "robustness",
        help="delay margin and mass/drag corners of a gain set",
        description="Per law: the delay margin (grid 0-100 ms in 5 ms steps, sampled control) "
        "and the plant corners mass x {0.8, 1.2}, drag x {0.6, 1.6} (the controller keeps the "
        "nominal model), over every wind speed x gust seed (docs/model.md §20).",
    )
    add_batch_flags(r)
    r.add_argument("--json", action="store_true", help="one JSON list, one object per law")
    add_scenario_flags(r)
    r.set_defaults(func=run)


def run(args) -> None:
    import jaxquad as jq
    from jaxquad import robustness

    speeds = parse_list(args.wind_speeds, "wind-speeds")
    if min(speeds) < 0:
        raise UsageError(f"--wind-speeds: speeds must be >= 0 m/s, got {min(speeds):g}")
    seeds = parse_seeds(args.seeds)
    cfg = config_from(args)
    gains = load_gains(args.gains, args.gain)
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
