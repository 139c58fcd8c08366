"""Physical and numerical parameters of the soft arm system, with their sources.

Every default of the simulator lives here, once. All quantities are SI
(m, s, kg, Pa, N, V, rad). The dataclasses are frozen and validate themselves,
so a configuration that reaches the simulator is a consistent one; derive
variants with :func:`dataclasses.replace`.

Sources: paper = Marchese, Komorowski, Onal, Rus, ICRA 2014; SPEC = the
project's specification. See ``docs/model.md`` for the derivations.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

__all__ = [
    "ArmParams",
    "CylinderParams",
    "PIDGains",
    "SensorParams",
    "ModelParams",
    "SystemParams",
    "PARAMS_FORMAT",
    "FITTED_FORMAT",
    "PARAMS_FILE_FORMATS",
    "MAX_CURVATURE",
    "read_parameter_file",
]

PARAMS_FORMAT = "softarm-gym-params/1"
FITTED_FORMAT = "softarm-gym-fitted/1"
PARAMS_FILE_FORMATS = (PARAMS_FORMAT, FITTED_FORMAT)
"""What :func:`read_parameter_file` reads: a parameter file, or a fitted twin (``softarm-gym sysid``)."""
MAX_CURVATURE = 100.0
"""1/m: a bound on any curvature argument (3.3 rad over one 33 mm segment; the arm reaches about 35)."""


_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def _encode(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_encode(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def _decode(value: Any) -> Any:
    return _NON_FINITE.get(value, value) if isinstance(value, str) else value


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def _real(value: object) -> bool:
    """A finite int or float; a bool is not a number here (JSON's true must not read as 1)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        _require(
            _real(value) and value > 0,
            f"{type(obj).__name__}.{name} must be a positive finite number, got {value!r}",
        )


