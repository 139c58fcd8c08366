"""Controllers of the paper's cascade (Sec. IV-D, IV-E, Fig. 5, Fig. 9), numpy only.

* :class:`MarkerIntegrity` - the main control algorithm's check of new marker
  measurements against history (reject dropouts and jumps, hold instead).
* :class:`CurvatureEstimator` - curvatures from markers (Alg. 1 chained),
  low-pass filtered or fused with the piston feedback.
* :class:`SegmentController` - the 20 Hz outer loop: per-segment PI on the
  curvature error with the paper's four drive states (Fig. 5).

The 1 kHz inner piston-position PID belongs to the drive unit (on the rig it
runs inside each jrk motor controller): see :class:`softarm_gym.physics.drive.DriveBank`.
None of these know whether they drive the simulator or the rig.

Their per-frame updates are small scalar loops compiled with numba (the
``_*_kernel`` functions): on 7 markers and 6 segments a numpy version costs
tens of microseconds of call overhead a frame, more than the arithmetic.
The kernels are tested against the numpy forms in :mod:`softarm_gym.kinematics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from softarm_gym import kinematics as kin

__all__ = [
    "StaticMap",
    "IntegrityParams",
    "MarkerIntegrity",
    "EstimatorParams",
    "CurvatureEstimator",
    "OuterPIGains",
    "SegmentController",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class StaticMap:
    """What the controller assumes of the arm: steady curvature per piston displacement of
    each channel group, ``k_i = g_ant,i x_ant,i - g_ago,i x_ago,i`` (1/m per m), and the
    first-order lag from piston to curvature (s). It comes from a calibration
    (:class:`softarm_gym.control.calibration.ArmCalibration`); the controllers hold no default."""

    gain_agonist: tuple[float, ...]
    """(1/m)/m, one per segment: how far the agonist piston bends the segment negative."""
    gain_antagonist: tuple[float, ...]
    """(1/m)/m, one per segment: how far the antagonist piston bends the segment positive."""
    lag: float
    """First-order lag from piston to curvature (tube and arm), s."""

    def __post_init__(self) -> None:
        n = len(self.gain_agonist)
        if n == 0 or len(self.gain_antagonist) != n:
            raise ValueError("StaticMap needs one agonist and one antagonist gain per segment")
        for g in (*self.gain_agonist, *self.gain_antagonist):
            if not (math.isfinite(g) and g > 0):
                raise ValueError(f"StaticMap gains must be positive and finite, got {g!r}")
        if not (math.isfinite(self.lag) and self.lag >= 0):
            raise ValueError(f"StaticMap.lag must be finite and >= 0, got {self.lag!r}")

    @property
    def n_segments(self) -> int:
        return len(self.gain_agonist)

    def mean_and_difference(self) -> tuple[Array, Array]:
        """``(g_ant + g_ago) / 2`` and ``(g_ant - g_ago) / 2``: the map is ``m (x_ant - x_ago) + d (x_ant + x_ago)``."""
        ago, ant = np.asarray(self.gain_agonist), np.asarray(self.gain_antagonist)
        return (ant + ago) / 2.0, (ant - ago) / 2.0

    def feedforward(self) -> tuple[Array, Array]:
        """Piston per curvature for a positive reference (antagonist, 1 / g_ant) and a negative one (1 / g_ago), m m."""
        return 1.0 / np.asarray(self.gain_antagonist), 1.0 / np.asarray(self.gain_agonist)


@dataclass(frozen=True)
class IntegrityParams:
    """Thresholds of the measurement integrity check (paper Sec. IV-D)."""

    max_jump: float = 0.015
    """Largest plausible distance from the constant-velocity prediction, m
    (below the 2 cm outlier size; real motion deviates from the prediction by
    its change over one period, up to about 1 cm when all six segments swing
    through 35 1/m at once). Most outliers also fail the inextensibility check."""
    length_tolerance: float = 0.002
    """Slack on the inextensibility check |m_i - m_(i-1)| in [chord(k_max), L], m."""
    max_curvature: float = 45.0
    """Curvature bound used for the shortest plausible chord, 1/m."""
    reacquire_after: int = 5
    """Accept a marker again after this many consecutive rejections (re-lock after a real fast move)."""
    enabled: bool = True
    """False: pass measurements through (dropouts are still held, as NaN cannot be used)."""


class MarkerIntegrity:
    """Validates each mocap frame against history and the arm's inextensibility.

    A marker is rejected when it is missing (NaN), lies more than
    ``max_jump`` from its constant-velocity prediction, or sits at an
    impossible distance from its neighbour toward the base (each segment is
    inextensible: the chord between its end markers lies between
    ``2 sin(k_max L / 2) / k_max`` and ``L``). A rejected marker is replaced by
    its prediction (which coasts to a hold: the velocity halves every frame).
    The base marker is the arm's grounded origin and is known a priori.
    """

    def __init__(
        self,
        n_segments: int,
        segment_length: float,
        params: IntegrityParams | None = None,
        base: ArrayLike = (0.0, 0.0),
    ) -> None:
        self.params = params or IntegrityParams()
        self.n_markers = n_segments + 1
        self.segment_length = segment_length
        self.base = np.asarray(base, dtype=float)
        kL = self.params.max_curvature * segment_length
        self._min_chord = 2.0 * math.sin(kL / 2) / self.params.max_curvature - self.params.length_tolerance
        self._max_chord = segment_length + self.params.length_tolerance
        self.reset(None)

    def reset(self, markers: ArrayLike | None) -> None:
        """Start over from ``markers`` (or the straight arm if None or incomplete), at rest."""
        straight = self.base + np.outer(np.arange(self.n_markers) * self.segment_length, [0.0, 1.0])
        self.accepted = straight
        self.velocity = np.zeros((self.n_markers, 2))
        self._rejections = np.zeros(self.n_markers, dtype=int)
        self.rejected_count = 0
        if markers is not None:
            m = np.asarray(markers, dtype=float)
            self.accepted = np.where(np.isfinite(m), m, straight)
            self.accepted[0] = self.base

    def update(self, markers: ArrayLike) -> tuple[Array, NDArray[np.bool_]]:
        """Check one frame ``(n+1, 2)``; returns ``(clean markers, rejected mask)``
        (``rejected_count`` then holds the number of rejected markers)."""
        m = np.asarray(markers, dtype=float)
        if m.shape != (self.n_markers, 2):
            raise ValueError(f"markers must have shape {(self.n_markers, 2)}, got {m.shape}")
        p = self.params
        clean = np.empty((self.n_markers, 2))
        rejected = np.empty(self.n_markers, dtype=np.bool_)
        self.rejected_count = _integrity_kernel(
            m,
            self.accepted,
            self.velocity,
            self._rejections,
            self.base,
            p.max_jump,
            self._min_chord,
            self._max_chord,
            p.reacquire_after,
            p.enabled,
            clean,
            rejected,
        )
        return clean, rejected


@numba.njit(cache=True)
def _integrity_kernel(
    m, accepted, velocity, rejections, base, max_jump, min_chord, max_chord, reacquire_after, enabled, clean, rejected
):  # pragma: no cover - compiled
    """One frame of :meth:`MarkerIntegrity.update`; updates ``accepted``, ``velocity``,
    ``rejections`` and returns the number of rejected markers."""
    n = m.shape[0]
    predicted = accepted + velocity  # constant velocity over one period
    for i in range(n):
        finite = math.isfinite(m[i, 0]) and math.isfinite(m[i, 1])
        bad = not finite
        if enabled and finite:
            bad = math.hypot(m[i, 0] - predicted[i, 0], m[i, 1] - predicted[i, 1]) > max_jump
        rejected[i] = bad
        source = predicted if bad else m
        clean[i, 0], clean[i, 1] = source[i, 0], source[i, 1]
    clean[0, 0], clean[0, 1] = base[0], base[1]
    rejected[0] = False
    if enabled:
        # Each marker must be at a plausible chord from the previous one; walk out
        # from the base, since replacing a marker by its prediction changes the next chord.
        for i in range(1, n):
            chord = math.hypot(clean[i, 0] - clean[i - 1, 0], clean[i, 1] - clean[i - 1, 1])
            if not rejected[i] and not (min_chord <= chord <= max_chord):
                rejected[i] = True
                clean[i, 0], clean[i, 1] = predicted[i, 0], predicted[i, 1]
    for i in range(n):
        finite = math.isfinite(m[i, 0]) and math.isfinite(m[i, 1])
        # Re-acquire a marker rejected too long: the prediction has lost it.
        stale = rejected[i] and rejections[i] >= reacquire_after and finite
        if stale:
            clean[i, 0], clean[i, 1] = m[i, 0], m[i, 1]
            rejected[i] = False
        rejections[i] = rejections[i] + 1 if rejected[i] else 0
        # Velocity from accepted measurements only; a predicted marker keeps coasting, slowing down;
        # a re-acquired marker's jump is not a velocity.
        for c in range(2):
            if stale:
                velocity[i, c] = 0.0
            elif rejected[i]:
                velocity[i, c] = 0.5 * velocity[i, c]
            else:
                velocity[i, c] = clean[i, c] - accepted[i, c]
            accepted[i, c] = clean[i, c]
    count = 0
    for i in range(n):
        count += rejected[i]
    return count


@dataclass(frozen=True)
class EstimatorParams:
    """Curvature estimation from markers, optionally fused with piston feedback."""

    mode: str = "fused"
    """``"mocap"``: the paper's curvature algorithm (Alg. 1, chained) low-pass filtered.
    ``"fused"``: a complementary filter; piston feedback through the calibrated
    static map (:class:`StaticMap`) gives the fast part, mocap corrects its bias slowly (beyond the paper)."""
    time_constant: float = 0.1
    """Low-pass filter of the mocap estimate (``"mocap"``), s."""
    bias_time_constant: float = 3.0
    """How fast mocap corrects the model's bias (``"fused"``), s."""
    settled_band: float = 1.0
    """The bias adapts only while the lagged model is within this of its input, 1/m."""

    def __post_init__(self) -> None:
        if self.mode not in ("mocap", "fused"):
            raise ValueError(f"EstimatorParams.mode must be 'mocap' or 'fused', got {self.mode!r}")
        for name in ("time_constant", "bias_time_constant", "settled_band"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"EstimatorParams.{name} must be finite and >= 0, got {value!r}")


