"""What every command shares: the one-line error, the parser, the scenario flags, gains,
seeds and lists, and the output checks made before any computing."""

from __future__ import annotations

import argparse
import math
import os

from jaxquad.io import Parser as _OneLineParser
from jaxquad.io import UsageError

PREFIX = "jaxquad: "  # every error the command prints starts so
SCENARIOS = ("paper", "flight")
GAIN_NAMES = "lambda_v, alpha_v, mu_v, lam (lambda), k_v (kV), k_q (kQ)"


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a flag's default in --help, unless it has none (None, or an off switch)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


class Parser(_OneLineParser):
    """:class:`jaxquad.io.Parser` (errors as a one-line :class:`UsageError`) with defaults
    shown in --help."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)


# the Config fields set by number flags (the model options' flags come from OPTIONS):
# (field, help)
NUMBER_FLAGS = (
    ("duration", "T [s]"),
    ("dt", "RK4 step [s]; T / dt must be an integer"),
    ("delay", "input delay [s], a multiple of dt (sampled control only)"),
    ("mass_scale", "plant mass and inertias x this (> 0)"),
    ("drag_scale", "plant drag x this (> 0)"),
    ("altitude_ki", "altitude-loop integral gain [1/s^3]"),
    ("law1_fade", "law 1's bumpless fade time constant [s]"),
    (
        "observer_bandwidth",
        "the speed loop's disturbance observer bandwidth [1/s] (ii_drag observer)",
    ),
    ("lateral_gain", "side-slip feedback k_y [1/s] (> 0)"),
    ("bank_limit", "bank command limit [rad], in (0, pi/2)"),
    ("lateral_drag_ff", "lateral-drag feed-forward weight"),
    ("kp_phi", "roll loop proportional gain [1/s^2]"),
    ("kd_phi", "roll loop derivative gain [1/s]"),
)
LAWS = {"1": [1], "2": [2], "both": [1, 2]}


def _flag(field: str) -> str:
    return "--" + field.replace("_", "-")


def add_batch_command(sub, name: str, run, json_help: str, **parser_kw):
    """A command that flies a gain set over a wind batch (evaluate, robustness): its
    parser with the batch flags (laws, mean speeds x gust seeds, I_h), ``--json``
    (``json_help``) and the scenario flags; ``run(args)`` runs it."""
    p = sub.add_parser(name, **parser_kw)
    p.add_argument("--law", choices=tuple(LAWS), default="both", help="1, 2 or both")
    p.add_argument("--wind-speeds", default="0,1,5,10", help="comma-separated mean speeds [m/s]")
    p.add_argument("--seeds", default="0-15", help="gust seeds, e.g. 0-15 or 0,3,7")
    p.add_argument("--turbulence", type=float, default=0.2, help="I_h (I_v = I_h / 2)")
    p.add_argument("--json", action="store_true", help=json_help)
    add_scenario_flags(p)
    p.set_defaults(func=run)
    return p


def batch_inputs(args, nonnegative_speeds: bool = False) -> tuple:
    """(speeds, seeds, config, gains) of a batch command's flags, checked in that order;
    ``nonnegative_speeds``: a negative ``--wind-speeds`` is a usage error of its own."""
    speeds = parse_list(args.wind_speeds, "wind-speeds")
    if nonnegative_speeds and min(speeds) < 0:
        raise UsageError(f"--wind-speeds: speeds must be >= 0 m/s, got {min(speeds):g}")
    seeds = parse_seeds(args.seeds)
    return speeds, seeds, config_from(args), load_gains(args.gains, args.gain)


def add_scenario_flags(p, gains=True, path=True) -> None:
    """The Config flags (defaults: the scenario's, docs/model.md §11 and §17): one per
    model option of ``jaxquad._config.OPTIONS`` (its choices and help from there), the
    number fields, gains, x64; ``path=False`` leaves ``--path`` to the command (one that
    flies several)."""
    from jaxquad._config import BUILTIN_PATHS, OPTIONS, Config

    scenarios = {"paper": Config(), "flight": Config.flight()}

    def shown(field, text):  # the help with both scenarios' defaults, which --scenario picks
        values = {name: getattr(cfg, field) for name, cfg in scenarios.items()}
        if len(set(values.values())) == 1:
            return f"{text} (default: {values['paper']})"
        return f"{text} (default: {', '.join(f'{k} {v}' for k, v in values.items())})"

    g = p.add_argument_group("scenario (Config fields; a flag left out keeps the scenario's)")
    g.add_argument(
        "--scenario", choices=SCENARIOS, default="paper",
        help="paper: the paper's idealised loop (Config defaults); flight: Config.flight() "
        "(the rigid body with the air side-slip loop, air-relative wind, trimmed start, "
        "rotors, sampled control with 20 ms delay, altitude integral; --plant nonholonomic "
        "for the idealised plant)",
    )  # fmt: skip
    for field, option in OPTIONS.items():
        g.add_argument(_flag(field), choices=option.values, help=shown(field, option.help))
    if path:
        g.add_argument("--path", choices=BUILTIN_PATHS, help=shown("path", "reference path"))
    for field, text in NUMBER_FLAGS:
        g.add_argument(_flag(field), type=float, help=shown(field, text))
    if gains:
        g.add_argument(
            "--gains", default="paper",
            help=f"'paper' or a JSON file naming all six gains: {GAIN_NAMES}",
        )  # fmt: skip
        g.add_argument(
            "--gain", action="append", default=[], metavar="NAME=VALUE",
            help=f"override one gain; NAME is one of {GAIN_NAMES}",
        )  # fmt: skip
    g.add_argument("--wind-direction", type=float, default=math.pi / 2, help="beta_w [rad]")
    g.add_argument("--x64", action="store_true", help="compute in float64")


def config_from(args, **extra):
    """``Config.flight(**flags)`` under ``--scenario flight``, else ``Config(**flags)``;
    flags given explicitly override the scenario. Bad values raise ValueError."""
    from jaxquad import Config
    from jaxquad._config import OPTIONS

    fields = (*OPTIONS, "path", *(f for f, _ in NUMBER_FLAGS))
    kw = {k: getattr(args, k) for k in fields if getattr(args, k, None) is not None}
    kw.update(extra)
    return Config.flight(**kw) if args.scenario == "flight" else Config(**kw)


def load_gains(spec: str, overrides=()):
    """'paper' or a gains file (all six fields), then NAME=VALUE overrides."""
    from jaxquad import Gains
    from jaxquad._gains import check_gains
    from jaxquad.io import read_gains

    gains = Gains.paper() if spec == "paper" else read_gains(spec)
    values = {}
    for item in overrides:
        name, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--gain: expected NAME=VALUE, got {item!r}")
        try:
            values[name.strip()] = float(value)
        except ValueError:
            raise UsageError(f"--gain: {name.strip()} must be a number, got {value!r}") from None
    gains = Gains.from_dict(values, base=gains)
    check_gains(gains)
    return gains


def parse_list(text: str, flag: str, kind=float) -> list:
    """'0,1,5' -> [0.0, 1.0, 5.0]; an empty item or a non-number is an error."""
    items = [v.strip() for v in text.split(",")]
    try:
        values = [kind(v) for v in items]
    except ValueError:
        values = None
    if (
        values is None
        or "" in items
        or any(isinstance(v, float) and not math.isfinite(v) for v in values)
    ):
        raise UsageError(f"--{flag}: expected a comma-separated list of numbers, got {text!r}")
    return values


def parse_seeds(text: str, flag: str = "seeds") -> list[int]:
    """'0-15' or '0,3,7' (ranges inclusive, ascending) -> list of non-negative ints."""
    from jaxquad.io import parse_seeds

    try:
        return parse_seeds(text)
    except ValueError as e:
        raise UsageError(f"--{flag}: {e}") from None


def check_seed(seed: int, flag: str = "seed") -> int:
    if seed < 0:
        raise UsageError(f"--{flag}: must be a non-negative integer, got {seed}")
    return seed


def check_plot(path: str | None, flag: str = "plot") -> None:
    """Before any computing: the figure's folder exists and matplotlib is installed."""
    if path is None:
        return
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise UsageError(f"--{flag}: folder {folder!r} does not exist")
    require_matplotlib(f"--{flag}")


def require_matplotlib(what: str) -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise UsageError(f"{what} needs matplotlib: pip install 'jaxquad[plot]'") from None
