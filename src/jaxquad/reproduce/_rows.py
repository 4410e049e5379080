"""Flying the variants: one wind batch per direction, one ``jaxquad.evaluate`` per
(configuration, gain set), the Table II rows, and the time series the figures use.

Every configuration flies every seed of every mean speed plus the turbulence-free winds in
one batch, so each configuration compiles once. Diverged flights are counted per row, never
averaged (:func:`jaxquad._summary.summarize`).
"""

from __future__ import annotations

import time

import numpy as np

from jaxquad._io import finite_or_none
from jaxquad.reproduce._variants import DIRECTION, PAPER_TABLE2, SPEEDS, TURBULENCE

ROW_KEYS = (
    "variant", "gains", "law", "wind_speed", "turbulence", "ise_mean", "ise_std", "n_seeds",
    "n_diverged", "paper_ise",
)  # fmt: skip
_CONFIG_KEYS = ("plant", "wind_coupling", "lateral", "bank_limit", "ii_form", "law2_start", "path")
_SERIES = (
    "t", "position", "reference", "velocity", "attitude", "forward_speed", "velocity_command",
    "speed_command", "heading_command", "inputs", "applied_inputs", "rotor_thrust", "error",
    "heading_error", "wind",
)  # fmt: skip


def table_winds(speeds, seeds, direction=DIRECTION):
    """The one wind batch every configuration flies: ``wind_batch(speeds, seeds)`` at the
    default turbulence (speed-major), then the turbulence-free winds (one per speed)."""
    import jax
    import jax.numpy as jnp

    import jaxquad as jq

    turb = jq.wind_batch(speeds, seeds, direction=direction, turbulence=TURBULENCE)
    calm = jq.wind_batch(speeds, seeds[:1], direction=direction, turbulence=0.0)
    return jax.tree.map(lambda a, b: jnp.concatenate([a, b]), turb, calm)


def split_batch(costs, n_seeds):
    """[(turbulence, costs, seeds per speed)] of a :func:`table_winds` batch's costs."""
    import jax

    n_turb = len(SPEEDS) * n_seeds
    return [
        (TURBULENCE, jax.tree.map(lambda a: a[:n_turb], costs), n_seeds),
        (0.0, jax.tree.map(lambda a: a[n_turb:], costs), 1),
    ]


def row_key(r) -> tuple:
    return (r["variant"], r["gains"], r["law"], r["wind_speed"], r["turbulence"])


def find_row(rows, variant="default", gains="paper", law=1, w=0.0, turb=TURBULENCE):
    """The row of (variant, gain set, law, W, turbulence), or None."""
    key = (variant, gains, law, w, turb)
    return next((r for r in rows if row_key(r) == key), None)


def rows_of(costs, var, gname, law, seeds, cfg, quick, dtype):
    """Table rows of one evaluate batch: the turbulent part, then the turbulence-free."""
    from jaxquad._summary import summarize

    rows = []
    for turb, c, n in split_batch(costs, len(seeds)):
        planar = np.asarray(c.ise_planar, np.float64).reshape(len(SPEEDS), n)
        div = np.asarray(c.diverged).reshape(len(SPEEDS), n)
        for i, r in enumerate(summarize(c, law, SPEEDS, n)):
            ok = planar[i][~div[i]]
            rows.append(
                {
                    "variant": var.name, "gains": gname, "law": law,
                    "wind_speed": r["wind_speed"], "turbulence": turb,
                    "ise_mean": r["ise_mean"], "ise_std": r["ise_std"],
                    "n_seeds": r["n_seeds"], "n_diverged": r["n_diverged"],
                    "paper_ise": PAPER_TABLE2[law][r["wind_speed"]],
                    "wind_direction": var.direction,
                    "ise_planar_mean": float(ok.mean()) if ok.size else None,
                    "seeds": list(seeds[:n]), "diverged_at_median": None, "diverged_at": None,
                    "quick": quick, "dtype": dtype,
                    **{k: getattr(cfg, k) for k in _CONFIG_KEYS},
                    "path_params": dict(cfg.path_params), "drag_y": cfg.drag_y,
                    "duration": cfg.duration, "dt": cfg.dt,
                }
            )  # fmt: skip
    return rows


def _batch_rollout():
    import jax

    import jaxquad as jq

    @jax.jit
    def flights(gains, config, winds):
        return jax.vmap(lambda w: jq.rollout(gains, config, w))(winds)

    return flights


def _take(tree, i):
    import jax

    return jax.tree.map(lambda a: np.asarray(a[i]), tree)


def keep_flights(trs, n_seeds):
    """The flights the figures use, as NumPy: the first seed at each mean speed (default
    turbulence, key ("turb", W)) and the turbulence-free flight (key ("calm", W))."""
    n_turb = len(SPEEDS) * n_seeds
    kept = {}
    for i, w in enumerate(SPEEDS):
        kept[("turb", w)] = _take(trs, i * n_seeds)
        kept[("calm", w)] = _take(trs, n_turb + i)
    return kept