def _smoothing(period: float, time_constant: float) -> float:
    """Per-period gain of a first-order filter (1: no filtering)."""
    return 1.0 if time_constant <= 0 else 1.0 - math.exp(-period / time_constant)


class CurvatureEstimator:
    """Segment curvatures from clean markers (Alg. 1 chained) and piston feedback.

    With 0.2 mm marker noise the per-frame mocap estimate of the distal
    segments is noisy (about 3 1/m s.d. for segment 6: the tangent error
    accumulates along the chain, and a least-squares PCC fit of all markers
    does hardly better), which a curvature loop fast enough to settle in 3 s
    passes on as about 0.6 1/m of wander. The ``"fused"`` mode removes most of
    it: ``k = lag(g (x_ant - x_ago)) + b``, where the bias ``b`` follows the
    mocap residual with a time constant of seconds, so the estimate is unbiased
    against the markers while its noise is the mocap noise averaged over that
    time. ``raw`` always holds the unfiltered Alg. 1 estimate. The ``"fused"`` mode
    needs a :class:`StaticMap` (:meth:`set_map`); ``"mocap"`` needs none.
    """

    def __init__(
        self,
        n_segments: int,
        base_angle: float,
        period: float,
        params: EstimatorParams | None = None,
        static_map: StaticMap | None = None,
    ) -> None:
        self.n_segments = n_segments
        self.base_angle = base_angle
        self.period = period
        self.params = p = params or EstimatorParams()
        self._alpha = _smoothing(period, p.time_constant)
        self._alpha_bias = _smoothing(period, p.bias_time_constant)
        self.static_map: StaticMap | None = None
        if static_map is not None:
            self.set_map(static_map)
        self.raw = np.zeros(n_segments)
        self.estimate = np.zeros(n_segments)
        self.model = np.zeros(n_segments)
        self.bias = np.zeros(n_segments)

    def set_map(self, static_map: StaticMap) -> None:
        """Use ``static_map`` (from a calibration) for the piston part of the ``"fused"`` estimate."""
        if static_map.n_segments != self.n_segments:
            raise ValueError(f"static map is for {static_map.n_segments} segments, the estimator has {self.n_segments}")
        self.static_map = static_map
        self._map_mean, self._map_difference = static_map.mean_and_difference()
        self._alpha_lag = _smoothing(self.period, static_map.lag)

    def _require_map(self) -> None:
        if self.static_map is None and self.params.mode == "fused":
            raise RuntimeError("the fused estimator needs a static map from a calibration (set_map)")

    def _static_map(self, pistons: ArrayLike | None) -> Array:
        if pistons is None or self.static_map is None:
            return np.zeros(self.n_segments)
        x = np.asarray(pistons, dtype=float)
        return self._map_mean * (x[1::2] - x[0::2]) + self._map_difference * (x[1::2] + x[0::2])

    def reset(self, markers: ArrayLike, pistons: ArrayLike | None = None) -> Array:
        self._require_map()
        self.raw = kin.curvatures_from_markers(markers, self.base_angle)[0]
        self.model = self._static_map(pistons)
        # Episodes start from the depressurized rest state, where the static map
        # holds; a bias taken from one noisy frame would take seconds to forget.
        self.bias = np.zeros(self.n_segments)
        self.estimate = self.model.copy() if self.params.mode == "fused" else self.raw.copy()
        self._load_kernel(markers, pistons)
        return self.estimate

    def _load_kernel(self, markers: ArrayLike, pistons: ArrayLike | None) -> None:
        """Runs :meth:`update`'s kernel once on scratch copies, so that its first call (a compile after an
        install, seconds) falls in reset and not in the first step, where the rig's watchdog runs."""
        x = None if pistons is None else np.array(pistons, dtype=float)
        self._frame(
            np.array(markers, dtype=float), x, *(a.copy() for a in (self.raw, self.model, self.bias, self.estimate))
        )

    def _frame(self, m: Array, pistons: Array | None, raw: Array, model: Array, bias: Array, estimate: Array) -> None:
        """A frame's compiled part, into the arrays given: Alg. 1 into ``raw``; in fused mode also the map, lag
        and bias into ``model``, ``bias`` and ``estimate``."""
        if self.params.mode != "fused":
            _chained_curvatures(m, self.base_angle, raw)
            return
        self._require_map()
        x = np.zeros(2 * self.n_segments) if pistons is None else pistons
        _fused_kernel(
            m, self.base_angle, x, self._map_mean, self._map_difference, self._alpha_lag, self._alpha_bias,
            self.params.settled_band, raw, model, bias, estimate,
        )  # fmt: skip

    def update(self, markers: ArrayLike, pistons: ArrayLike | None = None) -> Array:
        """One frame of clean markers (and piston feedback, m) -> curvature estimate, 1/m."""
        m = np.asarray(markers, dtype=float)
        if m.shape != (self.n_segments + 1, 2):
            raise ValueError(f"markers must have shape {(self.n_segments + 1, 2)}, got {m.shape}")
        x = None if pistons is None else np.asarray(pistons, dtype=float)
        self._frame(m, x, self.raw, self.model, self.bias, self.estimate)
        if self.params.mode != "fused":
            self.estimate += self._alpha * (self.raw - self.estimate)
        return self.estimate.copy()


