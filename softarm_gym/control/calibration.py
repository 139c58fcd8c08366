"""Self-calibration of the controller's static map, the way a lab does it: through the backend only.

    from softarm_gym.control.calibration import calibrate
    cal = calibrate(env)            # any env or Backend: simulator, rig emulator, real rig
    cal.save("arm_calibration.json")
    softarm-gym calibrate --env SoftArm-Reach-Rig-v0 --seed 3 --out arm_calibration.json

The procedure (:class:`CalibrationSettings`) commands piston steps and reads
markers and piston feedback, nothing else. The twelve cylinders go in two
groups that bend neighbouring segments opposite ways (group 0: the agonists of
even segments and the antagonists of odd ones; group 1: the rest), so the arm
zig-zags instead of curling up. Each group steps from rest up to two levels,
back down to the lower one and to rest, holding each level ``settle`` seconds
and then averaging the markers over ``average`` seconds. Alg. 1 on the
averaged markers gives each segment's steady curvature; per channel group
the slope between the two rising levels, over the piston travel the feedback
measured between them (a rig rate-limits its commands), is its gain (an offset such as the
elastomer's hysteresis cancels in the slope), the rising and falling values
at the lower level give the hysteresis band, and the two big rising steps'
transients give the piston-to-curvature lag. With the defaults a calibration runs 72 s
of arm time (1440 control periods, about 0.6 s of CPU in simulation).

The same procedure calibrates the real rig: after the jrk counts and mocap
frame calibration of :mod:`softarm_gym.hardware.calibration`, it runs on the
:class:`~softarm_gym.hardware.rig.RigBackend` unchanged.

``ArmCalibration.nominal`` is the design-nominal map (full stroke bends a free
segment to about 35 1/m, SPEC 1.1): what an env's built-in loop assumes when
nobody calibrated it. The classical baseline never uses it.
"""

from __future__ import annotations

import contextlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym import _progress
from softarm_gym import kinematics as kin
from softarm_gym._files import load_json
from softarm_gym.backend import Backend
from softarm_gym.control.loops import StaticMap
from softarm_gym.params import MAX_CURVATURE

__all__ = ["DESIGN_FULL_STROKE_CURVATURE", "ArmCalibration", "CalibrationSettings", "CalibrationError", "calibrate"]

DESIGN_FULL_STROKE_CURVATURE = 35.0
"""The arm's design figure, 1/m: a full stroke of one cylinder bends a free segment this far (SPEC 1.1)."""

_NOMINAL_LAG = 0.15
"""Design estimate of the piston-to-curvature lag (tube and arm), s."""


class CalibrationError(RuntimeError):
    """The arm did not respond as a calibration needs (a cylinder bends the wrong way or not at all)."""


@dataclass(frozen=True)
class ArmCalibration:
    """A calibration of one arm: its static map and what it was measured on."""

    n_segments: int
    segment_length: float
    """m."""
    stroke: float
    """Piston stroke the map was measured over, m."""
    gain_agonist: tuple[float, ...]
    """Steady curvature per metre of agonist piston, (1/m)/m (bends negative), one per segment."""
    gain_antagonist: tuple[float, ...]
    """Steady curvature per metre of antagonist piston, (1/m)/m (bends positive), one per segment."""
    lag: float
    """First-order lag from piston feedback to curvature, s."""
    hysteresis: tuple[float, ...] = ()
    """Measured half-width of the hysteresis band per channel group (agonist, antagonist per segment), 1/m;
    signed as measured (noise makes a band that is not there slightly negative). Recorded, not used by the loops."""
    source: str = "nominal"
    """What it was measured on (``nominal``: not measured)."""
    settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (isinstance(self.n_segments, int) and self.n_segments >= 1):
            raise ValueError(f"ArmCalibration.n_segments must be a positive int, got {self.n_segments!r}")
        for name in ("segment_length", "stroke"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"ArmCalibration.{name} must be positive and finite, got {value!r}")
        for name in ("gain_agonist", "gain_antagonist"):
            if len(getattr(self, name)) != self.n_segments:
                raise ValueError(f"ArmCalibration.{name} needs {self.n_segments} values")
        if self.hysteresis and len(self.hysteresis) != 2 * self.n_segments:
            raise ValueError(f"ArmCalibration.hysteresis needs {2 * self.n_segments} values or none")
        for i, value in enumerate(self.hysteresis):
            # signed as measured: on an arm without hysteresis the band's noise is a few 0.01 1/m either way
            if type(value) not in (int, float) or not abs(value) <= MAX_CURVATURE:
                raise ValueError(f"ArmCalibration.hysteresis[{i}] must be within +-{MAX_CURVATURE} 1/m, got {value!r}")
        self.static_map  # validates the gains and the lag  # noqa: B018

    @property
    def static_map(self) -> StaticMap:
        return StaticMap(tuple(self.gain_agonist), tuple(self.gain_antagonist), self.lag)

    @classmethod
    def nominal(cls, n_segments: int, segment_length: float, stroke: float) -> ArmCalibration:
        """The design-nominal map (not a measurement): every channel ``35 1/m / stroke``."""
        gain = DESIGN_FULL_STROKE_CURVATURE / stroke
        return cls(n_segments, segment_length, stroke, (gain,) * n_segments, (gain,) * n_segments, _NOMINAL_LAG)

    def check_fits(self, backend: Backend) -> None:
        """Raise ``ValueError`` unless this calibration is for an arm like ``backend``'s."""
        mine = (self.n_segments, self.segment_length, self.stroke)
        theirs = (backend.n_segments, backend.segment_length, backend.stroke)
        if mine[0] != theirs[0] or not np.allclose(mine[1:], theirs[1:], rtol=1e-6, atol=0):
            raise ValueError(
                f"calibration is for {mine[0]} segments of {mine[1]} m and a {mine[2]} m stroke; "
                f"this arm has {theirs[0]} segments of {theirs[1]} m and a {theirs[2]} m stroke"
            )

    # ------------------------------------------------------------ files
    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=1))

    @classmethod
    def load(cls, path: str | Path) -> ArmCalibration:
        def build(data: dict) -> ArmCalibration:
            for name in ("gain_agonist", "gain_antagonist", "hysteresis"):
                if name in data:
                    if not isinstance(data[name], list) or any(isinstance(v, bool) for v in data[name]):
                        raise ValueError(f"{name} must be a list of numbers")
                    data[name] = tuple(float(v) for v in data[name])
            return cls(**data)

        return load_json(path, "arm calibration file", build, valid="arm calibration")


