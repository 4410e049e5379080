"""``jaxquad simulate``: fly one flight and print its costs."""

from __future__ import annotations

import json
import time

from jaxquad.cli._common import (
    add_scenario_flags,
    check_plot,
    check_seed,
    config_from,
    load_gains,
)


def register(sub) -> None:
    s = sub.add_parser("simulate", help="fly one flight and print its ISE")
    s.add_argument("--law", type=int, choices=(1, 2), default=1, help="1 (eq. 8) or 2 (eqs. 15-19)")
    s.add_argument("--wind-speed", type=float, default=0.0, help="mean speed W [m/s]")
    s.add_argument("--turbulence", type=float, default=0.2, help="I_h (I_v = I_h / 2)")
    s.add_argument("--seed", type=int, default=0, help="gust seed (>= 0)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--plot", metavar="FILE.png", help="draw paths and errors (needs matplotlib)")
    add_scenario_flags(s)
    s.set_defaults(func=run)


def run(args) -> None:
    import jax

    import jaxquad as jq

    check_seed(args.seed)
    check_plot(args.plot)
    cfg = config_from(args, law=args.law)
    gains = load_gains(args.gains, args.gain)
    wind = jq.Wind.create(args.wind_speed, args.wind_direction, args.turbulence, seed=args.seed)
    t0 = time.perf_counter()
    tr = jax.block_until_ready(jq.rollout(gains, cfg, wind))
    out = _result(tr, args, cfg, gains, time.perf_counter() - t0)
    if args.plot:
        from jaxquad import plots

        title = f"law {args.law}, W = {args.wind_speed:g} m/s, ISE = {out['ise']:.4g} m^2"
        plots.flight_figure([("flown", tr)], title, args.plot)
    if args.json:
        print(json.dumps(out))
    else:
        _print_summary(out, args, cfg)


def _result(tr, args, cfg, gains, wall) -> dict:
    """The flight's costs and settings as one JSON-able dict."""
    from jaxquad.io import config_settings

    diverged = bool(tr.diverged)
    return {
        **{k: float(getattr(tr, k)) for k in ("ise", "ise_planar", "ise_heading")},
        "diverged": diverged,
        "diverged_at": float(tr.diverged_at) if diverged else None,
        **{k: float(getattr(tr, k)) for k in ("peak_pitch", "peak_roll", "saturation", "effort")},
        # the speed loop at t = T (docs/model.md §7): the forward speed it flew and its command
        "final_speed": float(tr.forward_speed[-1]),
        "final_speed_command": float(tr.speed_command[-1]),
        "settings": {
            "scenario": args.scenario,
            "config": config_settings(cfg),
            "gains": gains.to_dict(),
            "wind": {
                "speed": args.wind_speed, "direction": args.wind_direction,
                "intensity_h": args.turbulence, "intensity_v": args.turbulence / 2,
                "seed": args.seed,
            },
            "dtype": str(tr.ise.dtype),
        },
        "wall_seconds": wall,
    }  # fmt: skip


def _print_summary(out, args, cfg) -> None:
    diverged = out["diverged"]
    print(
        f"law {args.law}, {args.scenario} scenario, on {cfg.plant} plant, {cfg.path} path, "
        f"{cfg.duration:g} s at dt = {cfg.dt:g} s, wind {args.wind_speed:g} m/s "
        f"(I_h {args.turbulence:g}, seed {args.seed}): "
        + (f"DIVERGED at t = {out['diverged_at']:.2f} s" if diverged else "flew")
    )
    if diverged:
        print(
            f"ISE {out['ise']:.6g} is the divergence penalty (config.penalty), not a measured "
            "error; the heading ISE is its bound pi^2 rad^2"
        )
    else:
        print(
            f"ISE {out['ise']:.6g} m^2 (planar {out['ise_planar']:.6g} m^2, heading "
            f"{out['ise_heading']:.6g} rad^2)"
        )
    print(
        f"peak pitch {out['peak_pitch']:.4g} rad, peak roll {out['peak_roll']:.4g} rad, "
        f"rotor saturation {100 * out['saturation']:.3g}% "
        f"of steps, effort {out['effort']:.4g}; {out['wall_seconds']:.2f} s wall incl. compile"
    )
    print(
        f"at t = T: forward speed {out['final_speed']:.4g} m/s against its command "
        f"{out['final_speed_command']:.4g} m/s"
    )
