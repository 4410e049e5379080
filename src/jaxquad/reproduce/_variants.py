"""What the reproduction flies: the winds, the seeds, the paper's Table II, the gain sets
and the model variants (docs/model.md §11).

The paper's gains are :meth:`jaxquad.Gains.paper`; the other sets derive from them or
from a tuning job's ``best_gains.json``.
"""

from __future__ import annotations

import dataclasses
import math

SPEEDS = (0.0, 1.0, 5.0, 10.0)  # mean wind speeds W of Table II [m/s]
SEEDS_FULL = tuple(range(2000, 2016))
SEEDS_QUICK = (2000, 2001)
QUICK_DURATION = 15.0  # s: long enough for the paper's law-2 gains and the rigid body to diverge
TURBULENCE = 0.2  # I_h (I_v = I_h / 2): the spec's default
DIRECTION = math.pi / 2  # lateral wind along +Y
LATERAL_BANK_LIMIT = 0.8  # rad: the bank limit of variant rigid-body-lateral

# The paper's Table II (ISE, m^2), docs/model.md §11.
PAPER_TABLE2 = {
    1: {0.0: 0.00439, 1.0: 0.00476, 5.0: 0.01416, 10.0: 0.04379},
    2: {0.0: 0.00440, 1.0: 0.00447, 5.0: 0.00569, 10.0: 0.00946},
}

# The paper's gains with only law 2's damping raised to a damping ratio of 0.7 for the
# designed error dynamics s^2 + mu_v s + alpha_v (the paper's mu_v = 0.5 gives 0.11).
DAMPING_RATIO = 0.7
GAIN_SETS = ("paper", "paper-damped", "tuned")
_GAIN_LABELS = {
    "paper": "(a) paper's gains",
    "paper-damped": "(a') paper's gains, law-2 damping mu_v = {mu:.3g} (ratio 0.7)",
    "tuned": "(b) tuned gains",
}
_GAIN_SYMBOLS = {"lam": "lambda", "k_v": "kV", "k_q": "kQ"}  # the paper's names


def damped_mu_v() -> float:
    """Law 2's mu_v at :data:`DAMPING_RATIO` with the paper's alpha_v: 2 zeta sqrt(alpha_v)."""
    import jaxquad as jq

    return 2 * DAMPING_RATIO * math.sqrt(float(jq.Gains.paper().alpha_v))


def gain_label(name: str) -> str:
    """The heading of a gain set's tables in table2.md."""
    return _GAIN_LABELS[name].format(mu=damped_mu_v())


def paper_gains_text() -> str:
    """'lambda_v = 5, alpha_v = 5, mu_v = 0.5, lambda = 30, kV = 7, kQ = 3'."""
    import jaxquad as jq

    items = jq.Gains.paper().to_dict().items()
    return ", ".join(f"{_GAIN_SYMBOLS.get(k, k)} = {float(v):g}" for k, v in items)


def strong_gains(gains):
    """Gains of (strongly typed) float64 scalars, so that every set shares one compiled
    evaluation per configuration; checked (docs/model.md §9)."""
    import jax.numpy as jnp

    import jaxquad as jq
    from jaxquad._gains import check_gains

    out = jq.Gains(*(jnp.asarray(v, jnp.float64) for v in gains))
    check_gains(out)
    return out


def make_gain_sets(tuned: dict) -> dict:
    """{"paper", "paper-damped", "tuned"} -> Gains; ``tuned``: {field: value}."""
    import jaxquad as jq

    paper = jq.Gains.paper()
    return {
        "paper": strong_gains(paper),
        "paper-damped": strong_gains(paper._replace(mu_v=damped_mu_v())),
        "tuned": strong_gains(jq.Gains.from_dict(tuned)),
    }


