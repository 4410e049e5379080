"""The checks the benchmark makes before it times anything: every peer must reproduce
jaxquad's float64 ISE on the same flights, and the ``solve_ivp`` peer must converge to the
RK4 loop. A peer that fails is not timed, and the run exits with status 1.
"""

from __future__ import annotations

import numpy as np

from benchmarks import peers
from benchmarks._flights import bench_winds, peer_gains, wind_grids
from benchmarks._timing import rel

RTOL = 1e-6  # agreement tolerance (relative, float64)
# The scipy gate: tight DOP853 on the continuous loop vs the RK4 peer at a small step.
SCIPY_CHECK = {"duration": 2.0, "dt": 0.0025, "wind": (1.0, 3.0, 0.2), "rtol": 1e-10, "atol": 1e-12}


def _numba(dtype):
    def run(gains, grids, **kw):
        return peers.numba_evaluate(gains, peers.time_major(grids, dtype), **kw)

    return run


# name -> f(gains, (B, N + 1, 3) float64 grids, law=, dt=, duration=) -> results dict
PEERS = {
    "numpy": peers.numpy_evaluate,
    "numba": _numba(np.float64),
    "numba-float32": _numba(np.float32),
    "numba-scalar": peers.numba_scalar_evaluate,
}


def peer_fn(name: str):
    """The evaluate function of peer ``name`` (a key of :data:`PEERS`)."""
    return PEERS[name]


def _compare(got, ref, rtol) -> dict:
    max_rel = {k: float(np.max(rel(got[k], ref[k]))) for k in peers.COST_KEYS}
    div_eq = bool(np.array_equal(np.asarray(got["diverged"]), ref["diverged"]))
    ok = div_eq and all(r <= rtol for r in max_rel.values())
    return {"passed": ok, "max_rel": max_rel, "diverged_equal": div_eq}


def check_agreement(config, gains, n_flights: int, names=("numpy", "numba"), rtol=RTOL, info=()):
    """Fly ``n_flights`` bench winds with jaxquad ``evaluate`` (float64) and with each peer
    in ``names`` on the identical float64 wind grid; compare the three ISEs (relative, max
    over the batch) and the divergence flags. Peers in ``info`` are compared the same way
    and reported, not gated (the float32 numba peer).

    Returns ``{"passed", "rtol", "n_flights", "reference", "n_diverged_reference", "peers":
    {name: {"passed", "max_rel": {key: r}, "diverged_equal"}}, "info": {...}}``. ``gains``
    must be float64 (x64 enabled)."""
    import jax.numpy as jnp

    import jaxquad as jq

    if jnp.asarray(gains.lambda_v).dtype != jnp.float64:
        raise ValueError("check_agreement: needs float64 gains (enable jax_enable_x64)")
    winds = bench_winds(n_flights)
    ref = jq.evaluate(gains, config, winds)
    ref = {k: np.asarray(getattr(ref, k)) for k in (*peers.COST_KEYS, "diverged")}
    grids = wind_grids(winds, config)
    kw = {"law": config.law, "dt": config.dt, "duration": config.duration}
    g = peer_gains(gains)
    out = {"reference": "jaxquad.evaluate float64", "rtol": rtol, "n_flights": n_flights}
    out["n_diverged_reference"] = int(ref["diverged"].sum())
    out["peers"] = {name: _compare(peer_fn(name)(g, grids, **kw), ref, rtol) for name in names}
    out["info"] = {name: _compare(peer_fn(name)(g, grids, **kw), ref, rtol) for name in info}
    out["passed"] = all(r["passed"] for r in out["peers"].values())
    return out


def check_scipy(law: int, gains) -> dict:
    """The check applied to the ``solve_ivp`` peer before it is timed (the gate).

    Its vector field and wiring are checked by a tight DOP853 run (rtol 1e-10, atol 1e-12)
    against the NumPy RK4 peer at dt = 2.5 ms over 2 s in a constant wind (smooth, so both
    converge to the same continuous loop): they must agree to 1e-6 relative. The timed
    configuration (RK45, rtol 1e-6, on the gusty timed flight) is not expected to match RK4
    to 1e-6; its difference from jaxquad's float64 ISE is reported, not gated."""
    c = SCIPY_CHECK
    n = round(c["duration"] / c["dt"])
    wind = np.broadcast_to(np.asarray(c["wind"], dtype=float), (1, n + 1, 3)).copy()
    g, kw = peer_gains(gains), {"law": law, "dt": c["dt"], "duration": c["duration"]}
    rk4 = float(peers.numpy_evaluate(g, wind, **kw)["ise"][0])
    tight = peers.scipy_solve_ivp_ise(
        g, wind[0], method="DOP853", rtol=c["rtol"], atol=c["atol"], **kw
    )
    r = float(rel(tight, rk4))
    return {
        "gate": (
            f"DOP853 rtol {c['rtol']:g} atol {c['atol']:g} vs NumPy RK4 dt {c['dt']:g} s, "
            f"{c['duration']:g} s, constant wind {list(c['wind'])} m/s"
        ),
        "rk4_ise": rk4,
        "dop853_ise": tight,
        "rel": r,
        "rtol": RTOL,
        "passed": bool(r <= RTOL),
    }