@numba.njit(cache=True)
def _chained_curvatures(markers, theta0, k):  # pragma: no cover - compiled
    """Alg. 1 chained along the arm (as :func:`kinematics.curvatures_from_markers`) into ``k``."""
    theta = theta0
    for i in range(k.shape[0]):
        dx = markers[i + 1, 0] - markers[i, 0]
        dy = markers[i + 1, 1] - markers[i, 1]
        d = math.hypot(dx, dy)
        # wrap to (-pi, pi], as kinematics._wrap_scalar (written out: compiled code cannot call it)
        phi = math.pi - (math.pi - (math.atan2(dy, dx) - theta)) % (2.0 * math.pi)
        theta += 2.0 * phi
        k[i] = 2.0 * math.sin(phi) / d if d > 0 else math.nan


@numba.njit(cache=True)
def _fused_kernel(
    markers,
    theta0,
    pistons,
    gain_mean,
    gain_difference,
    alpha_lag,
    alpha_bias,
    settled_band,
    raw,
    model,
    bias,
    estimate,
):  # pragma: no cover - compiled
    """One frame of the ``"fused"`` estimator: ``k = lag(g_ant x_ant - g_ago x_ago) + b``, the map
    written as mean and difference so that equal gains give ``g (x_ant - x_ago)`` to the bit."""
    _chained_curvatures(markers, theta0, raw)
    for i in range(raw.shape[0]):
        x_ago, x_ant = pistons[2 * i], pistons[2 * i + 1]
        target = gain_mean[i] * (x_ant - x_ago) + gain_difference[i] * (x_ant + x_ago)
        model[i] += alpha_lag * (target - model[i])
        # Learn the bias only where the model is quasi-static: in transients the
        # lag model and the arm's 0.7 Hz mode disagree, and that is no bias.
        if abs(target - model[i]) < settled_band:
            bias[i] += alpha_bias * (raw[i] - model[i] - bias[i])
        estimate[i] = model[i] + bias[i]


