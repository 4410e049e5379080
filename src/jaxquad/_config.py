"""Every fixed setting of the closed loop (docs/model.md §2-10), validated on construction.

``Config`` is a frozen, hashable dataclass registered as a *static* pytree: it has no
array leaves, so it passes through ``jit``, ``vmap`` and ``grad`` untouched and a jitted
function compiles once per distinct ``Config``. Physical constants that one may want to
randomise (mass, inertia, gravity, drag) are also collected by :meth:`Config.physical`
into :class:`Physical`, a NamedTuple of arrays that can be ``vmap``-ed (domain
randomisation), gymnax-style.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp


class Option(NamedTuple):
    """A model option: the values a Config field accepts (its default first) and what they
    mean, in one line. Config's validation, the command's flags (choices and --help) and
    the options table of docs/model.md §1 all read :data:`OPTIONS`."""

    values: tuple
    help: str


OPTIONS = {
    "plant": Option(
        ("nonholonomic", "rigid-body"),
        "the vehicle: the paper's control model (eqs. 22-26), or the 6-DOF rigid body (eqs. 20-21)",
    ),
    "wind_coupling": Option(
        ("along-heading", "air-relative"),
        "the velocity the loops act on: the ground velocity, or the air velocity (the "
        "fixed-wing wind triangle)",
    ),
    "lateral": Option(
        ("none", "ground", "air"),
        "the rigid body's side-slip loop: roll held at zero, or bank to cancel the ground "
        "or the air side-slip (a coordinated turn)",
    ),
    "lateral_rate": Option(
        ("measured", "command"),
        "the turn rate of the bank's centripetal term: psi_dot, or the heading command's",
    ),
    "ii_form": Option(
        ("derived", "paper"),
        "the I&I speed law: re-derived (the designed poles), or eq. 40 as printed",
    ),
    "ii_drag": Option(
        ("none", "nominal", "observer"),
        "the I&I law's model: drag-free, with the nominal drag (no steady speed deficit at "
        "that drag), or with a disturbance observer's estimate (none at any drag)",
    ),
    "law2_a_form": Option(("derived", "paper"), "law 2's A_i: derived, or as printed (eq. 17)"),
    "law2_integral": Option(
        ("paper", "exact"),
        "law 2's integral: eq. 19 as printed, or eq. 18 integrated exactly on any path",
    ),
    "law2_start": Option(
        ("reference", "bumpless"),
        "law 2's Delta0: zero, or the velocity the loops act on at t = 0",
    ),
    "law1_start": Option(
        ("reference", "bumpless"),
        "law 1's start: from the reference, or from the flown velocity, fading in law1_fade",
    ),
    "start": Option(("hover", "trim"), "the start: at rest, or trimmed on the path"),
    "actuators": Option(
        ("ideal", "rotors"),
        "the actuators: the demand itself, or four rotors (X mixer, limits, motor lag)",
    ),
    "control": Option(
        ("continuous", "sampled"), "the controller: continuous, or sampled every dt (and delayed)"
    ),
}
PLANTS = OPTIONS["plant"].values
LAWS = (1, 2)
BUILTIN_PATHS = ("helix", "figure8", "line")
# docs/model.md §7: which wind coupling each side-slip loop takes on the rigid body
LATERAL_COUPLING = {"none": "along-heading", "ground": "along-heading", "air": "air-relative"}

# docs/model.md §17: the fields the "flight" preset sets (everything else stays default).
FLIGHT_PRESET = {
    "wind_coupling": "air-relative",
    "start": "trim",
    "law2_start": "bumpless",
    "law2_integral": "exact",
    "law1_start": "bumpless",
    "actuators": "rotors",
    "control": "sampled",
    "delay": 0.02,
    "altitude_ki": 8.0,
}
# docs/model.md §17: what the preset adds on the rigid body (its default plant); with
# plant="nonholonomic" the preset is FLIGHT_PRESET alone, the idealisation of before.
FLIGHT_RIGID_BODY = {
    "plant": "rigid-body",
    "lateral": "air",
    "lateral_gain": 1.0,
    "lateral_rate": "command",
    "bank_limit": 0.6,
    "lateral_drag_ff": 1.0,
    "kp_phi": 64.0,
    "kd_phi": 16.0,
}


class Physical(NamedTuple):
    """Vehicle constants (paper Table I, docs/model.md §2), as arrays: vmap-able.

    The defaults are the nominal vehicle, declared here once; the Config's fields of the
    same names default to them. Each field is a scalar (one vehicle) or an array with
    batch axes (one vehicle per flight, e.g. from :func:`scaled_physical`).

    Attributes:
        mass: vehicle mass m [kg] (0.429).
        ix: roll moment of inertia [kg m^2] (0.0022).
        iy: pitch moment of inertia [kg m^2] (0.0029).
        iz: yaw moment of inertia [kg m^2] (0.0048).
        gravity: g [m/s^2] (9.81).
        drag_x: linear drag per unit mass on the air-relative velocity, x axis [1/s] (0.35).
        drag_y: the same along y [1/s] (0.35).
        drag_z: the same along z [1/s] (0.10).
    """

    mass: Any = 0.429
    ix: Any = 0.0022
    iy: Any = 0.0029
    iz: Any = 0.0048
    gravity: Any = 9.81
    drag_x: Any = 0.35
    drag_y: Any = 0.35
    drag_z: Any = 0.10


_NOMINAL = Physical()  # the nominal vehicle's constants, the Config's defaults


def _positive(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"config.{name}: must be a number > 0, got {value!r}")
    if not math.isfinite(value) or value <= 0:
        raise ValueError(
            f"config.{name}: must be finite and > 0 (accepted range (0, inf)), got {value!r}"
        )


def _nonnegative(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"config.{name}: must be a number >= 0, got {value!r}")
    if not math.isfinite(value) or value < 0:
        raise ValueError(
            f"config.{name}: must be finite and >= 0 (accepted range [0, inf)), got {value!r}"
        )


def _choice(name: str, value, accepted) -> None:
    if value not in accepted or isinstance(value, bool):
        shown = ", ".join(repr(a) for a in accepted)
        raise ValueError(f"config.{name}: unknown value {value!r}; accepted: {shown}")


@dataclasses.dataclass(frozen=True)
class Config:
    """Fixed settings of one closed-loop scenario; all units SI, angles in radians.

    A frozen, hashable dataclass, validated on construction and registered as a static
    pytree (a jitted function compiles once per distinct Config). The model options'
    accepted values are :data:`OPTIONS` (the first the default); :meth:`flight` turns the
    flight scenario's fields (docs/model.md §12-17) on together. On the rigid body
    ``wind_coupling`` names the velocity the loops act on: "along-heading" (ground) with
    ``lateral`` "none" or "ground", "air-relative" (air) with ``lateral="air"``.

    Attributes:
        plant: "nonholonomic" (default; the paper's control model, eqs. 22-26) or
            "rigid-body" (the 6-DOF rigid body, eqs. 20-21).
        wind_coupling: "along-heading" (default) or "air-relative": the velocity the loops
            act on, the ground or the air velocity (docs/model.md §1-7).
        law: the guidance law, 1 (eq. 8) or 2 (eqs. 15-19).
        ii_form: "derived" (default) or "paper": the I&I speed law re-derived, or eq. 40
            as printed.
        law2_start: "reference" (default) or "bumpless": law 2's Delta0, zero or Delta(t0)
            (the velocity the loops act on at t = 0).
        law2_a_form: "derived" (default) or "paper": law 2's A_i as printed (eq. 17).
        law2_integral: "paper" (default; eq. 19 as printed) or "exact" (eq. 18 integrated
            exactly on any path; needs ``law2_a_form="derived"``).
        law1_start: "reference" (default) or "bumpless": law 1 starts from the flown
            velocity, fading in over ``law1_fade``.
        law1_fade: law 1's bumpless fade time constant [s], > 0.
        ii_drag: "none" (default; the drag-free I&I model), "nominal" (with the nominal
            drag: no steady speed deficit at that drag) or "observer" (with the estimate
            of a first-order disturbance observer: none at any drag); both need
            ``ii_form="derived"`` (docs/model.md §7).
        observer_bandwidth: gamma_d, the disturbance observer's bandwidth [1/s], > 0
            (``ii_drag="observer"``).
        start: "hover" (default; at rest) or "trim" (already flying the reference at t = 0).
        actuators: "ideal" (default; the demand itself) or "rotors" (X mixer, thrust limits,
            motor lag).
        control: "continuous" (default) or "sampled" (zero-order hold at 1/dt, delayed by
            ``delay``).
        delay: the control delay [s], >= 0, a whole multiple of dt, sampled control only;
            it also sizes the delay line, so ``rollout``/``evaluate`` may fly any delay up
            to it, a traced index (docs/model.md §14).
        mass_scale: the plant's mass and inertias relative to the nominal vehicle the
            controller knows, > 0 (docs/model.md §15).
        drag_scale: the plant's drag relative to the nominal vehicle, > 0.
        altitude_ki: the altitude integral gain [1/s^3], >= 0 (0: no integral).
        lateral: the rigid body's side-slip loop (docs/model.md §7): "none" (default; roll
            held at zero), "ground" or "air" (bank to cancel the ground or the air
            side-slip, a coordinated turn); anything but "none" needs the rigid body.
        lateral_gain: the side-slip feedback k_y [1/s], > 0.
        bank_limit: the bank command limit phi_max [rad], in (0, pi/2).
        lateral_drag_ff: k_ff, the weight of the lateral-drag feed-forward, >= 0.
        lateral_rate: "measured" (default; psi_dot) or "command" (the heading filter's
            chi_d_dot): the turn rate r of the bank's centripetal term.
        arm_length: the rotors' arm length [m] (``actuators="rotors"``).
        thrust_to_weight: a rotor's thrust limit T_max as a multiple of m g / 4.
        yaw_moment_ratio: the rotors' yaw moment per unit thrust [m].
        motor_time_constant: the motor lag [s].
        path: "helix" (default), "figure8", "line", or any callable ``t -> (3,)`` position
            [m] such as :func:`jaxquad.waypoint_path`.
        path_params: overrides of a built-in path's parameters, e.g. ``{"radius": 3.0}``
            (stored as a sorted tuple of pairs).
        initial_offset: the start position minus p_ref(0), three numbers [m].
        duration: T [s]; T / dt must be a positive integer.
        dt: the RK4 step [s].
        mass: the nominal vehicle's mass [kg] (paper Table I; default
            ``Physical().mass``).
        ix: the nominal roll inertia [kg m^2].
        iy: the nominal pitch inertia [kg m^2].
        iz: the nominal yaw inertia [kg m^2].
        gravity: g [m/s^2].
        drag_x: the nominal linear drag per unit mass along x [1/s] (docs/model.md §2).
        drag_y: the same along y [1/s].
        drag_z: the same along z [1/s].
        kp_phi: the roll loop's proportional gain [1/s^2] (docs/model.md §7).
        kd_phi: the roll loop's derivative gain [1/s].
        kp_z: the altitude loop's proportional gain [1/s^2].
        kd_z: the altitude loop's derivative gain [1/s].
        kp_psi: the yaw loop's proportional gain [1/s^2].
        kd_psi: the yaw loop's derivative gain [1/s].
        filter_bandwidth: the third-order command filters' bandwidth [rad/s].
        v_min: the heading gate's speed [m/s]: the heading command is held below it.
        cos_floor: the floor of cos(phi) cos(theta) in the altitude law, in (0, 1].
        thrust_min_g: the altitude law's lowest thrust, a multiple of m g (>= 0, below
            ``thrust_max_g``).
        thrust_max_g: its highest thrust, a multiple of m g.
        max_position_error: the divergence limit on ||p - p_ref|| [m] (docs/model.md §8).
        max_tilt: the divergence limit on |phi| and |theta| [rad].
        penalty: the ISE of a diverged flight [m^2]; must exceed
            ``max_position_error**2``.

    Raises:
        ValueError: on construction, naming the field (``config.NAME: ...``) and what it
            accepts: an unknown option value, a number out of range, an option pairing
            that does not exist (e.g. a side-slip loop on the nonholonomic plant), T / dt
            not an integer, or a delay that is not a whole multiple of dt or needs
            sampled control.
    """

    plant: str = "nonholonomic"
    wind_coupling: str = "along-heading"
    law: int = 1
    ii_form: str = "derived"
    law2_start: str = "reference"
    law2_a_form: str = "derived"
    law2_integral: str = "paper"
    law1_start: str = "reference"
    law1_fade: float = 2.0
    ii_drag: str = "none"
    observer_bandwidth: float = 2.0
    # flight scenario, docs/model.md §12-16 (defaults keep the idealised loop exactly)
    start: str = "hover"
    actuators: str = "ideal"
    control: str = "continuous"
    delay: float = 0.0
    mass_scale: float = 1.0
    drag_scale: float = 1.0
    altitude_ki: float = 0.0
    # side-slip loop of the rigid body, docs/model.md §7 (the default keeps roll at zero)
    lateral: str = "none"
    lateral_gain: float = 3.0
    bank_limit: float = 0.6
    lateral_drag_ff: float = 1.0
    lateral_rate: str = "measured"
    arm_length: float = 0.18
    thrust_to_weight: float = 2.0
    yaw_moment_ratio: float = 0.016
    motor_time_constant: float = 0.03
    path: str | Callable = "helix"
    path_params: Any = ()
    initial_offset: tuple = (0.0, 0.0, 0.0)
    duration: float = 30.0
    dt: float = 0.005
    # vehicle, paper Table I; drag per docs/model.md §2 (the values: Physical's defaults)
    mass: float = _NOMINAL.mass
    ix: float = _NOMINAL.ix
    iy: float = _NOMINAL.iy
    iz: float = _NOMINAL.iz
    gravity: float = _NOMINAL.gravity
    drag_x: float = _NOMINAL.drag_x
    drag_y: float = _NOMINAL.drag_y
    drag_z: float = _NOMINAL.drag_z
    # fixed loop gains, docs/model.md §7
    kp_phi: float = 225.0
    kd_phi: float = 30.0
    kp_z: float = 16.0
    kd_z: float = 8.0
    kp_psi: float = 64.0
    kd_psi: float = 16.0
    filter_bandwidth: float = 20.0
    v_min: float = 0.05
    cos_floor: float = 0.2
    thrust_min_g: float = 0.1
    thrust_max_g: float = 3.0
    # divergence, docs/model.md §8
    max_position_error: float = 50.0
    max_tilt: float = 1.4
    penalty: float = 1e4

    def __post_init__(self):
        _choice("law", self.law, LAWS)
        for name, option in OPTIONS.items():
            _choice(name, getattr(self, name), option.values)
        self._check_guidance_pairs()
        self._check_lateral()
        if isinstance(self.path, str):
            _choice("path", self.path, BUILTIN_PATHS)
        elif not callable(self.path):
            raise ValueError(f"config.path: must be one of {BUILTIN_PATHS} or a callable t -> (3,)")
        params = self.path_params
        if isinstance(params, dict):
            params = tuple(sorted(params.items()))
            object.__setattr__(self, "path_params", params)
        if not isinstance(params, tuple):
            raise ValueError("config.path_params: must be a mapping of parameter name to number")
        if params:
            from jaxquad._paths import check_path_params

            check_path_params(self.path, dict(params))
        offset = tuple(float(v) for v in self.initial_offset)
        if len(offset) != 3 or not all(math.isfinite(v) for v in offset):
            raise ValueError("config.initial_offset: must be three finite numbers [m]")
        object.__setattr__(self, "initial_offset", offset)
        self._check_ranges()
        if self.thrust_min_g >= self.thrust_max_g:
            raise ValueError("config.thrust_min_g: must be below thrust_max_g")
        if self.penalty <= self.max_position_error**2:
            raise ValueError(
                f"config.penalty: must exceed max_position_error^2 = "
                f"{self.max_position_error**2:g} m^2, the largest ISE of a flight that did not "
                f"diverge (so a diverged flight never ranks better), got {self.penalty:g}"
            )
        if self.cos_floor > 1:
            raise ValueError(f"config.cos_floor: accepted range (0, 1], got {self.cos_floor}")
        ratio = self.duration / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise ValueError(
                f"config.duration: duration / dt must be a positive integer, got "
                f"{self.duration} / {self.dt} = {ratio}"
            )

        self._check_delay()

    def _check_guidance_pairs(self) -> None:
        """The law-2 integral and the I&I drag model pair with the derived forms only
        (docs/model.md §5, §7)."""
        if self.law2_integral == "exact" and self.law2_a_form != "derived":
            raise ValueError(
                "config.law2_integral: 'exact' is derived from the derived A_i; it needs "
                f"config.law2_a_form='derived', got law2_a_form={self.law2_a_form!r} "
                "(accepted with law2_a_form='paper': law2_integral='paper')"
            )
        if self.ii_drag != "none" and self.ii_form != "derived":
            model = {"nominal": "the nominal drag", "observer": "an observed disturbance"}
            raise ValueError(
                f"config.ii_drag: {self.ii_drag!r} is the derived I&I law with "
                f"{model[self.ii_drag]} in its model; it needs config.ii_form='derived', got "
                f"ii_form={self.ii_form!r} (accepted with ii_form='paper': ii_drag='none')"
            )

    def _check_ranges(self) -> None:
        for name in (
            "duration", "dt", "mass", "ix", "iy", "iz", "gravity", "kp_phi", "kd_phi", "kp_z",
            "kd_z", "kp_psi", "kd_psi", "filter_bandwidth", "v_min", "cos_floor",
            "thrust_max_g", "max_position_error", "max_tilt", "penalty", "mass_scale",
            "drag_scale", "arm_length", "thrust_to_weight", "yaw_moment_ratio",
            "motor_time_constant", "law1_fade", "observer_bandwidth",
        ):  # fmt: skip
            _positive(name, getattr(self, name))
        for name in ("drag_x", "drag_y", "drag_z", "thrust_min_g", "delay", "altitude_ki"):
            _nonnegative(name, getattr(self, name))

    def _check_lateral(self) -> None:
        """The side-slip loop's pairings and ranges (docs/model.md §7)."""
        if self.plant != "rigid-body" and self.lateral != "none":
            raise ValueError(
                f"config.lateral: {self.lateral!r} needs config.plant='rigid-body' (the "
                f"{self.plant} plant cannot side-slip); accepted with plant={self.plant!r}: "
                "'none'"
            )
        if self.plant == "rigid-body" and LATERAL_COUPLING[self.lateral] != self.wind_coupling:
            accepted = [k for k, v in LATERAL_COUPLING.items() if v == self.wind_coupling]
            raise ValueError(
                f"config.wind_coupling: {self.wind_coupling!r} with config.lateral="
                f"{self.lateral!r} on the rigid body is not a pairing; accepted: "
                f"wind_coupling={LATERAL_COUPLING[self.lateral]!r} with lateral="
                f"{self.lateral!r}, or lateral in {accepted} with wind_coupling="
                f"{self.wind_coupling!r}"
            )
        _positive("lateral_gain", self.lateral_gain)
        _nonnegative("lateral_drag_ff", self.lateral_drag_ff)
        _positive("bank_limit", self.bank_limit)
        if not self.bank_limit < math.pi / 2:
            raise ValueError(
                f"config.bank_limit: accepted range (0, pi/2) rad, got {self.bank_limit!r}"
            )

    def _check_delay(self) -> None:
        if self.delay == 0:
            return
        if self.control != "sampled":
            raise ValueError(
                f"config.delay: a delay ({self.delay} s) needs control='sampled' "
                "(accepted with control='continuous': 0)"
            )
        steps = self.delay / self.dt
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise ValueError(
                f"config.delay: must be a whole multiple of dt = {self.dt} s, got {self.delay} s"
            )

    @classmethod
    def flight(cls, **overrides) -> Config:
        """The physical loop of docs/model.md §17, the flight preset.

        The rigid body with the air side-slip loop (k_y = 1/s, r = chi_d_dot, bank limit
        0.6 rad, roll loop 64/16), air-relative wind, trimmed start, law 2 bumpless with
        its exact integral (§5), law 1 bumpless, rotors, sampled control with 20 ms delay,
        altitude integral 8 s^-3 (:data:`FLIGHT_PRESET`, :data:`FLIGHT_RIGID_BODY`).

        Args:
            **overrides: Config fields applied on top of the preset.
                ``plant="nonholonomic"`` is the preset of the idealised plant (no side-slip
                loop, the roll gains at their defaults); ``lateral`` without
                ``wind_coupling`` takes its pairing ("ground": along-heading) and
                ``wind_coupling`` without ``lateral`` its loop; ``control="continuous"``
                without a ``delay`` also drops the preset's delay, which needs sampled
                control.

        Returns:
            The validated :class:`Config`.

        Raises:
            ValueError: as :class:`Config` does, for a bad field or pairing.
        """
        fields = dict(FLIGHT_PRESET)
        if overrides.get("plant", "rigid-body") == "rigid-body":
            fields.update(FLIGHT_RIGID_BODY)
            if "lateral" in overrides and "wind_coupling" not in overrides:
                fields["wind_coupling"] = LATERAL_COUPLING.get(overrides["lateral"])
            elif "wind_coupling" in overrides and "lateral" not in overrides:
                fields["lateral"] = (
                    "air" if overrides["wind_coupling"] == "air-relative" else ("ground")
                )
        fields.update(overrides)
        if overrides.get("control") == "continuous" and "delay" not in overrides:
            fields["delay"] = 0.0
        return cls(**fields)

    @property
    def delay_steps(self) -> int:
        """The control delay in grid steps, delay / dt: the longest delay the delay line
        holds (docs/model.md §14)."""
        return round(self.delay / self.dt)

    @property
    def n_steps(self) -> int:
        """Number of RK4 steps N = T / dt."""
        return round(self.duration / self.dt)

    def replace(self, **changes) -> Config:
        """A copy with some fields changed, validated again.

        Args:
            **changes: Config fields and their new values.

        Returns:
            The new :class:`Config` (``self`` is frozen and stays as it is).

        Raises:
            ValueError: as :class:`Config` does, for a bad field or pairing.
            TypeError: for a name that is not a Config field.
        """
        return dataclasses.replace(self, **changes)

    def physical(self, dtype=None) -> Physical:
        """The nominal vehicle constants: what the controller knows.

        Args:
            dtype: the arrays' dtype (default: JAX's default float).

        Returns:
            A :class:`Physical` of scalar arrays, the Config's ``mass``, ``ix``, ``iy``,
            ``iz``, ``gravity`` and drag (``mass_scale``/``drag_scale`` not applied).
        """
        return Physical(*(jnp.asarray(getattr(self, f), dtype=dtype) for f in Physical._fields))

    def plant_physical(self, phys: Physical | None = None, dtype=None) -> Physical:
        """The plant actually flown (docs/model.md §15).

        Args:
            phys: the plant's constants before scaling (default: the nominal vehicle,
                :meth:`physical`).
            dtype: the dtype of the default ``phys`` (ignored when ``phys`` is given).

        Returns:
            ``phys`` with ``mass_scale`` and ``drag_scale`` applied
            (:func:`scaled_physical`); ``phys`` itself when both scales are 1.
        """
        phys = self.physical(dtype) if phys is None else phys
        if self.mass_scale == 1 and self.drag_scale == 1:
            return phys
        return scaled_physical(phys, self.mass_scale, self.drag_scale)


