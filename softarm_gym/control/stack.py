"""The control stack an env runs between its backend and its policy: marker integrity check ->
curvature estimator -> outer PI (the paper's Fig. 5), with the static map they assume.

It knows the arm only through the :class:`~softarm_gym.backend.Backend` interface, so the
same stack runs on the simulator and on the rig. The env owns one and calls :meth:`reset`,
:meth:`measure` and :meth:`command`; everything else (action scaling, observations, tasks)
stays in the env.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softarm_gym.backend import Backend
from softarm_gym.control.calibration import ArmCalibration, calibrate
from softarm_gym.control.gains import DEFAULT_GAINS_FILE, ClassicalGains
from softarm_gym.control.loops import (
    CurvatureEstimator,
    EstimatorParams,
    IntegrityParams,
    MarkerIntegrity,
    OuterPIGains,
    SegmentController,
)

__all__ = ["SEGMENT_CONTROLS", "ControlStack", "StackOptions"]

SEGMENT_CONTROLS = ("default", "paper", "tuned")
"""``"default"``: the fused estimator and the feedforward of a static map; ``"paper"``: Alg. 1
from the markers and a pure PI (no map needed); ``"tuned"``: the default's structure with the gains of a
:class:`~softarm_gym.control.gains.ClassicalGains` file (tuned on training arms: the markers correct the
map within a second, which pushes through friction), what :class:`~softarm_gym.control.classical.ClassicalPolicy`
runs by default."""

Array = np.ndarray


@dataclass(frozen=True)
class StackOptions:
    """The env's control stack, as one group (the env's ``stack=``; its keywords mean the same)."""

    segment_control: str = "default"
    calibration: str | ArmCalibration | Path = "nominal"
    integrity: IntegrityParams | None = None
    estimator: EstimatorParams | None = None
    outer_gains: OuterPIGains | None = None

    gains: str | Path | ClassicalGains | None = None
    """The ``"tuned"`` stack's gains (a file or the gains; None: the package's tuned file)."""

    def build(self, backend: Backend) -> ControlStack:
        return ControlStack(
            backend, self.segment_control, self.integrity, self.estimator, self.outer_gains, self.calibration,
            self.gains,
        )  # fmt: skip


class ControlStack:
    """Integrity check, curvature estimator and segment controllers of one arm.

    ``calibration`` is ``"nominal"`` (the design figure, not a measurement), ``"auto"``
    (:func:`~softarm_gym.control.calibration.calibrate` through the backend whenever
    :meth:`calibrate_for` sees a new arm), an :class:`ArmCalibration` or its JSON file.
    """

    def __init__(
        self,
        backend: Backend,
        segment_control: str = "default",
        integrity: IntegrityParams | None = None,
        estimator: EstimatorParams | None = None,
        outer_gains: OuterPIGains | None = None,
        calibration: str | ArmCalibration | Path = "nominal",
        gains: str | Path | ClassicalGains | None = None,
    ) -> None:
        for name, value, kind in (
            ("integrity", integrity, IntegrityParams),
            ("estimator", estimator, EstimatorParams),
            ("outer_gains", outer_gains, OuterPIGains),
        ):
            if value is not None and not isinstance(value, kind):
                raise TypeError(f"{name} must be {kind.__name__} (or None), got {type(value).__name__}")
        self.backend = b = backend
        self.n = b.n_segments
        self._given = (estimator, outer_gains)
        self._gains = gains
        self.integrity = MarkerIntegrity(self.n, b.segment_length, integrity)
        self.calibration: ArmCalibration | None = None
        self.set_mode(segment_control)
        self._calibrated_for: object = None
        self._cache: dict[int, tuple[object, ArmCalibration]] = {}
        self._remembered: dict[int, tuple[object, ArmCalibration]] = {}
        self.auto_calibrate = False
        self.set_calibration(calibration)

    def set_mode(self, segment_control: str) -> None:
        """Build the estimator and the outer loop of ``segment_control`` (:data:`SEGMENT_CONTROLS`); the
        calibration in force stays. Takes effect now: call between episodes."""
        if segment_control not in SEGMENT_CONTROLS:
            raise ValueError(f"segment_control must be one of {SEGMENT_CONTROLS}, got {segment_control!r}")
        b, (estimator, outer_gains) = self.backend, self._given
        self.mode = segment_control
        if segment_control == "tuned":
            tuned = self.tuned_gains()
            estimator = estimator or EstimatorParams(
                mode="fused", bias_time_constant=tuned.bias_time_constant, settled_band=tuned.settled_band
            )
            outer_gains = outer_gains or OuterPIGains(kp=tuned.kp, ki=tuned.ki, feedforward=True)
        paper = segment_control == "paper"
        self.estimator = CurvatureEstimator(
            self.n, b.base_angle, b.control_period, estimator or EstimatorParams(mode="mocap" if paper else "fused")
        )
        self.segment_control = SegmentController(
            self.n, b.stroke, b.control_period, outer_gains or OuterPIGains(feedforward=not paper)
        )
        if self.calibration is not None:
            self._install(self.calibration)

    def tuned_gains(self) -> ClassicalGains:
        """The ``"tuned"`` stack's gains, checked against this arm."""
        gains = self._gains
        if not isinstance(gains, ClassicalGains):
            path = DEFAULT_GAINS_FILE if gains is None else Path(gains)
            gains = ClassicalGains.load(path)
            gains.check_fits(self.backend, path)
        else:
            gains.check_fits(self.backend)
        return gains

    # ------------------------------------------------------------ the static map
    def set_calibration(self, calibration: str | ArmCalibration | Path) -> None:
        """``"nominal"``, ``"auto"``, an :class:`ArmCalibration` or a path to one; in force now
        (``"auto"``: from the next :meth:`calibrate_for`)."""
        b = self.backend
        if isinstance(calibration, str) and calibration in ("nominal", "auto"):
            self.auto_calibrate = calibration == "auto"
            self._calibrated_for = None
            self._cache.clear()
            self._remembered.clear()
            cal = ArmCalibration.nominal(b.n_segments, b.segment_length, b.stroke)
        elif isinstance(calibration, ArmCalibration):
            cal, self.auto_calibrate = calibration, False
        elif isinstance(calibration, (str, Path)):
            cal, self.auto_calibrate = ArmCalibration.load(calibration), False
        else:
            raise TypeError(f"calibration must be 'nominal', 'auto', an ArmCalibration or a path, got {calibration!r}")
        cal.check_fits(b)
        self._install(cal)

    def calibrate_for(self, arm: object, rng: Callable[[], np.random.Generator]) -> None:
        """Under ``"auto"``, calibrate through the backend unless ``arm`` (any key naming the
        physical arm, e.g. its rig instance) was calibrated last; the arm is left at rest.
        ``rng`` makes the calibration's noise stream, called only when it runs. An arm met
        again after others (the same object: one of a pool of rigs) gets its own calibration
        back, as a lab keeps one per arm (the last 32 arms are kept)."""
        if not self.auto_calibrate or self._calibrated_for == arm:
            return
        cached = self._remembered.get(id(arm)) or self._cache.get(id(arm))
        if cached is not None and cached[0] is arm:
            self._install(cached[1])
        else:
            self._install(calibrate(self.backend, rng=rng()))
            if len(self._cache) >= 32:
                self._cache.pop(next(iter(self._cache)))
            self._cache[id(arm)] = (arm, self.calibration)  # type: ignore[assignment]
        self._calibrated_for = arm

    def remember(self, arm: object, calibration: ArmCalibration) -> None:
        """Under ``"auto"``, install ``calibration`` whenever ``arm`` comes (instead of measuring it): the
        calibration a lab made of that arm once. Kept until :meth:`set_calibration`; never evicted."""
        calibration.check_fits(self.backend)
        self._remembered[id(arm)] = (arm, calibration)
        if self._calibrated_for is arm:
            self._install(calibration)

    def _install(self, calibration: ArmCalibration) -> None:
        self.calibration = calibration
        self.estimator.set_map(calibration.static_map)
        self.segment_control.set_map(calibration.static_map)

    # ------------------------------------------------------------ the loop
    def reset(self, markers: Array, pistons: Array) -> tuple[Array, Array]:
        """Start an episode from the first measurement: ``(checked markers, curvature estimate)``."""
        self.integrity.reset(None)
        clean, _ = self.integrity.update(markers)
        curvatures = self.estimator.reset(clean, pistons).copy()
        self.segment_control.reset()
        return clean, curvatures

    def measure(self, markers: Array, pistons: Array) -> tuple[Array, Array]:
        """One period's measurement through the integrity check and the estimator."""
        clean, _ = self.integrity.update(markers)
        return clean, self.estimator.update(clean, pistons)

    def command(self, curvature_setpoints: Array) -> Array:
        """Piston targets (m) that track ``curvature_setpoints`` (1/m) from the current estimate."""
        return self.segment_control.update(curvature_setpoints, self.estimator.estimate)

    @property
    def estimate(self) -> Array:
        return self.estimator.estimate

    @property
    def rejected_count(self) -> int:
        return self.integrity.rejected_count
