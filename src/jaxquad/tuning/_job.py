"""The job file: a TOML schema read section by section into a frozen :class:`Job`.

Each section has one small parser that checks its keys and returns the ``Job`` fields it
defines; every error is a :class:`JobError` naming the key and what it accepts. Jobs come
from a file path or, by name, from the bundled jobs (the package data ``jaxquad.jobs``,
which is the repository's ``tuning/`` folder).

``[search]`` chooses the search phase's method, the GA or CMA-ES (docs/model.md §19);
``x64`` the job's dtype (``Job.dtype``, ``Job.precision``), its own whatever the
process's default. The value checks and :class:`JobError` are in ``_values``.

The reference paths (docs/model.md §4): the top-level keys ``paths`` (training) and
``heldout_paths`` (held-out evaluation), each a non-empty list of unique names of built-in
paths (``jaxquad._config.BUILTIN_PATHS``) or of the job's waypoint paths,
``[waypoints.NAME]`` tables with ``times = [t0, t1, ...]`` (at least 2, strictly
increasing, [s]) and ``points = [[x, y, z], ...]`` (one per time, [m]) flown through
:func:`jaxquad.waypoint_path`. ``paths`` defaults to ``[config.path]`` and
``heldout_paths`` to ``paths`` (a job without them flies the one path ``config.path`` as it
always did); ``config.path`` together with ``paths`` is an error, as are a waypoint path
that neither list names and ``config.path_params`` whose path (``config.path``) neither
list names. :meth:`Job.path_config` gives the config of any of a job's paths.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import os
import tomllib
from importlib import resources

import jax
import numpy as np

import jaxquad as jq
from jaxquad._cmaes import CMAParams
from jaxquad._config import BUILTIN_PATHS, PLANTS
from jaxquad._config import FIELDS as CONFIG_FIELDS
from jaxquad._ga import GAParams
from jaxquad.tuning._genome import LAW_GAINS
from jaxquad.tuning._values import JobError, _choice, _num, _pair, _reject_unknown, _seeds, _table

DEFAULT_BOUNDS = (0.1, 100.0)  # per tuned gain, docs/model.md §9
SCENARIOS = ("paper", "flight")
PLANT_DRAWS = ("uniform", "corners")  # [randomize] draw: inside the ranges, or at their ends
SEARCHES = ("ga", "cmaes")  # [search] method: jaxquad._ga, or the cmaes package (jaxquad._cmaes)
DEFAULT_SIGMA = 0.25  # [search] sigma: CMA-ES's initial step, a fraction of each log-bound width
WAYPOINT_KEYS = ("points", "times")  # the keys of each [waypoints.NAME]


@functools.cache
def waypoint(times: tuple, points: tuple):
    """The reference path of a job's ``[waypoints.NAME]`` (``times``, ``points``: tuples),
    :func:`jaxquad.waypoint_path` built once per definition: every caller (the job, the
    envelope) gets the same path object, so they share its compiled functions."""
    return jq.waypoint_path(times, points)


@dataclasses.dataclass(frozen=True)
class Job:
    """A validated tuning job (see ``tuning/*.toml``), frozen.

    Built by :func:`parse_job` (:func:`load_job`, :func:`find_job`); each field is the
    job file's key of the same meaning, defaults filled in. Sequences are tuples.

    Attributes:
        name: the job's name (default the file's stem), no '/'.
        laws: the laws flown, (1,), (2,) or (1, 2) (``laws = 1, 2 or "both"``).
        tune: the names of the tuned gains, in genome order (default the laws' gains,
            :data:`jaxquad.tuning.LAW_GAINS`).
        seed: the job's seed, >= 0: the training plants' draws and, unless
            ``search_seed``, the search's.
        x64: whether the job computes in float64 (:attr:`dtype`).
        config: the :class:`jaxquad.Config`: the scenario's preset with the [config]
            fields on top.
        base_gains: the gains the untuned fields keep ([gains], default the paper's).
        mean_speeds: the training and held-out mean wind speeds [m/s].
        train_seeds: the training gust seeds.
        heldout_seeds: the held-out gust seeds (disjoint from the training seeds).
        turbulence: the winds' I_h.
        direction: the winds' direction beta_w [rad].
        paths: the training path names, flown in this order (path-major batches).
        heldout_paths: the held-out path names.
        waypoints: (name, times, points) of each [waypoints.NAME], float tuples ([s], [m]).
        lower: the lower bound of each tuned gain, in ``tune``'s order.
        upper: the upper bound of each tuned gain.
        ga: the :class:`jaxquad._ga.GAParams` ([ga] population and operators).
        generations: of the search phase (either method), [ga] generations.
        checkpoint_every: generations / refinement steps between checkpoints.
        refine_steps: the refinement's most steps.
        learning_rate: Adam's learning rate on the log-gains.
        clip_norm: the global-norm clipping of the refinement's gradient.
        source_hash: sha256 of the job file's bytes: ties a checkpoint to its file.
        scenario: "paper" (``Config()``) or "flight" (``Config.flight()``).
        effort_weight: [objective] effort, the weight of the control effort.
        pitch_limit: [objective] pitch_limit [rad], > 0.
        pitch_weight: the weight of max(0, peak_pitch - pitch_limit)^2.
        roll_limit: [objective] roll_limit [rad], > 0.
        roll_weight: the weight of max(0, peak_roll - roll_limit)^2.
        saturation_weight: [objective] saturation, the weight of the saturated fraction.
        mass_scale_range: [randomize] mass_scale (low, high) of the training plants, or
            None.
        drag_scale_range: [randomize] drag_scale (low, high), or None.
        plant_draw: [randomize] draw, one of :data:`PLANT_DRAWS`: each factor uniform in
            its range, or one of its two ends (the four mass/drag corners of §20).
        search: [search] method, one of :data:`SEARCHES` ("ga" or "cmaes").
        search_seed: [search] seed; None: the job's seed.
        sigma: [search] sigma, CMA-ES's initial step as a fraction of each log-bound
            width, in (0, 1].
        backtracks: [refine] backtracks: halvings of a refinement step.
        heldout_delays: [heldout] delays [s], the job's config.delay first.
        heldout_plants: [heldout] plants, the job's config.plant first.
        config_fields: the [config] table's (field, value) pairs, sorted.
    """

    name: str
    laws: tuple
    tune: tuple
    seed: int
    x64: bool
    config: jq.Config
    base_gains: jq.Gains
    mean_speeds: tuple
    train_seeds: tuple
    heldout_seeds: tuple
    turbulence: float
    direction: float
    paths: tuple  # training path names, flown in this order (path-major batches)
    heldout_paths: tuple  # held-out path names
    waypoints: tuple  # (name, times, points) of each [waypoints.NAME], float tuples
    lower: tuple
    upper: tuple
    ga: GAParams
    generations: int  # of the search phase (either method), [ga] generations
    checkpoint_every: int
    refine_steps: int
    learning_rate: float
    clip_norm: float
    source_hash: str
    scenario: str = "paper"
    effort_weight: float = 0.0
    pitch_limit: float = 0.6
    pitch_weight: float = 0.0
    roll_limit: float = 0.6
    roll_weight: float = 0.0
    saturation_weight: float = 0.0
    mass_scale_range: tuple | None = None
    drag_scale_range: tuple | None = None
    plant_draw: str = "uniform"  # [randomize] draw, one of PLANT_DRAWS
    search: str = "ga"  # [search] method, one of SEARCHES
    search_seed: int | None = None  # [search] seed; None: the job's seed
    sigma: float = DEFAULT_SIGMA  # [search] sigma (cmaes)
    backtracks: int = 3  # [refine] backtracks: halvings of a refinement step
    heldout_delays: tuple = ()  # [heldout] delays [s], the job's config.delay first
    heldout_plants: tuple = ()  # [heldout] plants, the job's config.plant first
    config_fields: tuple = ()  # the [config] table's (field, value) pairs, sorted

    @property
    def search_key(self) -> int:
        """The search's seed: ``[search] seed``, else the job's ``seed`` (which also draws
        the training plants, so another search seed flies the same training batch)."""
        return self.seed if self.search_seed is None else self.search_seed

    @property
    def cma(self) -> CMAParams:
        """The CMA-ES settings: ``[ga] population`` samples a generation, ``sigma``."""
        return CMAParams(pop_size=self.ga.pop_size, sigma=self.sigma)

    def search_settings(self) -> dict:
        """The search phase's settings, JSON-able (checkpoint meta, summary.json)."""
        out = {"method": self.search, "seed": self.search_key}
        if self.search == "cmaes":
            out["sigma"] = self.sigma
        return out

    @property
    def dtype(self) -> np.dtype:
        """The job's float dtype, its own whatever the process's default: float64 with
        ``x64 = true``, else float32 (docs/model.md §19)."""
        return np.dtype(np.float64 if self.x64 else np.float32)

    def precision(self):
        """A context in which JAX computes in the job's dtype: ``jax.enable_x64(x64)``,
        scoped to the block (the process's global flag is left as it is). Everything the
        job builds and flies runs inside it (docs/model.md §19)."""
        return jax.enable_x64(self.x64)

    def path_config(self, name: str, plant: str | None = None) -> jq.Config:
        """The job's config flying one of its paths.

        Args:
            name: a built-in path or one of the job's waypoint paths.
            plant: the plant (default the job's own; :meth:`plant_config`).

        Returns:
            The config itself for its own ``config.path`` (path_params included), else
            the config with that path and no path_params.
        """
        base = self.config if plant is None else self.plant_config(plant)
        if isinstance(base.path, str) and name == base.path:
            return base
        for wp_name, times, points in self.waypoints:
            if wp_name == name:
                return base.replace(path=waypoint(times, points), path_params=())
        return base.replace(path=name, path_params=())

    def plant_config(self, plant: str) -> jq.Config:
        """The job's config on a plant.

        Args:
            plant: one of ``jaxquad._config.PLANTS``.

        Returns:
            The config itself for its own plant, else the scenario's preset on that plant
            with the job's [config] fields on top (the flight preset's side-slip loop
            belongs to the rigid body, docs/model.md §17).
        """
        if plant == self.config.plant:
            return self.config
        fields = dict(self.config_fields, plant=plant)
        if self.scenario == "flight":
            return jq.Config.flight(**fields)
        return jq.Config(**fields)


SECTIONS = {
    "": {
        "name", "laws", "tune", "seed", "x64", "config", "wind", "bounds", "ga", "refine",
        "gains", "scenario", "objective", "randomize", "paths", "heldout_paths", "waypoints",
        "search", "heldout",
    },
    "heldout": {"delays", "plants"},
    "search": {"method", "seed", "sigma"},
    "wind": {"mean_speeds", "train_seeds", "heldout_seeds", "turbulence", "direction"},
    "ga": {"population", "generations", "checkpoint_every", *GAParams._fields} - {"pop_size"},
    "refine": {"steps", "learning_rate", "clip_norm", "backtracks"},
    "objective": {
        "effort", "pitch_limit", "pitch_weight", "roll_limit", "roll_weight", "saturation",
    },
    "randomize": {"mass_scale", "drag_scale", "draw"},
    "waypoints": set(WAYPOINT_KEYS),  # the keys of each [waypoints.NAME]
}  # fmt: skip


def _check_keys(section, table) -> None:
    if not isinstance(table, dict):
        raise JobError(f"{section}: expected a table")
    _reject_unknown(section, table, sorted(SECTIONS[section]))


# --------------------------------------------------------------------------- sections


def _identity(raw, default_name) -> dict:
    """name, laws, tune, seed, x64, scenario (the top-level keys)."""
    name = raw.get("name", default_name)
    if not isinstance(name, str) or not name or "/" in name:
        raise JobError(f"name: expected a non-empty string without '/', got {name!r}")
    laws_raw = raw.get("laws", "both")
    if laws_raw not in (1, 2, "both") or isinstance(laws_raw, bool):
        raise JobError(f'laws: accepted 1, 2 or "both", got {laws_raw!r}')
    tune = raw.get("tune", list(LAW_GAINS[laws_raw]))
    if not isinstance(tune, list) or not tune or any(t not in jq.Gains._fields for t in tune):
        raise JobError(f"tune: expected a non-empty list of gain names from {jq.Gains._fields}")
    if len(set(tune)) != len(tune):
        raise JobError("tune: gain names must be unique")
    x64 = raw.get("x64", False)
    if not isinstance(x64, bool):
        raise JobError(f"x64: expected true or false, got {x64!r}")
    scenario = raw.get("scenario", "paper")
    if scenario not in SCENARIOS:
        raise JobError(f'scenario: accepted "paper" or "flight", got {scenario!r}')
    laws = (1, 2) if laws_raw == "both" else (laws_raw,)
    seed = _num("seed", raw.get("seed", 0), lo=0, integer=True)
    return dict(name=name, laws=laws, tune=tuple(tune), seed=seed, x64=x64, scenario=scenario)


def _config_section(raw, scenario) -> dict:
    """[config]: Config fields over the scenario's preset (docs/model.md §17)."""
    cfg_raw = _table(raw, "config", "a table of Config fields")
    _reject_unknown("config", cfg_raw, CONFIG_FIELDS)
    if "law" in cfg_raw:
        raise JobError("config.law: set the job's laws with the top-level key 'laws'")
    try:
        config = (jq.Config.flight if scenario == "flight" else jq.Config)(**cfg_raw)
    except (ValueError, TypeError) as e:
        raise JobError(str(e)) from None
    return dict(config=config, config_fields=tuple(sorted(cfg_raw.items())))


def _heldout_section(raw, config) -> dict:
    """[heldout]: the delays [s] and plants the held-out tables fly besides the job's own
    (docs/tuning.md); each delay a multiple of dt within the delay line the tables size
    to the longest, each plant one of PLANTS."""
    sec = raw.get("heldout", {})
    delays = sec.get("delays", [config.delay])
    if not isinstance(delays, list) or not delays:
        raise JobError("heldout.delays: expected a non-empty list of delays [s]")
    delays = [float(_num(f"heldout.delays[{i}]", d, lo=0)) for i, d in enumerate(delays)]
    for d in delays:
        try:
            config.replace(control="sampled" if d > 0 else config.control, delay=d)
        except ValueError as e:
            raise JobError(f"heldout.delays: {e}") from None
    plants = sec.get("plants", [config.plant])
    if not isinstance(plants, list) or not plants or any(p not in PLANTS for p in plants):
        raise JobError(f"heldout.plants: expected a non-empty list from {list(PLANTS)}")
    order = lambda xs, first: (first, *dict.fromkeys(x for x in xs if x != first))  # noqa: E731
    return dict(
        heldout_delays=order(delays, config.delay), heldout_plants=order(plants, config.plant)
    )


def _waypoint_table(name, table) -> tuple:
    """One [waypoints.NAME]: (name, times, points) as float tuples, validated."""
    key = f"waypoints.{name}"
    form = "times = [t0, t1, ...] and points = [[x, y, z], ...]"
    if not isinstance(table, dict):
        raise JobError(f"{key}: expected a table with {form}")
    if not name:
        raise JobError("waypoints: a waypoint path needs a non-empty name")
    if name in BUILTIN_PATHS:
        raise JobError(f"{key}: {name!r} is a built-in path; choose another name")
    _reject_unknown(key, table, WAYPOINT_KEYS)
    for k in ("times", "points"):
        if k not in table:
            raise JobError(f"{key}.{k}: missing; a waypoint path needs {form}")
    times = table["times"]
    if not isinstance(times, list) or len(times) < 2:
        raise JobError(
            f"{key}.times: expected a list of at least 2 strictly increasing times [s], "
            f"got {times!r}"
        )
    times = tuple(float(_num(f"{key}.times[{i}]", t)) for i, t in enumerate(times))
    for i in range(1, len(times)):
        if not times[i] > times[i - 1]:
            raise JobError(
                f"{key}.times[{i}]: times must be strictly increasing, got {times[i]:g} "
                f"after {times[i - 1]:g}"
            )
    points = table["points"]
    if not isinstance(points, list) or len(points) != len(times):
        got = f"{len(points)} points" if isinstance(points, list) else repr(points)
        raise JobError(
            f"{key}.points: expected {len(times)} points [x, y, z] [m], one per time, got {got}"
        )
    rows = []
    for i, p in enumerate(points):
        if not isinstance(p, list) or len(p) != 3:
            raise JobError(f"{key}.points[{i}]: expected [x, y, z] [m], got {p!r}")
        rows.append(tuple(float(_num(f"{key}.points[{i}][{j}]", v)) for j, v in enumerate(p)))
    try:
        waypoint(times, tuple(rows))
    except ValueError as e:
        raise JobError(f"{key}: {e}") from None
    return name, times, tuple(rows)


def _path_names(key, value, accepted) -> tuple:
    """A non-empty list of unique path names from ``accepted``."""
    shown = ", ".join(accepted)
    if not isinstance(value, list) or not value:
        raise JobError(f"{key}: expected a non-empty list of path names; accepted: {shown}")
    for i, name in enumerate(value):
        if not isinstance(name, str) or name not in accepted:
            raise JobError(f"{key}[{i}]: unknown path {name!r}; accepted: {shown}")
    if len(set(value)) != len(value):
        raise JobError(f"{key}: path names must be unique")
    return tuple(value)


def _paths_section(raw, config) -> dict:
    """paths, heldout_paths and [waypoints.NAME] (the reference paths of §4)."""
    wp_raw = _table(raw, "waypoints", "a table of [waypoints.NAME] tables (times, points)")
    waypoints = tuple(_waypoint_table(name, table) for name, table in wp_raw.items())
    if "paths" in raw and "path" in raw.get("config", {}):
        raise JobError(
            "config.path: set the training paths with the top-level key 'paths' "
            "(config.path is only its default)"
        )
    accepted = (*BUILTIN_PATHS, *(w[0] for w in waypoints))
    paths = _path_names("paths", raw.get("paths", [config.path]), accepted)
    heldout = _path_names("heldout_paths", raw.get("heldout_paths", list(paths)), accepted)
    flown = set(paths) | set(heldout)
    for name, _, _ in waypoints:
        if name not in flown:
            raise JobError(f"waypoints.{name}: not flown; name it in paths or heldout_paths")
    if config.path_params and config.path not in flown:
        raise JobError(
            f"config.path_params: they apply to config.path ({config.path!r}), which is in "
            "neither paths nor heldout_paths"
        )
    return dict(paths=paths, heldout_paths=heldout, waypoints=waypoints)


def _objective_section(raw) -> dict:
    """[objective]: effort, pitch-limit, roll-limit and saturation terms of the flight cost
    (docs/tuning.md)."""
    obj = raw.get("objective", {})
    limit = obj.get("pitch_limit", 0.6)
    return dict(
        effort_weight=float(_num("objective.effort", obj.get("effort", 0.0), lo=0)),
        pitch_limit=float(_num("objective.pitch_limit", limit, lo=0, open_lo=True)),
        pitch_weight=float(_num("objective.pitch_weight", obj.get("pitch_weight", 0.0), lo=0)),
        roll_limit=float(
            _num("objective.roll_limit", obj.get("roll_limit", 0.6), lo=0, open_lo=True)
        ),
        roll_weight=float(_num("objective.roll_weight", obj.get("roll_weight", 0.0), lo=0)),
        saturation_weight=float(_num("objective.saturation", obj.get("saturation", 0.0), lo=0)),
    )


def _randomize_section(raw) -> dict:
    """[randomize]: ranges of the training plants' mass and drag scales (§15, §19)."""
    rnd = raw.get("randomize", {})
    out = {}
    for key, field in (("mass_scale", "mass_scale_range"), ("drag_scale", "drag_scale_range")):
        v = rnd.get(key)
        out[field] = None if v is None else _pair(f"randomize.{key}", v, strict=False)
    out["plant_draw"] = _choice("randomize.draw", rnd.get("draw", PLANT_DRAWS[0]), PLANT_DRAWS)
    return out


def _gains_section(raw) -> dict:
    """[gains]: fixed values of gains (the untuned ones keep them; default the paper's)."""
    gains_raw = _table(raw, "gains", "a table of fixed gain values")
    _reject_unknown("gains", gains_raw, jq.Gains._fields, "unknown gain; accepted")
    for k, v in gains_raw.items():
        _num(f"gains.{k}", v, lo=0, open_lo=True)
    return dict(base_gains=jq.Gains.from_dict(gains_raw))


def _wind_section(raw) -> dict:
    """[wind]: training and held-out batches (mean speeds x gust seeds, docs/model.md §3)."""
    wind = raw.get("wind", {})
    speeds = wind.get("mean_speeds", [0.0, 1.0, 5.0, 10.0])
    if not isinstance(speeds, list) or not speeds:
        raise JobError("wind.mean_speeds: expected a non-empty list of speeds [m/s]")
    train = _seeds("wind.train_seeds", wind.get("train_seeds", [0, 1, 2, 3]))
    held = _seeds("wind.heldout_seeds", wind.get("heldout_seeds", "1000-1015"))
    if set(train) & set(held):
        raise JobError("wind.heldout_seeds: must not overlap wind.train_seeds")
    return dict(
        mean_speeds=tuple(float(_num("wind.mean_speeds[]", s, lo=0)) for s in speeds),
        train_seeds=train,
        heldout_seeds=held,
        turbulence=float(_num("wind.turbulence", wind.get("turbulence", 0.2), lo=0)),
        direction=float(_num("wind.direction", wind.get("direction", math.pi / 2))),
    )


def _bounds_section(raw, tune) -> dict:
    """[bounds]: [low, high] per tuned gain (default DEFAULT_BOUNDS)."""
    bounds_raw = _table(raw, "bounds", "a table of [low, high] per gain")
    _reject_unknown("bounds", bounds_raw, tune, "not a tuned gain; tuned")
    pairs = [
        _pair(f"bounds.{n}", bounds_raw.get(n, list(DEFAULT_BOUNDS)), strict=True) for n in tune
    ]
    return dict(lower=tuple(p[0] for p in pairs), upper=tuple(p[1] for p in pairs))


def _ga_section(raw) -> dict:
    """[ga]: population and generations (the search phase's budget, whichever its
    method), the checkpoint interval and the GA's operators (GAParams fields)."""
    ga_raw = dict(raw.get("ga", {}))
    pop = _num("ga.population", ga_raw.pop("population", 64), lo=4, integer=True)
    gens = _num("ga.generations", ga_raw.pop("generations", 30), lo=1, integer=True)
    every = _num("ga.checkpoint_every", ga_raw.pop("checkpoint_every", 5), lo=1, integer=True)
    ga_kw = {}
    for k, v in ga_raw.items():
        is_int = isinstance(getattr(GAParams(), k), int)
        ga_kw[k] = _num(f"ga.{k}", v, lo=0, integer=is_int)
        if k in ("crossover_rate", "mutation_rate", "mutation_decay") and v > 1:
            raise JobError(f"ga.{k}: accepted range [0, 1], got {v!r}")
    ga = GAParams(pop_size=pop, **ga_kw)
    if not 0 <= ga.n_elite < pop:
        raise JobError(f"ga.n_elite: accepted range [0, population), got {ga.n_elite}")
    if not 1 <= ga.tournament_size <= pop:
        raise JobError(
            f"ga.tournament_size: accepted range [1, population], got {ga.tournament_size}"
        )
    return dict(ga=ga, generations=gens, checkpoint_every=every)


def _search_section(raw) -> dict:
    """[search]: the search phase before the refinement (docs/model.md §19): ``method``
    "ga" (default) or "cmaes", its ``seed`` (default the job's) and CMA-ES's ``sigma``.
    Both methods search the same log-gain box with ``[ga] population`` x ``generations``
    evaluations; the other [ga] keys are the GA's operators."""
    sec = raw.get("search", {})
    method = _choice("search.method", sec.get("method", "ga"), SEARCHES)
    seed = sec.get("seed")
    if seed is not None:
        seed = _num("search.seed", seed, lo=0, integer=True)
    sigma = float(_num("search.sigma", sec.get("sigma", DEFAULT_SIGMA), lo=0, open_lo=True))
    if sigma > 1:
        raise JobError(f"search.sigma: accepted range (0, 1] (a fraction of each log-bound "
                       f"width), got {sec['sigma']!r}")  # fmt: skip
    return dict(search=method, search_seed=seed, sigma=sigma)


def with_search(job: Job, method=None, seed=None) -> Job:
    """A job with its search method and/or search seed replaced.

    What ``jaxquad tune --search --search-seed`` does; the checkpoint records them, so a
    resume with others is refused.

    Args:
        job: the job.
        method: the search method, one of :data:`SEARCHES` (None: keep the job's).
        seed: the search seed, an integer >= 0 (None: keep the job's).

    Returns:
        The new :class:`Job` (``source_hash`` unchanged).

    Raises:
        JobError: for an unknown method or a bad seed.
    """
    if method is not None:
        _choice("search.method", method, SEARCHES)
    if seed is not None:
        _num("search.seed", seed, lo=0, integer=True)
    return dataclasses.replace(
        job,
        search=job.search if method is None else method,
        search_seed=job.search_seed if seed is None else seed,
    )


def _refine_section(raw) -> dict:
    """[refine]: the refinement's steps, Adam's learning rate, the gradient clipping norm
    and the halvings a step may try before it is rejected (``_refine``)."""
    ref = raw.get("refine", {})
    lr = ref.get("learning_rate", 0.02)
    return dict(
        refine_steps=_num("refine.steps", ref.get("steps", 40), lo=0, integer=True),
        learning_rate=float(_num("refine.learning_rate", lr, lo=0, open_lo=True)),
        clip_norm=float(_num("refine.clip_norm", ref.get("clip_norm", 1.0), lo=0, open_lo=True)),
        backtracks=_num("refine.backtracks", ref.get("backtracks", 3), lo=0, integer=True),
    )


# --------------------------------------------------------------------------- jobs


def parse_job(raw: dict, default_name: str, raw_bytes: bytes = b"") -> Job:
    """Validate a parsed TOML job, section by section.

    Args:
        raw: the parsed TOML (``tomllib.loads``).
        default_name: the job's name when ``raw`` has no ``name``.
        raw_bytes: the file's bytes: they give the job's source hash, which ties a
            checkpoint to the file that made it.

    Returns:
        The validated :class:`Job`.

    Raises:
        JobError: naming the first bad key and what it accepts.
    """
    _check_keys("", raw)
    for s in ("wind", "ga", "refine", "objective", "randomize", "search", "heldout"):
        _check_keys(s, raw.get(s, {}))
    kw = _identity(raw, default_name)
    kw.update(_config_section(raw, kw["scenario"]))
    kw.update(_heldout_section(raw, kw["config"]))
    kw.update(_paths_section(raw, kw["config"]))
    kw.update(_objective_section(raw))
    kw.update(_randomize_section(raw))
    kw.update(_gains_section(raw))
    kw.update(_wind_section(raw))
    kw.update(_bounds_section(raw, kw["tune"]))
    kw.update(_ga_section(raw))
    kw.update(_search_section(raw))
    kw.update(_refine_section(raw))
    return Job(**kw, source_hash=hashlib.sha256(raw_bytes).hexdigest())


def _parse_bytes(raw_bytes: bytes, where: str, default_name: str) -> Job:
    try:
        raw = tomllib.loads(raw_bytes.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise JobError(f"{where}: not valid TOML ({e})") from None
    return parse_job(raw, default_name, raw_bytes)


def load_job(path: str) -> Job:
    """Parse and validate a TOML job file.

    Args:
        path: the file; its stem is the job's default name.

    Returns:
        The validated :class:`Job`.

    Raises:
        JobError: for a file that cannot be read or is not valid TOML, or naming the
            first bad key.
    """
    try:
        with open(path, "rb") as fh:
            raw_bytes = fh.read()
    except OSError as e:
        raise JobError(f"{path}: cannot read ({e.strerror})") from None
    return _parse_bytes(raw_bytes, path, os.path.splitext(os.path.basename(path))[0])


def bundled_jobs() -> tuple[str, ...]:
    """The jobs installed with the package (``jaxquad tune NAME``).

    Returns:
        Their names, sorted (the ``*.toml`` files of the package data ``jaxquad.jobs``,
        without the suffix).
    """
    folder = resources.files("jaxquad.jobs")
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


def _raw_bytes(spec: str) -> tuple[bytes, str, str]:
    """(the TOML bytes, where they come from, the default name) of a job file or a
    bundled job's name."""
    if os.path.isfile(spec):
        try:
            with open(spec, "rb") as fh:
                return fh.read(), spec, os.path.splitext(os.path.basename(spec))[0]
        except OSError as e:
            raise JobError(f"{spec}: cannot read ({e.strerror})") from None
    names = bundled_jobs()
    if spec in names:
        resource = resources.files("jaxquad.jobs") / f"{spec}.toml"
        return resource.read_bytes(), f"bundled job {spec}", spec
    raise JobError(
        f"job: {spec!r} is neither a file nor a bundled job; bundled: {', '.join(names)}"
    )


def with_overrides(spec: str, name: str, overrides: dict) -> Job:
    """A variant of a job for a study: some keys replaced, renamed, validated like a file.

    Args:
        spec: a job file or a bundled job's name.
        name: the variant's name.
        overrides: {dotted key: value} into the job's tables, e.g. ``{"ga.population":
            32, "wind.train_seeds": "0-7"}``.

    Returns:
        The validated :class:`Job`; its source hash is that of the job's bytes and the
        overrides, so its checkpoints are its own.

    Raises:
        JobError: for an unknown ``spec``, an override through a key that is not a table,
            or a bad value.
    """
    raw_bytes, where, _ = _raw_bytes(spec)
    raw = tomllib.loads(raw_bytes.decode())
    for key, value in overrides.items():
        *tables, leaf = key.split(".")
        node = raw
        for t in tables:
            node = node.setdefault(t, {})
            if not isinstance(node, dict):
                raise JobError(f"{where}: override {key!r}: {t!r} is not a table")
        node[leaf] = value
    raw["name"] = name
    tag = repr(sorted(overrides.items())).encode()
    return parse_job(raw, name, raw_bytes + b"\n# overrides " + tag)


def find_job(spec: str) -> Job:
    """The job a command line names: an existing file, else a bundled job.

    Args:
        spec: a path to a TOML job file, or a bundled job's name (``paper``, ...,
            :func:`bundled_jobs`).

    Returns:
        The validated :class:`Job`.

    Raises:
        JobError: when ``spec`` is neither a file nor a bundled job (the message lists
            the bundled ones), or as :func:`load_job` does.
    """
    if os.path.isfile(spec):
        return load_job(spec)
    names = bundled_jobs()
    if spec in names:
        resource = resources.files("jaxquad.jobs") / f"{spec}.toml"
        return _parse_bytes(resource.read_bytes(), f"bundled job {spec}", spec)
    raise JobError(
        f"job: {spec!r} is neither a file nor a bundled job; bundled: {', '.join(names)}"
    )