@dataclass(frozen=True)
class OuterPIGains:
    """Outer curvature PI (paper Sec. IV-E), per segment, at the control rate.

    The PI output is the signed piston command q (m): q > 0 drives the
    antagonist (positive curvature), q < 0 the agonist. The plant's steady gain
    is about 700 (1/m)/m, so ki gives a loop rate near 2 1/s. Gains were chosen
    on the default model with noise on (docs/control.md): set-point steps of
    both signs and across zero settle within 0.6 1/m in 3 s (pure PI); the
    feedforward from the calibrated static map then removes most of the tracking lag.
    """

    kp: float = 4.0e-4
    """Proportional gain, m per (1/m)."""
    ki: float = 3.0e-3
    """Integral gain, m per (1/m) per s."""
    feedforward: bool = True
    """Add q_ff = k_ref / g, the calibrated steady-state piston for the reference (g of the
    channel group the reference's sign selects), so the PI only corrects the residual
    (beyond the paper: Fig. 10 RMS 0.2 instead of 1.2 1/m; docs/control.md). False: the
    paper's pure PI. The map comes from :meth:`SegmentController.set_map`."""

    def __post_init__(self) -> None:
        for name in ("kp", "ki"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"OuterPIGains.{name} must be finite and >= 0, got {value!r}")


