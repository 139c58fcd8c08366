"""Rig-grade realism: the real arm's non-idealities as one parameter set, a *rig instance* (SPEC 8).

The ideal model (``realism="ideal"``, the default) is the paper's equations
and nothing else. A real arm adds, each with a documented range below:

* **ball-transfer friction** with stiction at the six feet (eight transfers:
  paper Sec. III, four feet hold one and two feet two);
* **hysteresis and creep** of the elastomer in the pressure-to-curvature
  relation (a play operator on the moment, then a viscoelastic creep element);
* **gain differences** between the agonist and antagonist channel groups of a
  segment and between segments, and stiffness spread between segments;
* **marker effects**: hand-placed markers off the segment ends, a mocap frame
  registered to the arm within about a degree, and 1-2 frames of latency;
* the physical spread of the ideal model's own parameters (damping, mass,
  drag, tube resistance, channel compliance).

A :class:`RigInstance` holds one value of each; :class:`RealismRanges` the
range each is drawn from. ``draw(rng, width)`` draws an instance: every value
uniformly in ``[nominal - width (nominal - low), nominal + width (high - nominal)]``,
so ``width = 0`` is the nominal instance and ``width = 1`` spans the ranges.
That is the one meaning of the env's ``randomize=``. Under ``realism="ideal"``
only the physical spread is drawn (the non-idealities stay off).

The nominal non-ideality magnitudes are fitted to the paper's Table IV by
``python -m softarm_gym.evaluation.fit_rig`` (docs/realism.md says what was fitted and
what was held out); the ranges and their sources are in docs/realism.md.
Piston seal friction and the jrk deadband are left out: 0.1 mm of piston is
0.07 1/m of curvature, far below the hysteresis band (SPEC 8).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from softarm_gym.params import SystemParams

__all__ = [
    "ArmSource",
    "FITTED",
    "LIMITS",
    "REALISM_PRESETS",
    "TRANSFERS_PER_FOOT",
    "RigInstance",
    "RealismRanges",
    "draw_instance",
    "load_twin",
    "rig_instance_from",
]

REALISM_PRESETS = ("ideal", "rig")

TRANSFERS_PER_FOOT = (1, 1, 2, 1, 1, 2)
"""Ball transfers on the foot at the end of each segment (paper Sec. III: four feet hold one
transfer, two feet hold two; which two is not stated: we take the middle and the tip foot)."""

KINDS = ("segment_factor", "factor", "magnitude", "markers", "angle", "shift")
"""What a rig instance's field is, in its metadata: a factor per segment, a factor of the arm, the magnitude
of a non-ideality, the marker offsets, the mocap frame's angle or shift. Everything that walks the fields
(files, checks, sysid's parameter lists) reads the kind instead of a typed-out list of names."""


def _value(default: Any, kind: str, limit: str | tuple[float, float]) -> Any:
    """A RigInstance field: its default, its kind (:data:`KINDS`) and its physical limits (a key of
    :data:`LIMITS`, or ``(low, high)``) in the dataclass metadata."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    return field(default=default, metadata={"kind": kind, "limit": limit})


nonideality = _value
"""``field`` of a new non-ideality in a RigInstance subclass: ``nonideality(0.0, "magnitude", (0.0, 1.0))``."""


def fields_of(instance: RigInstance | type[RigInstance], *kinds: str) -> tuple[str, ...]:
    """The names of the instance's fields of these kinds (all kinds if none), in declaration order."""
    return tuple(f.name for f in fields(instance) if f.metadata.get("kind") in (kinds or KINDS))


@dataclass(frozen=True)
class RigInstance:
    """The values of every non-ideality and of the physical spread of one arm.

    Factors multiply the ideal model's parameter (1 = nominal). Sequences have
    one entry per segment (``marker_offsets`` one per marker, base first).
    """

    stiffness: tuple[float, ...] = _value((1.0,) * 6, "segment_factor", "factor")
    """Bending stiffness EI of each segment, factor (molding spread)."""
    agonist_gain: tuple[float, ...] = _value((1.0,) * 6, "segment_factor", "factor")
    """Moment per pascal c_m of each segment's agonist channel group, factor."""
    antagonist_gain: tuple[float, ...] = _value((1.0,) * 6, "segment_factor", "factor")
    """Moment per pascal c_m of each segment's antagonist channel group, factor."""
    damping: float = _value(1.0, "factor", "factor")
    """Material damping, factor."""
    mass: float = _value(1.0, "factor", "factor")
    """Link mass and inertia, factor."""
    drag: float = _value(1.0, "factor", "factor")
    """Viscous ball-transfer drag, factor."""
    tube_resistance: float = _value(1.0, "factor", "factor")
    """Tube flow resistance R_t of every cylinder, factor."""
    channel_compliance: float = _value(1.0, "factor", "factor")
    """Channel compliance C_a of every cylinder, factor."""
    transfer_friction: float = _value(0.0, "magnitude", "transfer_friction")
    """Kinetic Coulomb friction of one ball transfer, N (0: none)."""
    stiction_ratio: float = _value(1.0, "magnitude", "stiction_ratio")
    """Static over kinetic friction (>= 1)."""
    hysteresis: float = _value(0.0, "magnitude", "hysteresis")
    """Half-width of the elastomer's hysteresis band, 1/m of curvature (0: none)."""
    creep_fraction: float = _value(0.0, "magnitude", "creep_fraction")
    """Part of the moment that acts through the creep element (0: no creep)."""
    creep_time: float = _value(3.0, "magnitude", "creep_time")
    """Time constant of the creep, s."""
    marker_offsets: tuple[tuple[float, float], ...] = _value(((0.0, 0.0),) * 7, "markers", "marker_offset")
    """Placement of each marker off its segment end, m, (along the arm's tangent there, across it)."""
    mocap_angle: float = _value(0.0, "angle", "mocap_angle")
    """Rotation of the measured frame against the arm frame (registration residual), rad."""
    mocap_offset: tuple[float, float] = _value((0.0, 0.0), "shift", "marker_offset")
    """Shift of the measured frame against the arm frame, m."""
    latency: int = _value(0, "magnitude", "latency")
    """Mocap-to-controller latency, control periods (frames)."""

    def __post_init__(self) -> None:
        n = len(self.stiffness)
        for name in fields_of(self, "segment_factor"):
            values = getattr(self, name)
            if not isinstance(values, tuple) or len(values) != n:
                raise ValueError(f"RigInstance.{name} must be a tuple of {n} factors (one per segment), got {values!r}")
        if len(self.marker_offsets) != n + 1 or any(len(o) != 2 for o in self.marker_offsets):
            raise ValueError(f"RigInstance.marker_offsets must hold {n + 1} (x, y) pairs, got {self.marker_offsets!r}")
        if not isinstance(self.latency, int) or isinstance(self.latency, bool):
            raise ValueError(f"RigInstance.latency must be an int (frames), got {self.latency!r}")
        for name, value in self._flat().items():
            if not math.isfinite(value):
                raise ValueError(f"RigInstance.{name} must be finite, got {value!r}")

    def _flat(self) -> dict[str, float]:
        """Every value as one number (a pair by its length), keyed ``name`` or ``name[i]``."""
        out = {}
        for f in fields(self):
            value, kind = getattr(self, f.name), f.metadata.get("kind")
            if kind == "segment_factor":
                out.update({f"{f.name}[{i}]": float(v) for i, v in enumerate(value)})
            elif kind == "markers":
                out.update({f"{f.name}[{i}]": math.hypot(a, b) for i, (a, b) in enumerate(value)})
            elif kind == "shift":
                out[f.name] = math.hypot(*value)
            elif kind is not None:
                out[f.name] = float(value)
        return out

    @property
    def n_segments(self) -> int:
        return len(self.stiffness)

    @property
    def has_friction(self) -> bool:
        return self.transfer_friction > 0.0

    @classmethod
    def ideal(cls, n_segments: int = 6) -> RigInstance:
        """The ideal arm: every factor 1, every non-ideality off."""
        return cls(
            stiffness=(1.0,) * n_segments,
            agonist_gain=(1.0,) * n_segments,
            antagonist_gain=(1.0,) * n_segments,
            marker_offsets=((0.0, 0.0),) * (n_segments + 1),
        )

    def is_ideal(self) -> bool:
        return self == type(self).ideal(self.n_segments)

    # ------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RigInstance:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown rig instance field(s) {sorted(unknown)}; known: {sorted(known)}")
        values = dict(data)
        for f in fields(cls):
            kind = f.metadata.get("kind")
            if f.name in values and kind in ("segment_factor", "shift"):
                values[f.name] = tuple(float(v) for v in values[f.name])
            elif f.name in values and kind == "markers":
                values[f.name] = tuple((float(a), float(b)) for a, b in values[f.name])
        return cls(**values)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path: str | Path) -> RigInstance:
        """A file written by :meth:`save`, checked against the physical limits (:data:`LIMITS`); every
        error names the file."""
        from softarm_gym._files import load_json

        def build(data: dict[str, Any]) -> RigInstance:
            instance = cls.from_dict(data)
            RealismRanges().check(instance)
            return instance

        return load_json(path, "rig instance file", build, valid="rig instance")