def add_divergence_times(rows, variant, gname, law, trs, n_turb):
    """Each matching row's ``diverged_at`` (per seed) and ``diverged_at_median``."""
    at = np.asarray(trs.diverged_at, np.float64)
    div = np.asarray(trs.diverged)
    parts = {TURBULENCE: (at[:n_turb], div[:n_turb]), 0.0: (at[n_turb:], div[n_turb:])}
    for r in rows:
        if (r["variant"], r["gains"], r["law"]) != (variant, gname, law):
            continue
        a, d = parts[r["turbulence"]]
        a = a.reshape(len(SPEEDS), -1)[SPEEDS.index(r["wind_speed"])]
        d = d.reshape(len(SPEEDS), -1)[SPEEDS.index(r["wind_speed"])]
        if int(d.sum()) != r["n_diverged"]:  # rollout and evaluate must agree
            raise RuntimeError(
                f"{variant}/{gname}/law {law}/W {r['wind_speed']}: rollout counts {int(d.sum())} "
                f"diverged flights, evaluate {r['n_diverged']}"
            )
        r["diverged_at"] = [finite_or_none(v) for v in a]
        if d.any():
            r["diverged_at_median"] = float(np.median(a[d]))


def add_ratios(rows) -> None:
    """``ratio_ours_paper``, ``ratio_law1_law2`` and ``paper_ratio_law1_law2`` of each row."""
    index = {row_key(r): r for r in rows}
    for r in rows:
        m = r["ise_mean"]
        r["ratio_ours_paper"] = None if m is None else m / r["paper_ise"]
        one = index.get((r["variant"], r["gains"], 1, r["wind_speed"], r["turbulence"]))
        two = index.get((r["variant"], r["gains"], 2, r["wind_speed"], r["turbulence"]))
        ok = one and two and one["ise_mean"] is not None and two["ise_mean"] is not None
        r["ratio_law1_law2"] = one["ise_mean"] / two["ise_mean"] if ok else None
        r["paper_ratio_law1_law2"] = (
            PAPER_TABLE2[1][r["wind_speed"]] / PAPER_TABLE2[2][r["wind_speed"]]
        )


def fly_variants(variants, gain_sets, seeds, duration, quick, dtype, say):
    """(rows, flights {(variant, gain set, law): kept flights}, timings) of every variant."""
    import jax

    import jaxquad as jq

    winds = {d: table_winds(SPEEDS, seeds, d) for d in {v.direction for v in variants}}
    n_turb = len(SPEEDS) * len(seeds)
    rows, flights, timings = [], {}, []
    batch_rollout = _batch_rollout()
    for var in variants:
        for law in var.laws:
            cfg = var.config(law, duration)
            t0 = time.perf_counter()
            for gname, g in gain_sets.items():
                costs = jq.evaluate(g, cfg, winds[var.direction])
                rows += rows_of(costs, var, gname, law, seeds, cfg, quick, dtype)
            n_eval = len(gain_sets) * (n_turb + len(SPEEDS))
            seconds = time.perf_counter() - t0
            msg = f"{var.name} law {law}: evaluate {n_eval} flights in {seconds:.1f} s"
            if law in var.rollout_laws:
                t1 = time.perf_counter()
                for gname, g in gain_sets.items():
                    trs = jax.block_until_ready(batch_rollout(g, cfg, winds[var.direction]))
                    flights[(var.name, gname, law)] = keep_flights(trs, len(seeds))
                    add_divergence_times(rows, var.name, gname, law, trs, n_turb)
                    del trs
                msg += f"; rollout (time series) in {time.perf_counter() - t1:.1f} s"
            timings.append({"variant": var.name, "law": law, "seconds": time.perf_counter() - t0})
            say(msg)
    return rows, flights, timings


def steady_state_error(tr) -> float | None:
    """Mean planar position error ||p_xy - p_ref_xy|| [m] over the last third of a flight
    (None if it diverged)."""
    if bool(tr.diverged):
        return None
    t = np.asarray(tr.t)
    e = np.asarray(tr.error)[:, :2]
    late = t >= t[-1] * 2 / 3
    return float(np.linalg.norm(e[late], axis=1).mean())


def steady_states(flights) -> list[dict]:
    """Steady-state planar error of the turbulence-free flights (default, line-headwind)."""
    out = []
    for (variant, gname, law), kept in sorted(flights.items()):
        if variant not in ("default", "line-headwind"):
            continue
        for w in SPEEDS:
            tr = kept[("calm", w)]
            out.append(
                {
                    "variant": variant, "gains": gname, "law": law, "wind_speed": w,
                    "turbulence": 0.0, "mean_planar_error_last_third": steady_state_error(tr),
                    "diverged_at": finite_or_none(tr.diverged_at),
                }
            )  # fmt: skip
    return out


def trim(tr):
    """A flight cut at its divergence (the state is frozen after it)."""
    if not bool(tr.diverged):
        return tr
    keep = np.asarray(tr.t) <= float(tr.diverged_at) + 1e-12
    return tr._replace(**{f: np.asarray(getattr(tr, f))[keep] for f in _SERIES})