class SegmentController:
    """The per-segment outer loop with the paper's four drive states (Fig. 5).

    For each segment a PI on the curvature error ``e = k_ref - k`` produces a
    signed piston command ``q`` (clamped to +-stroke). Its sign selects the
    active cylinder: ``q >= 0`` moves the antagonist (positive curvature) to
    ``q`` with the agonist held at rest, ``q < 0`` moves the agonist to ``-q``
    with the antagonist at rest. Fig. 5's four states (curvature sign x error
    sign) are the four cases of moving the active piston forward or back.
    The drive state follows the *command* rather than the noisy measured sign:
    in steady state they agree, and at a zero crossing q passes continuously
    through 0 where both pistons are at rest, so the handover is smooth.
    Anti-windup: the integrator stops while q is clamped in the error's direction.
    The feedforward needs a :class:`StaticMap` (:meth:`set_map`).
    """

    def __init__(
        self,
        n_segments: int,
        stroke: float,
        period: float,
        gains: OuterPIGains | None = None,
        static_map: StaticMap | None = None,
    ) -> None:
        self.n_segments = n_segments
        self.stroke = stroke
        self.period = period
        self.gains = gains or OuterPIGains()
        self.integral = np.zeros(n_segments)
        self.command = np.zeros(n_segments)
        self._ff_positive = np.zeros(n_segments)
        self._ff_negative = np.zeros(n_segments)
        self.static_map: StaticMap | None = None
        if static_map is not None:
            self.set_map(static_map)

    def set_map(self, static_map: StaticMap) -> None:
        """Take the feedforward from ``static_map`` (ignored when the gains have ``feedforward=False``)."""
        if static_map.n_segments != self.n_segments:
            raise ValueError(
                f"static map is for {static_map.n_segments} segments, the controller has {self.n_segments}"
            )
        self.static_map = static_map
        if self.gains.feedforward:
            self._ff_positive, self._ff_negative = static_map.feedforward()

    def reset(self) -> None:
        self.integral[:] = 0.0
        self.command[:] = 0.0

    def update(self, k_ref: ArrayLike, k_measured: ArrayLike) -> Array:
        """One outer step: reference and measured curvatures (1/m) -> piston targets (m), shape (2n,)."""
        g = self.gains
        k_ref = np.asarray(k_ref, dtype=float)
        k_measured = np.asarray(k_measured, dtype=float)
        if k_ref.shape != (self.n_segments,) or k_measured.shape != (self.n_segments,):
            raise ValueError(f"curvatures must have shape {(self.n_segments,)}, got {k_ref.shape}, {k_measured.shape}")
        if g.feedforward and self.static_map is None:
            raise RuntimeError(
                "the feedforward needs a static map from a calibration (set_map), or OuterPIGains(feedforward=False)"
            )
        targets = np.empty(2 * self.n_segments)
        _outer_pi_kernel(
            k_ref,
            k_measured,
            g.kp,
            g.ki,
            self._ff_positive,
            self._ff_negative,
            self.period,
            self.stroke,
            self.integral,
            self.command,
            targets,
        )
        return targets

    @staticmethod
    def piston_targets(command: Array) -> Array:
        """Signed per-segment commands -> (agonist, antagonist) targets per segment, shape (2n,)."""
        targets = np.empty(2 * command.shape[0])
        targets[0::2] = np.maximum(-command, 0.0)  # agonist: negative curvature
        targets[1::2] = np.maximum(command, 0.0)  # antagonist: positive curvature
        return targets


@numba.njit(cache=True)
def _outer_pi_kernel(
    k_ref, k_measured, kp, ki, ff_positive, ff_negative, period, stroke, integral, command, targets
):  # pragma: no cover - compiled
    """One step of :meth:`SegmentController.update` for every segment."""
    for i in range(k_ref.shape[0]):
        error = k_ref[i] - k_measured[i]
        trial = integral[i] + error * period
        feedforward = ff_positive[i] if k_ref[i] >= 0.0 else ff_negative[i]
        q = feedforward * k_ref[i] + kp * error + ki * trial
        # anti-windup: hold the integrator while q is clamped in the error's direction
        if not (abs(q) > stroke and np.sign(q) == np.sign(error)):
            integral[i] = trial
        q = min(max(feedforward * k_ref[i] + kp * error + ki * integral[i], -stroke), stroke)
        command[i] = q
        targets[2 * i] = max(-q, 0.0)  # agonist: negative curvature
        targets[2 * i + 1] = max(q, 0.0)  # antagonist: positive curvature