def _check_nonnegative(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        _require(
            _real(value) and value >= 0,
            f"{type(obj).__name__}.{name} must be a non-negative finite number, got {value!r}",
        )


def _check_within(obj: object, name: str, low: float, high: float, unit: str) -> None:
    """Bounds that keep one step's work bounded (a 1 ns PID period is a million ticks a step)."""
    value = getattr(obj, name)
    _require(
        _real(value) and low <= value <= high,
        f"{type(obj).__name__}.{name} must be within [{low:g}, {high:g}] {unit}, got {value!r}",
    )


@dataclass(frozen=True)
class CylinderParams:
    """Fluidic drive cylinder, paper Sec. II-B, Eqs. 1-4, Table I.

    One cylinder: an electric linear actuator (Actuonix L16-50) pushing the
    piston of a Bimba 122-D cylinder whose outlet feeds one channel group of
    one segment through a tube.
    """

    force_constant: float = 125.0
    """gamma, actuator force per motor current, N/A (Table I)."""
    back_emf: float = 327.0
    """p, counter-emf voltage per piston velocity, V s/m (Table I)."""
    piston_mass: float = 0.19
    """m_p, moving mass of piston and actuator rod, kg (Table I)."""
    motor_resistance: float = 17.0
    """R_m, motor winding resistance, Ohm (Table I)."""
    piston_area: float = 7.9e-4
    """A_p, piston cross-section, m^2 (Table I: 7.9 cm^2)."""
    fluid_compliance: float = 2.1e-10
    """C_c, compliance of the fluid (air) volume, m^3/Pa (Table I)."""
    channel_compliance: float = 2.0e-9
    """C_a, compliance of the elastomer channels, m^3/Pa (Table I)."""
    tube_resistance: float = 1.7e8
    """R_t, flow resistance of the connecting tube, Pa s/m^3 (Table I)."""
    stroke: float = 0.050
    """Piston travel between the hard stops, m (L16-50: 50 mm stroke). Rest is x = 0."""
    max_voltage: float = 12.0
    """Motor supply; the input voltage saturates at +-max_voltage, V (L16-...-12)."""
    leak_resistance: float = math.inf
    """Leak from the channels to ambient, Pa s/m^3; inf = no leak (default; realism option)."""

    def __post_init__(self) -> None:
        _check_positive(
            self,
            "force_constant",
            "back_emf",
            "piston_mass",
            "motor_resistance",
            "piston_area",
            "fluid_compliance",
            "channel_compliance",
            "tube_resistance",
            "stroke",
            "max_voltage",
        )
        _require(
            self.leak_resistance > 0,
            f"CylinderParams.leak_resistance must be > 0 (inf for none), got {self.leak_resistance!r}",
        )

    @property
    def steady_pressure_per_metre(self) -> float:
        """Steady gauge pressure per piston displacement, Pa/m: A_p / (C_a + 2 C_c).

        From volume conservation: A_p x = (C_a + C_c) P1 + C_c P2 and P1 = P2 at rest.
        """
        return self.piston_area / (self.channel_compliance + 2.0 * self.fluid_compliance)

    @property
    def full_stroke_pressure(self) -> float:
        """Steady channel pressure at full stroke, Pa (about 16.3 kPa with Table I)."""
        return self.steady_pressure_per_metre * self.stroke


_DEFAULT_EI = 2.0e-3
_FULL_STROKE_CURVATURE = 35.0  # 1/m, SPEC 1.1 / 1.3 calibration assumption
_DEFAULT_MOMENT_PER_PASCAL = _DEFAULT_EI * _FULL_STROKE_CURVATURE / CylinderParams().full_stroke_pressure


@dataclass(frozen=True)
class ArmParams:
    """The six-segment planar soft arm, paper Sec. II-A and Table II.

    Frame: the base sits at the origin with tangent angle ``base_angle``
    (pi/2: the unactuated arm points along +y); the arm moves in the x-y plane.
    Segment i's *agonist* cylinder bends it to negative curvature, the
    *antagonist* to positive curvature (paper Fig. 2).
    """

    n_segments: int = 6
    """Number of serially connected bending segments (paper)."""
    segment_length: float = 0.033
    """L, length of one segment, m (Table II; arm 0.198 m)."""
    segment_mass: float = 0.027
    """Mass of one segment including feet and ball transfers, kg (Table II: 162 g / 6)."""
    section_height: float = 0.019
    """In-plane height of the segment section, m (Table II)."""
    section_thickness: float = 0.0318
    """Out-of-plane thickness of the segment section, m (Table II)."""
    bending_stiffness: float = _DEFAULT_EI
    """EI, N m^2. Estimate (SPEC 1.1): Ecoflex 00-30 section gives ~1.8e-3; the
    paper's 1.5 N tip-to-base loop gives ~2e-3."""
    moment_per_pascal: float = _DEFAULT_MOMENT_PER_PASCAL
    """c_m, bending moment per channel pressure difference, N m/Pa. Calibrated
    (our assumption, SPEC 1.3) so that a full stroke of one cylinder bends a
    free segment to 35 1/m: c_m = EI * 35 / 16.3 kPa ~ 4.3e-6."""
    base_angle: float = math.pi / 2
    """theta0, tangent angle of the arm at its grounded base, rad."""
    material_damping: float = 0.13
    """beta, stiffness-proportional (Rayleigh) damping of the elastomer, s.
    Hinge damping = beta * hinge stiffness. Modelling assumption, see docs/model.md."""
    transfer_drag: float = 0.02
    """Viscous drag of one ball transfer on the table, N s/m, acting on the
    in-plane velocity of each segment end. Modelling assumption, see docs/model.md."""
    pressure_saturation: float = math.inf
    """Realism option: the moment saturates smoothly, M = M_s tanh(M_lin / M_s),
    with M_s = c_m * pressure_saturation (Pa). inf = linear map (default)."""
    stiffness_spread: tuple[float, ...] = ()
    """Realism option: per-segment multipliers of EI (empty = all 1)."""

    def __post_init__(self) -> None:
        _require(
            isinstance(self.n_segments, int) and 1 <= self.n_segments <= 32,
            f"ArmParams.n_segments must be an int in 1..32, got {self.n_segments!r}",
        )
        _check_positive(
            self,
            "segment_length",
            "segment_mass",
            "section_height",
            "section_thickness",
            "bending_stiffness",
            "moment_per_pascal",
        )
        _require(
            self.pressure_saturation > 0,
            f"ArmParams.pressure_saturation must be > 0 (inf for linear), got {self.pressure_saturation!r}",
        )
        _check_nonnegative(self, "material_damping", "transfer_drag")
        _require(math.isfinite(self.base_angle), "ArmParams.base_angle must be finite")
        if self.stiffness_spread:
            _require(
                len(self.stiffness_spread) == self.n_segments
                and all(s > 0 and math.isfinite(s) for s in self.stiffness_spread),
                "ArmParams.stiffness_spread must be empty or hold one positive factor per segment",
            )

    @property
    def length(self) -> float:
        """Total arm length, m."""
        return self.n_segments * self.segment_length

    def segment_stiffness(self, i: int) -> float:
        """EI of segment ``i`` including the optional spread, N m^2."""
        scale = self.stiffness_spread[i] if self.stiffness_spread else 1.0
        return self.bending_stiffness * scale


@dataclass(frozen=True)
class PIDGains:
    """Inner-loop piston position PID, the motor controller's loop (SPEC 2.4).

    Output is motor voltage, saturated at +-``output_limit``. The derivative
    acts on the measurement (no kick on set-point steps); the integrator is
    clamped while the output saturates in the direction of the error
    (conditional-integration anti-windup).
    """

    kp: float = 4000.0
    """Proportional gain, V/m (3 mm error saturates the 12 V output)."""
    ki: float = 3000.0
    """Integral gain, V/(m s); removes the load offset of the cylinder pressure."""
    kd: float = 10.0
    """Derivative gain on the measured position, V s/m."""
    output_limit: float = 12.0
    """Voltage saturation, V (the actuator's 12 V supply)."""
    period: float = 1e-3
    """Sample period, s (the paper's 1 kHz inner loop; the jrk's PID period 1 ms)."""
    feedback_bits: int | None = None
    """Quantize position feedback to this many bits over the stroke (12 on the jrk); None = exact."""

    def __post_init__(self) -> None:
        _check_nonnegative(self, "kp", "ki", "kd")
        _check_positive(self, "output_limit")
        _check_within(self, "period", 1e-4, 1e-2, "s")
        _require(
            self.feedback_bits is None
            or (
                isinstance(self.feedback_bits, int)
                and not isinstance(self.feedback_bits, bool)
                and 1 <= self.feedback_bits <= 24
            ),
            f"PIDGains.feedback_bits must be None or an int in 1..24, got {self.feedback_bits!r}",
        )


@dataclass(frozen=True)
class SensorParams:
    """Motion-capture localization model, paper Sec. IV-A (OptiTrack at 20 Hz), SPEC 1.5."""

    noise_std: float = 2e-4
    """Gaussian noise on each marker coordinate, m (0.2 mm)."""
    dropout_prob: float = 0.01
    """Probability that a marker is missing (NaN) in a frame."""
    outlier_prob: float = 0.0
    """Probability that a marker is displaced by an outlier jump in a frame."""
    outlier_magnitude: float = 0.02
    """Size of an outlier jump, m (about 2 cm, random direction)."""

    def __post_init__(self) -> None:
        _check_nonnegative(self, "noise_std", "outlier_magnitude")
        for name in ("dropout_prob", "outlier_prob"):
            value = getattr(self, name)
            _require(0.0 <= value <= 1.0, f"SensorParams.{name} must be in [0, 1], got {value!r}")

    @classmethod
    def noise_free(cls) -> SensorParams:
        """Exact measurements: no noise, dropouts or outliers."""
        return cls(noise_std=0.0, dropout_prob=0.0, outlier_prob=0.0)


@dataclass(frozen=True)
class ModelParams:
    """Discretization of the continuum arm in MuJoCo (SPEC 1.4).

    Each segment is ``links_per_segment`` hinges about z spaced L/K apart, the
    first L/(2K) after the segment start, so that the markers (at segment
    ends, mid-way between two hinges) sit on the constant-curvature arc; see
    docs/model.md for the fidelity measurement that chose K and the timestep.
    """

    links_per_segment: int = 5
    """K, hinges per segment."""
    timestep: float = 2e-3
    """Physics timestep, s. The cylinders and PIDs always tick at ``PIDGains.period``
    (1 kHz); 2 ms for the arm meets the fidelity test with margin (docs/model.md)."""
    armature: float = 0.0
    """Extra rotor-like inertia on each hinge, kg m^2 (0: none)."""

    def __post_init__(self) -> None:
        _require(
            isinstance(self.links_per_segment, int)
            and not isinstance(self.links_per_segment, bool)
            and 1 <= self.links_per_segment <= 64,
            f"ModelParams.links_per_segment must be an int in 1..64, got {self.links_per_segment!r}",
        )
        _check_within(self, "timestep", 1e-4, 1e-2, "s")
        _check_nonnegative(self, "armature")


@dataclass(frozen=True)
class SystemParams:
    """Everything the simulation backend needs, grouped."""

    arm: ArmParams = field(default_factory=ArmParams)
    cylinder: CylinderParams = field(default_factory=CylinderParams)
    pid: PIDGains = field(default_factory=PIDGains)
    sensor: SensorParams = field(default_factory=SensorParams)
    model: ModelParams = field(default_factory=ModelParams)

    def __post_init__(self) -> None:
        expected = {
            "arm": ArmParams,
            "cylinder": CylinderParams,
            "pid": PIDGains,
            "sensor": SensorParams,
            "model": ModelParams,
        }
        for f in fields(self):
            _require(
                isinstance(getattr(self, f.name), expected[f.name]),
                f"SystemParams.{f.name} must be a {expected[f.name].__name__}",
            )
        ratio = self.model.timestep / self.pid.period
        _require(
            ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) < 1e-9,
            "ModelParams.timestep must be an integer multiple of PIDGains.period "
            f"(cylinder ticks per physics step), got {self.model.timestep} / {self.pid.period}",
        )

    @property
    def ticks_per_physics_step(self) -> int:
        """Inner-loop (cylinder / PID) ticks per MuJoCo step."""
        return round(self.model.timestep / self.pid.period)

    @property
    def n_cylinders(self) -> int:
        """Two drive cylinders per segment (agonist, antagonist)."""
        return 2 * self.arm.n_segments

    # ------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        """Plain, strict-JSON data (a non-finite number, such as the default infinite
        ``pressure_saturation``, is the string ``"inf"``, ``"-inf"`` or ``"nan"``)."""
        return _encode(asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SystemParams:
        """The inverse of :meth:`to_dict`; missing groups and fields keep their defaults, unknown ones
        are an error naming them, and every value is validated as on construction."""
        groups = {f.name: f for f in fields(cls)}
        unknown = set(data) - set(groups)
        if unknown:
            raise ValueError(f"unknown parameter group(s) {sorted(unknown)}; known: {sorted(groups)}")
        built = {}
        for name, value in data.items():
            kind = {
                "arm": ArmParams,
                "cylinder": CylinderParams,
                "pid": PIDGains,
                "sensor": SensorParams,
                "model": ModelParams,
            }[name]
            if not isinstance(value, dict):
                raise ValueError(f"parameter group {name!r} must be a mapping, got {type(value).__name__}")
            known = {f.name for f in fields(kind)}
            bad = set(value) - known
            if bad:
                raise ValueError(f"unknown {name} parameter(s) {sorted(bad)}; known: {sorted(known)}")
            values = {k: tuple(_decode(x) for x in v) if isinstance(v, list) else _decode(v) for k, v in value.items()}
            built[name] = kind(**values)
        return cls(**built)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(
            json.dumps({"format": PARAMS_FORMAT, "params": self.to_dict()}, indent=1, allow_nan=False)
        )

    @classmethod
    def load(cls, path: str | Path) -> SystemParams:
        """A parameter file written by :meth:`save`; the error names the file and what is wrong with it.
        A fitted twin (``softarm-gym sysid``) is refused: it is more than a SystemParams, and
        :func:`softarm_gym.realism.load_twin` loads all of it."""
        params, data = read_parameter_file(path)
        if data.get("rig_instance") is not None:
            raise ValueError(
                f"{path} is a fitted twin (softarm-gym sysid), and SystemParams.load would drop its fitted rig "
                f"instance: load both with softarm_gym.realism.load_twin({str(path)!r}), or make the env "
                "with gym.make(<a -Rig id>, params=...)"
            )
        return params


def read_parameter_file(path: str | Path) -> tuple[SystemParams, dict[str, Any]]:
    """The SystemParams of a parameter or fitted-twin file, and the file's whole JSON object; every
    error names the file and what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"parameter file not found: {path}")
    from softarm_gym._files import read_json_object

    data = read_json_object(path, "parameter file")
    try:
        if data.get("format") not in PARAMS_FILE_FORMATS:
            raise ValueError(f"format {data.get('format')!r} is not one of {list(PARAMS_FILE_FORMATS)}")
        if "params" not in data:
            raise ValueError("no 'params' mapping (not a softarm-gym parameter or fitted file)")
        if not isinstance(data["params"], dict):
            raise ValueError("'params' must be a mapping")
        return SystemParams.from_dict(data["params"]), data
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path} is not a valid parameter file: {err}") from err
