"""``jaxquad evaluate``: a gain set over a batch of winds, one row per law and speed."""

from __future__ import annotations

import json

from jaxquad.cli._common import add_scenario_flags, config_from, load_gains, parse_list, parse_seeds

LAWS = {"1": [1], "2": [2], "both": [1, 2]}


def register(sub) -> None:
    e = sub.add_parser("evaluate", help="evaluate a gain set on a wind batch")
    e.add_argument("--law", choices=tuple(LAWS), default="both", help="1, 2 or both")
    e.add_argument("--wind-speeds", default="0,1,5,10", help="comma-separated mean speeds [m/s]")
    e.add_argument("--seeds", default="0-15", help="gust seeds, e.g. 0-15 or 0,3,7")
    e.add_argument("--turbulence", type=float, default=0.2, help="I_h (I_v = I_h / 2)")
    e.add_argument("--json", action="store_true", help="print one JSON list of rows")
    add_scenario_flags(e)
    e.set_defaults(func=run)


def run(args) -> None:
    from jaxquad._summary import evaluate_table, format_rows

    speeds = parse_list(args.wind_speeds, "wind-speeds")
    seeds = parse_seeds(args.seeds)
    cfg = config_from(args)
    gains = load_gains(args.gains, args.gain)
    rows = evaluate_table(
        gains, cfg, LAWS[args.law], speeds, seeds, args.turbulence, args.wind_direction
    )
    print(json.dumps(rows) if args.json else format_rows(rows))