@dataclass(frozen=True)
class CalibrationSettings:
    """The step program of :func:`calibrate` (defaults: 72 s of arm time)."""

    levels: tuple[float, float] = (0.2, 0.95)
    """The two piston levels, fractions of the stroke."""
    settle: float = 3.0
    """Time to hold a level before averaging, s (the arm settles in 2-3 s)."""
    average: float = 6.0
    """Averaging time at each level, s (120 mocap frames at 20 Hz: the distal segments'
    Alg. 1 estimate has about 3 1/m of noise a frame)."""

    def __post_init__(self) -> None:
        low, high = self.levels
        if not 0.0 < low < high <= 1.0:
            raise ValueError(f"calibration levels must satisfy 0 < low < high <= 1, got {self.levels}")
        if not (self.settle > 0 and self.average > 0):
            raise ValueError("calibration settle and average times must be positive")


def _groups(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Cylinder masks of the two groups: neighbouring segments bend opposite ways."""
    first = np.zeros(2 * n, dtype=bool)
    for i in range(n):
        first[2 * i + (i % 2)] = True  # agonist of even segments, antagonist of odd ones
    return first, ~first


def _hold(backend: Backend, targets: np.ndarray, periods: int) -> tuple[np.ndarray, np.ndarray]:
    """Command ``targets`` every period for ``periods`` periods (as a policy would: the rig rate-limits
    each command toward them); returns every frame's markers and piston feedback."""
    frames = []
    for _ in range(periods):
        backend.set_piston_targets(targets)
        frames.append(backend.advance())
    return np.array([m.markers for m in frames]), np.array([m.piston_positions for m in frames])


def _steady_curvatures(markers: np.ndarray, base_angle: float) -> np.ndarray:
    """Alg. 1 on the frame-averaged markers. A missing marker is left out of its average,
    and so is an outlier (a frame more than 3 mm from the marker's median: mocap
    outliers jump about 2 cm, the noise is 0.2 mm).

    A least-squares PCC fit with the known segment length would halve the noise of
    the distal segments, but it is biased by up to 5 % wherever the arm is not
    exactly piecewise constant curvature (the simulated chain's markers are not);
    Alg. 1 is unbiased to 0.3 %, so the noise is averaged out instead."""
    median = np.nanmedian(markers, axis=0)
    near = np.hypot(*np.moveaxis(markers - median, -1, 0)) <= 3e-3  # (frames, markers)
    kept = np.where(near[..., None], markers, np.nan)
    with np.errstate(invalid="ignore"):
        mean = np.nanmean(kept, axis=0) if near.any(axis=0).all() else median
    if not np.all(np.isfinite(mean)):
        raise CalibrationError("a marker was missing in every frame of a calibration level")
    return kin.curvatures_from_markers(mean, base_angle)[0]


def _fit_lag(transients: list[tuple[np.ndarray, np.ndarray]], noise: np.ndarray, period: float) -> float:
    """The first-order lag that best maps the static map of the piston feedback onto the
    measured curvatures over the given step transients: weighted least squares over a grid
    of 10 ms to 1 s. Each segment's residual is weighted by its per-frame noise (Alg. 1 gets
    noisier along the chain: 0.4 to 3 1/m at 0.2 mm of mocap noise), a residual beyond 5
    noise s.d. counts as 5 (a mocap outlier), and a frame with a missing marker counts nothing.
    Each transient starts from the steady state of the level before it."""
    weight = 1.0 / np.maximum(noise, 1e-3)
    best, best_cost = 0.0, math.inf
    for tau in np.arange(0.01, 1.0, 0.01):
        alpha = 1.0 - math.exp(-period / tau)
        cost = 0.0
        for curvatures, modelled in transients:
            lagged = modelled[0].copy()
            for k, target in zip(curvatures, modelled, strict=True):
                lagged += alpha * (target - lagged)
                cost += float(np.nansum(np.minimum(((k - lagged) * weight) ** 2, 25.0)))
        if cost < best_cost:
            best, best_cost = float(tau), cost
    return best


def calibrate(
    target: Any,
    settings: CalibrationSettings | None = None,
    rng: np.random.Generator | None = None,
    progress: bool = False,
) -> ArmCalibration:
    """Calibrate the static map of the arm behind ``target`` (an env or a :class:`Backend`).

    Runs the step program of the module docstring through the backend interface
    and leaves the arm at rest; an env must be reset before its next episode.
    ``progress`` shows a bar over the levels (on the rig the program takes 72 s).
    Raises :class:`CalibrationError` if a channel group does not bend its segment
    the expected way.
    """
    backend = target.unwrapped.backend if hasattr(target, "unwrapped") else target
    if not isinstance(backend, Backend):
        raise TypeError(f"calibrate() needs a softarm env or a Backend, got {type(target).__name__}")
    s = settings or CalibrationSettings()
    n, stroke, period = backend.n_segments, backend.stroke, backend.control_period
    settle, average = max(1, round(s.settle / period)), max(1, round(s.average / period))
    rng = rng if rng is not None else np.random.default_rng(0)
    backend.reset(rng)
    sign = np.where(np.arange(2 * n) % 2 == 1, 1.0, -1.0)  # antagonists bend positive
    rising = np.zeros((2, 2 * n))  # curvature of each cylinder's segment at the two rising levels
    pistons_at = np.zeros((2, 2 * n))  # and the piston feedback there (the rig may not reach a command)
    falling = np.zeros(2 * n)
    steps: list[tuple[np.ndarray, np.ndarray]] = []  # the rising step's transient of each group
    spread: list[np.ndarray] = []  # per-frame Alg. 1 s.d. per segment at the steady levels
    low, high = s.levels
    groups = list(_groups(n))
    bar = _progress.progress(4 * len(groups), "calibrate", unit="level") if progress else contextlib.nullcontext()
    with bar:
        for group in groups:
            for step, level in enumerate((low, high, low, 0.0)):
                targets = np.where(group, level * stroke, 0.0)
                markers, pistons = _hold(backend, targets, settle + average)
                k = _steady_curvatures(markers[settle:], backend.base_angle)
                per_cylinder = np.repeat(k, 2)[group]
                if step < 2:
                    rising[step, group] = per_cylinder
                    pistons_at[step, group] = pistons[settle:].mean(axis=0)[group]
                elif step == 2:
                    falling[group] = per_cylinder
                if step == 1:  # the big rising step's transient gives the lag
                    frames = np.array([kin.curvatures_from_markers(m, backend.base_angle)[0] for m in markers])
                    steps.append((frames[:settle], pistons[:settle]))
                    spread.append(np.nanstd(frames[settle:], axis=0))
                if progress:
                    _progress.tick()
    backend.set_piston_targets(np.zeros(2 * n))
    travel = pistons_at[1] - pistons_at[0]
    if not np.all(travel > 0.25 * (high - low) * stroke):
        short = [int(c) for c in np.flatnonzero(~(travel > 0.25 * (high - low) * stroke))]
        raise CalibrationError(
            f"cylinder(s) {short} did not follow the calibration steps "
            f"(moved {np.round(travel[short] * 1e3, 2).tolist()} mm)"
        )
    gains = sign * (rising[1] - rising[0]) / travel
    if not np.all(gains > 0):
        bad = [int(c) for c in np.flatnonzero(~(gains > 0))]
        raise CalibrationError(
            f"cylinder(s) {bad} did not bend their segment the expected way "
            f"(gains {np.round(gains[bad], 1).tolist()} (1/m)/m)"
        )
    hysteresis = sign * (falling - rising[0]) / 2.0
    ago, ant = gains[0::2], gains[1::2]
    static = StaticMap(tuple(ago.tolist()), tuple(ant.tolist()), 0.0)
    mean, difference = static.mean_and_difference()
    transients = [
        (k, np.array([mean * (x[1::2] - x[0::2]) + difference * (x[1::2] + x[0::2]) for x in x_frames]))
        for k, x_frames in steps
    ]
    lag = _fit_lag(transients, np.mean(spread, axis=0), period)
    return ArmCalibration(
        n,
        backend.segment_length,
        stroke,
        tuple(ago.tolist()),
        tuple(ant.tolist()),
        lag,
        tuple(hysteresis.tolist()),
        type(backend).__name__,
        {"levels": list(s.levels), "settle": s.settle, "average": s.average},
    )