FITTED = {"transfer_friction": 0.0066, "hysteresis": 0.25, "marker_offset": 0.00046, "mocap_angle": 0.01289}
"""The four magnitudes fitted to the paper's Table IV (``python -m softarm_gym.evaluation.fit_rig``;
docs/realism.md gives what was fitted, what was held out and the fit's figures)."""


def _rig_nominal() -> RigInstance:
    """The rig preset's nominal instance: the fitted magnitudes, the rest at mid-range."""
    return replace(
        RigInstance.ideal(),
        transfer_friction=FITTED["transfer_friction"],
        stiction_ratio=1.25,
        hysteresis=FITTED["hysteresis"],
        creep_fraction=0.08,
        creep_time=3.0,
        latency=1,
    )


@dataclass(frozen=True)
class RealismRanges:
    """Where each value of a rig instance is drawn from, around the ``nominal`` instance.

    Factors of the ideal model's parameters are ``(low, high)`` around 1. The
    non-idealities' magnitudes are ``(low, high)`` factors of their nominal
    value (so a refit moves the whole range), marker and frame effects
    +-half-widths, latency a range of frames. Sources and reasoning: SPEC 8's
    physical anchors, in docs/realism.md. Per-segment values are drawn
    independently for each segment.
    """

    nominal: RigInstance = field(default_factory=_rig_nominal)
    stiffness: tuple[float, float] = (0.85, 1.15)
    """Per-segment EI spread of order 10 % (molding)."""
    moment_gain: tuple[float, float] = (0.9, 1.1)
    """c_m of the whole arm, arm to arm (silicone batches): +-10 %. Our c_m itself (SPEC 1.3) is an
    assumption good to perhaps +-30 %: that is for calibration to find (it is tested over that span)
    and for system identification, not a spread between arms built alike."""
    channel_gain: tuple[float, float] = (0.95, 1.05)
    """Each channel group on top of the arm's c_m: agonist and antagonist differ by several percent."""
    damping: tuple[float, float] = (0.85, 1.15)
    """Material damping arm to arm, as the stiffness (the loss factor of one silicone)."""
    mass: tuple[float, float] = (0.95, 1.05)
    drag: tuple[float, float] = (0.5, 1.5)
    tube_resistance: tuple[float, float] = (0.8, 1.2)
    channel_compliance: tuple[float, float] = (0.85, 1.15)
    transfer_friction: tuple[float, float] = (0.6, 1.4)
    """Factor on the nominal friction per transfer (rolling resistance 0.01-0.05 of the 0.2 N load: 2-10 mN)."""
    stiction_ratio: tuple[float, float] = (1.0, 1.5)
    """Static over kinetic friction, absolute."""
    hysteresis: tuple[float, float] = (0.5, 1.5)
    """Factor on the nominal band (Ecoflex-class silicone: 0.5-2 1/m on +-35 1/m)."""
    creep_fraction: tuple[float, float] = (0.4, 1.6)
    """Factor on the nominal creep fraction (loss factors of soft silicones 0.05-0.2)."""
    creep_time: tuple[float, float] = (0.5, 2.0)
    """Factor on the nominal creep time."""
    marker_offset: float = FITTED["marker_offset"]
    """Half-width of each marker's placement offset along the arm (where on the segment
    interface it sits), m; fitted (SPEC: placed by hand 1-2 mm off)."""
    marker_offset_normal: float = 0.0
    """Half-width of the offset across the arm, m. 0 by default: Alg. 1's chained tangents
    turn a normal offset into an orientation error of about 30 deg per mm at the tip,
    which Table IV's 1.1 deg mean rotation rules out (docs/realism.md)."""
    mocap_angle: float = FITTED["mocap_angle"]
    """Half-width of the registration residual's rotation, rad (registered within about a degree); fitted."""
    mocap_offset: float = 0.5e-3
    """Half-width of the registration residual's shift per coordinate, m."""
    latency: tuple[int, int] = (1, 1)
    """Frames of mocap-to-controller latency at 20 Hz. SPEC 8 says 1-2; with 2 the paper's pure PI
    oscillates (0.8 cm and 3.8 deg from latency alone), which its 0.71 cm rules out, so one frame."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                if not (len(value) == 2 and all(math.isfinite(v) for v in value) and 0 <= value[0] <= value[1]):
                    raise ValueError(
                        f"RealismRanges.{f.name} must be a (low, high) pair with 0 <= low <= high, got {value!r}"
                    )
            elif isinstance(value, float) and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"RealismRanges.{f.name} must be a non-negative half-width, got {value!r}")

    def draw_extra(self, rng: np.random.Generator, width: float, n_segments: int, rig: bool) -> dict[str, Any]:
        """Values of the non-idealities added after the four groups of :func:`draw_instance`, drawn
        from ``rng`` (a stream of their own); a subclass with a new effect returns its fields here."""
        return {}

    def bounds(self, name: str) -> tuple[float, float]:
        """The absolute draw range of a scalar non-ideality (relative ranges times the nominal)."""
        low, high = getattr(self, name)
        if name in _RELATIVE:
            value = getattr(self.nominal, name)
            return low * value, high * value
        return low, high

    def check(self, instance: RigInstance) -> None:
        """Raise ``ValueError`` naming every value of ``instance`` outside its physical limits
        (:data:`LIMITS`: what any arm of this design may have; the draw ranges above are the
        narrower population of the rig preset)."""
        problems = []

        def within(name: str, value: float, low: float, high: float) -> None:
            if not low - 1e-12 <= value <= high + 1e-12:
                problems.append(f"{name}={value:.6g} outside [{low:.6g}, {high:.6g}]")

        flat = instance._flat()
        for f in fields(instance):
            limit = f.metadata.get("limit")
            if limit is None:
                continue
            low, high = LIMITS[limit] if isinstance(limit, str) else limit
            for key in [k for k in flat if k == f.name or k.startswith(f.name + "[")]:
                within(key, abs(flat[key]) if f.metadata["kind"] == "angle" else flat[key], low, high)
        if problems:
            raise ValueError("rig instance outside its physical limits: " + "; ".join(problems))

    def clip(self, instance: RigInstance) -> tuple[RigInstance, list[str]]:
        """``instance`` with every value past its physical limit (:data:`LIMITS`) held at the limit, and the
        names of the values held (``name`` or ``name[i]``, as :meth:`check` names them). A pair (a marker
        offset, the frame's shift) keeps its direction; the frame's angle its sign."""
        changed: dict[str, Any] = {}
        held: list[str] = []
        for f in fields(instance):
            limit = f.metadata.get("limit")
            if limit is None:
                continue
            low, high = LIMITS[limit] if isinstance(limit, str) else limit
            value = getattr(instance, f.name)
            new, names = _clipped(f.name, f.metadata["kind"], value, low, high)
            if names:
                changed[f.name], held = new, held + names
        return (replace(instance, **changed) if changed else instance), held


def _clipped(name: str, kind: str, value: Any, low: float, high: float) -> tuple[Any, list[str]]:
    """One field's value within ``[low, high]`` (a pair's length, an angle's size) and the names it held."""
    if kind == "segment_factor":
        new: Any = tuple(min(max(v, low), high) for v in value)
        return new, [f"{name}[{i}]" for i, (a, b) in enumerate(zip(value, new, strict=True)) if a != b]
    if kind in ("markers", "shift"):
        pairs = value if kind == "markers" else (value,)
        scaled = tuple(_within_length(pair, high) for pair in pairs)
        moved = [i for i, (a, b) in enumerate(zip(pairs, scaled, strict=True)) if a != b]
        return (scaled if kind == "markers" else scaled[0]), [
            f"{name}[{i}]" if kind == "markers" else name for i in moved
        ]
    new = math.copysign(min(abs(value), high), value) if kind == "angle" else type(value)(min(max(value, low), high))
    return new, ([name] if new != value else [])


def _within_length(pair: tuple[float, float], high: float) -> tuple[float, float]:
    length = math.hypot(*pair)
    return pair if length <= high else (pair[0] * high / length, pair[1] * high / length)


LIMITS: dict[str, tuple[float, float]] = {
    "factor": (0.5, 1.5),  # any factor on an ideal-model parameter
    "transfer_friction": (0.0, 0.02),  # N per transfer: 0.1 of the 0.2 N load
    "stiction_ratio": (1.0, 3.0),
    "hysteresis": (0.0, 3.0),  # 1/m
    "creep_fraction": (0.0, 0.5),
    "creep_time": (0.1, 60.0),  # s
    "latency": (0, 5),  # frames
    "marker_offset": (0.0, 5e-3),  # m
    "mocap_angle": (0.0, math.radians(5.0)),
}
"""Physical limits of a rig instance's values (:meth:`RealismRanges.check`)."""


_RELATIVE = ("transfer_friction", "hysteresis", "creep_fraction", "creep_time")


def _around(rng: np.random.Generator, nominal: float, low: float, high: float, width: float, size=None):
    return rng.uniform(nominal - width * (nominal - low), nominal + width * (high - nominal), size)


def draw_instance(
    rng: np.random.Generator, width: float, n_segments: int = 6, rig: bool = True, ranges: RealismRanges | None = None
) -> RigInstance:
    """Draw a rig instance (``rig=False``: the physical spread only, non-idealities off).

    ``width`` in [0, 1] scales every range toward the nominal value. The draws come from ``rng`` in
    this fixed order, whatever is used, so the same generator state gives the same instance:

    1. stiffness (n), the arm's moment gain, agonist channel gains (n), antagonist channel gains (n);
    2. damping, mass, drag, tube resistance, channel compliance;
    3. transfer friction, stiction ratio, hysteresis, creep fraction, creep time;
    4. marker offsets ((n + 1) x 2), mocap angle, mocap shift (2), latency.

    A non-ideality added later draws in :meth:`RealismRanges.draw_extra`, from a generator spawned
    off ``rng`` (``rng.spawn``), which takes nothing from ``rng``'s own stream: a new effect cannot
    shift these draws, nor the env's draws after them (targets, noise).
    """
    if not (isinstance(width, (int, float)) and 0.0 <= width <= 1.0):
        raise ValueError(f"randomization width must be in [0, 1], got {width!r}")
    r = ranges or RealismRanges()
    nom = r.nominal
    n = n_segments

    def factor(bounds: tuple[float, float], size=None):
        return _around(rng, 1.0, bounds[0], bounds[1], width, size)

    stiffness = factor(r.stiffness, n)
    common = factor(r.moment_gain)
    agonist = common * factor(r.channel_gain, n)
    antagonist = common * factor(r.channel_gain, n)
    damping, mass, drag, tube, compliance = (
        float(factor(getattr(r, name))) for name in ("damping", "mass", "drag", "tube_resistance", "channel_compliance")
    )
    instance = replace(
        type(nom).ideal(n),
        stiffness=tuple(stiffness.tolist()),
        agonist_gain=tuple(agonist.tolist()),
        antagonist_gain=tuple(antagonist.tolist()),
        damping=damping,
        mass=mass,
        drag=drag,
        tube_resistance=tube,
        channel_compliance=compliance,
        marker_offsets=((0.0, 0.0),) * (n + 1),
    )
    # The non-ideality draws always happen (a fixed stream); they are used only for the rig.
    friction, stiction, hysteresis, creep, creep_time = (
        float(_around(rng, getattr(nom, name), *r.bounds(name), width))
        for name in ("transfer_friction", "stiction_ratio", "hysteresis", "creep_fraction", "creep_time")
    )
    offsets = rng.uniform(-1.0, 1.0, (n + 1, 2)) * width * np.array([r.marker_offset, r.marker_offset_normal])
    angle = float(rng.uniform(-1.0, 1.0) * width * r.mocap_angle)
    shift = rng.uniform(-1.0, 1.0, 2) * width * r.mocap_offset
    low = round(nom.latency - width * (nom.latency - r.latency[0]))
    high = round(nom.latency + width * (r.latency[1] - nom.latency))
    latency = int(rng.integers(low, high + 1))
    extra = r.draw_extra(rng.spawn(1)[0], width, n, rig)
    if not rig:
        return replace(instance, **extra) if extra else instance
    return replace(
        instance,
        **extra,
        transfer_friction=friction,
        stiction_ratio=stiction,
        hysteresis=hysteresis,
        creep_fraction=creep,
        creep_time=creep_time,
        marker_offsets=tuple((float(a), float(b)) for a, b in offsets.tolist()),
        mocap_angle=angle,
        mocap_offset=(float(shift[0]), float(shift[1])),
        latency=latency,
    )


def load_twin(path: str | Path) -> tuple[SystemParams, RigInstance | None]:
    """The SystemParams and the fitted rig instance of a twin file (``softarm-gym sysid --out``;
    ``None`` for a plain parameter file), the instance checked against the physical limits; every
    error names the file."""
    from softarm_gym.params import read_parameter_file

    params, data = read_parameter_file(path)
    raw = data.get("rig_instance")
    if raw is None:
        return params, None
    try:
        instance = RigInstance.from_dict(raw)
        RealismRanges().check(instance)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: its rig_instance is not valid: {err}") from err
    return params, instance


def rig_instance_from(
    value: RigInstance | dict | str | Path, n_segments: int, ranges: RealismRanges | None = None
) -> RigInstance:
    """A rig instance from an instance, a dict or a JSON file, checked against the ranges and the arm."""
    if isinstance(value, (str, Path)):
        instance = RigInstance.load(value)
    elif isinstance(value, dict):
        instance = RigInstance.from_dict(value)
    elif isinstance(value, RigInstance):
        instance = value
    else:
        raise TypeError(f"rig_instance must be a RigInstance, a dict or a JSON path, got {type(value).__name__}")
    if instance.n_segments != n_segments:
        raise ValueError(f"rig instance is for {instance.n_segments} segments; this arm has {n_segments}")
    (ranges or RealismRanges()).check(instance)
    return instance


POOL_STREAM = 7
"""A rig pool's instance ``i`` is drawn from ``default_rng([POOL_STREAM, i])``: the same pool for every seed and env."""
POOL_CALIBRATION_STREAM = 8
"""A pool arm calibrated once for every env (``SoftArmEnv.calibrate_pool``) measures arm ``i`` with the noise of
``default_rng([POOL_CALIBRATION_STREAM, i])``."""


@dataclass(frozen=True)
class ArmSource:
    """Which arm an env gets at each reset: the one owner of the env's ``realism``, ``randomize``,
    ``rig_instance``, ``rig_pool`` and ``realism_ranges`` arguments (:meth:`from_env_kwargs` is
    their one meaning). The env and the vector env take it as ``arms=``.

    * ``ArmSource()``: the ideal arm, the paper's equations, at every reset;
    * ``ArmSource(width=w)``: ideal, with the physical spread (damping, mass, ...) drawn every reset;
    * ``ArmSource("rig")``: the non-idealities on, a new rig instance drawn every reset
      (``width`` 1 by default: the whole ranges);
    * ``ArmSource("rig", pool_size=8)``: 8 rig instances drawn once, one picked every reset
      (a lab with 8 arms; the baseline calibrates each once);
    * ``ArmSource("rig", pool_size=8, pool_ideal=4)``: those 8 and 4 ideal arms (every factor 1, every
      non-ideality off, on the rig-grade model), one of the 12 picked every reset: a policy for both kinds;
    * ``ArmSource(realism, instance=i)``: the instance ``i`` at every reset.
    """

    realism: str = "ideal"
    width: float | None = None
    """Draw width in [0, 1] over ``ranges`` (None: 1 under "rig", 0 under "ideal")."""
    ranges: RealismRanges = field(default_factory=RealismRanges)
    instance: RigInstance | None = None
    pool_size: int | None = None
    n_segments: int = 6
    pool_ideal: int = 0
    """Ideal arms appended to the pool (``RigInstance.ideal``); needs a pool."""
    pool: tuple[RigInstance, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.realism not in REALISM_PRESETS:
            raise ValueError(f"realism must be one of {REALISM_PRESETS}, got {self.realism!r}")
        width = (1.0 if self.realism == "rig" else 0.0) if self.width is None else self.width
        if isinstance(width, bool) or not isinstance(width, (int, float)) or not 0.0 <= width <= 1.0:
            raise ValueError(f"randomize must be a width in [0, 1] (a fraction of the realism ranges), got {width!r}")
        object.__setattr__(self, "width", float(width))
        if not isinstance(self.ranges, RealismRanges):
            raise TypeError(f"realism_ranges must be a RealismRanges, got {type(self.ranges).__name__}")
        if self.instance is not None:
            object.__setattr__(self, "instance", rig_instance_from(self.instance, self.n_segments, self.ranges))
            if self.instance.has_friction and self.realism != "rig":
                raise ValueError("a rig instance with friction needs realism='rig'")
        object.__setattr__(self, "pool", self._draw_pool())

    def _draw_pool(self) -> tuple[RigInstance, ...]:
        size = self.pool_size
        if size is None:
            if self.pool_ideal:
                raise ValueError("rig_pool_ideal adds ideal arms to a rig pool: it needs rig_pool")
            return ()
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"rig_pool must be a positive number of rig instances, got {size!r}")
        if self.realism != "rig" or self.instance is not None:
            raise ValueError("rig_pool draws rig instances: it needs realism='rig' and no rig_instance")
        ideal = self.pool_ideal
        if isinstance(ideal, bool) or not isinstance(ideal, int) or ideal < 0:
            raise ValueError(f"rig_pool_ideal must be a number of ideal arms >= 0, got {ideal!r}")
        width = float(self.width or 0.0)
        drawn = tuple(
            draw_instance(np.random.default_rng([POOL_STREAM, i]), width, self.n_segments, True, self.ranges)
            for i in range(size)
        )
        return drawn + (RigInstance.ideal(self.n_segments),) * ideal

    @classmethod
    def from_env_kwargs(
        cls,
        realism: str = "ideal",
        randomize: float | None = None,
        rig_instance: RigInstance | dict | str | Path | None = None,
        rig_pool: int | None = None,
        realism_ranges: RealismRanges | None = None,
        n_segments: int = 6,
        rig_pool_ideal: int = 0,
    ) -> ArmSource:
        """The env's six realism arguments as one source (their documented meaning)."""
        if realism_ranges is not None and not isinstance(realism_ranges, RealismRanges):
            raise TypeError(f"realism_ranges must be a RealismRanges, got {type(realism_ranges).__name__}")
        instance = None if rig_instance is None else rig_instance_from(rig_instance, n_segments, realism_ranges)
        return cls(
            realism, randomize, realism_ranges or RealismRanges(), instance, rig_pool, n_segments, rig_pool_ideal
        )

    @property
    def needs_simulator(self) -> bool:
        """Whether an arm other than the backend's own is ever asked for (a rig cannot take one)."""
        return self.instance is not None or bool(self.width) or self.realism == "rig"

    def next(self, rng: np.random.Generator) -> RigInstance | None:
        """The arm of the next episode, drawn from ``rng`` (the env's stream); None: the ideal arm."""
        if self.instance is not None:
            return self.instance
        if self.pool:
            return self.pool[int(rng.integers(len(self.pool)))]
        if self.realism == "rig":
            return draw_instance(rng, float(self.width or 0.0), self.n_segments, rig=True, ranges=self.ranges)
        if self.width:
            return draw_instance(rng, float(self.width), self.n_segments, rig=False, ranges=self.ranges)
        return None
