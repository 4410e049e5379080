"""``jaxquad envelope``: per path and law, the largest mean wind a gain set flies."""

from __future__ import annotations

import json

from jaxquad import envelope
from jaxquad.cli._common import (
    LAWS,
    UsageError,
    add_scenario_flags,
    check_plot,
    config_from,
    load_gains,
    parse_seeds,
)


def register(sub) -> None:
    e = sub.add_parser(
        "envelope",
        help="the largest mean wind a gain set flies, per path and law",
        description="Per path and law: the largest mean wind speed up to which no flight of "
        "the seed batch diverges, and up to which peak pitch and roll stay within their "
        "limits as well (docs/model.md §21); the wind speeds fly as one batch per path and "
        "law.",
    )
    e.add_argument("--path", nargs="+", default=["helix", "figure8", "line"], metavar="P",
                   help="built-in paths, or waypoint paths of --waypoints")  # fmt: skip
    e.add_argument(
        "--waypoints", metavar="JOB",
        help="a job file or bundled job whose [waypoints.NAME] paths --path may name",
    )  # fmt: skip
    e.add_argument("--law", choices=tuple(LAWS), default="both", help="1, 2 or both")
    e.add_argument(
        "--wind-speeds", default="0:15:0.5",
        help="mean speeds [m/s]: start:stop:step (stop included) or a comma-separated list",
    )  # fmt: skip
    e.add_argument("--seeds", default="0-15", help="gust seeds, e.g. 0-15 or 0,3,7")
    e.add_argument("--turbulence", type=float, default=0.2, help="I_h (I_v = I_h / 2)")
    e.add_argument("--pitch-limit", type=float, default=envelope.PITCH_LIMIT,
                   help="peak pitch limit [rad]")  # fmt: skip
    e.add_argument("--roll-limit", type=float, default=envelope.ROLL_LIMIT,
                   help="peak roll limit [rad]")  # fmt: skip
    e.add_argument("--json", action="store_true", help="print the report as one JSON object")
    e.add_argument("--plot", metavar="FILE.png", help="heatmap of path x wind speed")
    add_scenario_flags(e, path=False)
    e.set_defaults(func=run)


def _paths(names, waypoints) -> dict:
    from jaxquad._config import BUILTIN_PATHS

    extra = {}
    if waypoints is not None:
        from jaxquad.tuning import find_job

        extra = envelope.waypoint_paths(find_job(waypoints))
    accepted = (*BUILTIN_PATHS, *extra)
    out = {}
    for name in names:
        if name not in accepted:
            raise UsageError(f"--path: unknown path {name!r}; accepted: {', '.join(accepted)}")
        out[name] = extra.get(name, name)
    return out


def run(args) -> None:
    try:
        speeds = envelope.parse_speeds(args.wind_speeds)
    except ValueError as e:
        raise UsageError(f"--wind-speeds: {e}") from None
    seeds = parse_seeds(args.seeds)
    check_plot(args.plot)
    paths = _paths(args.path, args.waypoints)
    cfg = config_from(args, path="helix")  # each cell sets its own path
    gains = load_gains(args.gains, args.gain)
    report = envelope.envelope(
        gains, cfg, paths, tuple(LAWS[args.law]), speeds, seeds, args.turbulence,
        args.wind_direction, args.pitch_limit, args.roll_limit,
    )  # fmt: skip
    title = (
        f"envelope of gains {args.gains!r}, {args.scenario} scenario ({cfg.plant} plant): "
        f"{len(seeds)} gust seeds per speed, I_h = {args.turbulence:g}"
    )
    if args.plot:
        from jaxquad import plots

        plots.envelope_figure([(title, report)], args.plot)
    if args.json:
        print(json.dumps(report, allow_nan=False))
    else:
        print(envelope.format_report(report, title))
