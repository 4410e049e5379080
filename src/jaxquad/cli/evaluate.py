"""``jaxquad evaluate``: a gain set over a batch of winds, one row per law and speed."""

from __future__ import annotations

import json

from jaxquad.cli._common import LAWS, add_batch_command, batch_inputs


def register(sub) -> None:
    add_batch_command(
        sub, "evaluate", run, "print one JSON list of rows",
        help="evaluate a gain set on a wind batch",
    )  # fmt: skip


def run(args) -> None:
    from jaxquad._summary import evaluate_table, format_rows

    speeds, seeds, cfg, gains = batch_inputs(args)
    rows = evaluate_table(
        gains, cfg, LAWS[args.law], speeds, seeds, args.turbulence, args.wind_direction
    )
    print(json.dumps(rows) if args.json else format_rows(rows))
