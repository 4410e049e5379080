"""``jaxquad evaluate``: a gain set over a batch of winds, one row per law and speed."""

from __future__ import annotations

import json

from jaxquad.cli._common import (
    LAWS,
    add_batch_flags,
    add_scenario_flags,
    config_from,
    load_gains,
    parse_list,
    parse_seeds,
)


def register(sub) -> None:
    e = sub.add_parser("evaluate", help="evaluate a gain set on a wind batch")
    add_batch_flags(e)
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