def scaled_physical(phys: Physical, mass_scale=1.0, drag_scale=1.0) -> Physical:
    """A plant with scaled mass, inertias and drag (docs/model.md §15).

    Args:
        phys: the constants to scale (e.g. ``Config.physical()``).
        mass_scale: the factor of the mass and the inertias ix, iy, iz; a scalar or an
            array.
        drag_scale: the factor of drag_x, drag_y, drag_z; a scalar or an array.

    Returns:
        ``phys`` with mass and inertias times ``mass_scale`` and the drag coefficients
        times ``drag_scale``, every leaf (gravity included) broadcast to the common shape
        of the scales and ``phys``'s leaves: scales shaped like a wind batch give one
        plant per flight for :func:`jaxquad.evaluate`.
    """
    m, d = jnp.asarray(mass_scale), jnp.asarray(drag_scale)
    shape = jnp.broadcast_shapes(m.shape, d.shape, *(jnp.shape(v) for v in phys))
    scaled = phys._replace(
        mass=phys.mass * m, ix=phys.ix * m, iy=phys.iy * m, iz=phys.iz * m,
        drag_x=phys.drag_x * d, drag_y=phys.drag_y * d, drag_z=phys.drag_z * d,
    )  # fmt: skip
    return Physical(*(jnp.broadcast_to(v, shape) for v in scaled))


FIELDS = tuple(f.name for f in dataclasses.fields(Config))

jax.tree_util.register_static(Config)