@dataclasses.dataclass(frozen=True)
class Variant:
    """One model variant: a base Config (law set per row), the laws it is flown with,
    and the laws whose whole batch is also flown with ``rollout`` (time series, for
    divergence times and figures)."""

    name: str
    title: str
    config_kw: tuple
    laws: tuple = (1, 2)
    rollout_laws: tuple = ()
    direction: float = DIRECTION

    def config(self, law, duration=None):
        import jaxquad as jq

        kw = dict(self.config_kw)
        if duration is not None:
            kw["duration"] = duration
        return jq.Config(law=law, **kw)

    def settings(self) -> dict:
        """The variant's Config fields (JSON-able), law left out."""
        from jaxquad._io import config_settings

        s = config_settings(self.config(self.laws[0]))
        s.pop("law")
        return s


VARIANTS = (
    Variant(
        "default",
        "default model (spec): nonholonomic plant, along-heading wind coupling, derived I&I "
        "(eq. 40 re-derived), law 2 started at the reference (Delta0 = 0), helix R = 2 m",
        (),
        rollout_laws=(1, 2),
    ),
    Variant(
        "ii-paper-form",
        "I&I pitch law as printed (eq. 40: x1 coefficient without the factor lambda)",
        (("ii_form", "paper"),),
    ),
    Variant(
        "air-relative",
        "air-relative wind coupling (fixed-wing wind triangle: the vehicle drifts with the wind)",
        (("wind_coupling", "air-relative"),),
    ),
    Variant(
        "law2-bumpless",
        "law 2 with the paper's Delta(t0) (bumpless start, V_c(0) = v(0) = 0); law 1 is "
        "unaffected by this option (same as default)",
        (("law2_start", "bumpless"),),
        laws=(2,),
    ),
    Variant(
        "rigid-body",
        "rigid-body plant (eqs. 20-21, roll held at zero), default helix R = 2 m, w = 0.5 rad/s",
        (("plant", "rigid-body"),),
        rollout_laws=(1, 2),
    ),
    Variant(
        "rigid-body-lateral",
        "rigid-body plant with the ground side-slip loop (bank to cancel l . v_xy, a "
        "coordinated turn, docs/model.md §7; bank limit 0.8 rad, k_y = 3 1/s, roll PD 225 / "
        "30), default helix R = 2 m, w = 0.5 rad/s",
        (("plant", "rigid-body"), ("lateral", "ground"), ("bank_limit", LATERAL_BANK_LIMIT)),
        rollout_laws=(1,),
    ),
    Variant(
        "rigid-body-gentle",
        "rigid-body plant on a gentle helix (R = 10 m, w = 0.1 rad/s: ground speed 1 m/s)",
        (("plant", "rigid-body"), ("path_params", (("omega", 0.1), ("radius", 10.0)))),
        rollout_laws=(1,),
    ),
    Variant(
        "line-headwind",
        "straight path along +X at 1 m/s with a head wind (beta_w = pi): a constant "
        "disturbance along the heading (added to locate where law 2's integral action pays)",
        (("path", "line"),),
        rollout_laws=(1, 2),
        direction=math.pi,
    ),
    Variant(
        "rigid-body-side-drag",
        "rigid-body plant, default helix, lateral drag dy = 3 1/s (acts as a fixed-wing's "
        "side force; unphysical for a quadrotor)",
        (("plant", "rigid-body"), ("drag_y", 3.0)),
    ),
)
# --quick flies the model options that change the loop most (the paper-form I&I, the air-relative
# wind, the rigid body with roll held at zero and with the side-slip loop); the other variants
# add compile time, not checks.
QUICK_VARIANTS = ("ii-paper-form", "air-relative", "rigid-body", "rigid-body-lateral")


def choose_variants(names, quick) -> list[Variant]:
    """The variants to fly: ``names`` (default: all, or :data:`QUICK_VARIANTS` under
    ``quick``), "default" always first. An unknown name is a ValueError."""
    known = [v.name for v in VARIANTS]
    if names is None:
        names = QUICK_VARIANTS if quick else known
    wanted = ["default", *names]
    unknown = sorted(set(wanted) - set(known))
    if unknown:
        raise ValueError(f"reproduce: unknown variant {unknown[0]!r}; accepted: {', '.join(known)}")
    return [v for v in VARIANTS if v.name in wanted]
