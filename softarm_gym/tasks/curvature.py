"""Segment-curvature tracking (paper Sec. V-A, Fig. 10-11): each segment follows a reference profile."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from softarm_gym.tasks.base import ArmGeometry, ArmState, Goal, Task

__all__ = ["SineProfile", "fig10_profile", "fig11_profile", "CurvatureWeights", "CurvatureTask"]


@dataclass(frozen=True)
class SineProfile:
    """Per-segment references ``k_i(t) = centre_i + amplitude_i sin(2 pi t / period_i + phase_i)``, 1/m."""

    centre: np.ndarray
    amplitude: np.ndarray
    period: np.ndarray
    phase: np.ndarray
    _omega: np.ndarray = field(init=False, repr=False, compare=False)
    _rate_amplitude: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Per-step constants, computed once (the same expressions as written out in rate()).
        omega = 2 * np.pi / self.period
        object.__setattr__(self, "_omega", omega)
        object.__setattr__(self, "_rate_amplitude", self.amplitude * omega)

    def __call__(self, t: float) -> np.ndarray:
        return self.centre + self.amplitude * np.sin(2 * np.pi * t / self.period + self.phase)

    def rate(self, t: float) -> np.ndarray:
        """d k_ref / dt = amplitude w cos(w t + phase) with w = 2 pi / period, 1/(m s)."""
        return self._rate_amplitude * np.cos(self._omega * t + self.phase)


def _single(n: int, segment: int, centre: float) -> SineProfile:
    c, a = np.zeros(n), np.zeros(n)
    c[segment], a[segment] = centre, 5.0
    return SineProfile(c, a, np.full(n, 9.0), np.zeros(n))


def fig10_profile(n: int = 6) -> SineProfile:
    """Fig. 10: the second segment tracks 5 sin(2 pi t / 9) - 15 1/m (one cylinder active); others 0."""
    return _single(n, 1, -15.0)


def fig11_profile(n: int = 6) -> SineProfile:
    """Fig. 11: the fourth segment tracks 5 sin(2 pi t / 9) 1/m (crossing zero: both cylinders); others 0."""
    return _single(n, 3, 0.0)


@dataclass(frozen=True)
class CurvatureWeights:
    """Weights of the curvature-tracking reward terms (env kwargs ``reward_<term>_weight``)."""

    curvature: float = 1.0
    """Times -(mean |k_ref - k| over segments / 5 1/m)."""
    action: float = 0.05
    """Times -|a_t - a_(t-1)|^2."""


class CurvatureTask(Task):
    """Track per-segment curvature references: ``"fig10"``, ``"fig11"`` or ``"random"``
    (each segment a sinusoid with centre in +-15, amplitude 0-8, period 4-12 s,
    random phase, every episode)."""

    weights: CurvatureWeights
    default_control_mode = "piston"
    max_episode_steps = 360
    info_keys = ("curvature_error_rms",)

    def __init__(self, profile: str | SineProfile = "random", weights: CurvatureWeights | None = None) -> None:
        if not (isinstance(profile, SineProfile) or profile in ("fig10", "fig11", "random")):
            raise ValueError(f"profile must be 'fig10', 'fig11', 'random' or a SineProfile, got {profile!r}")
        self.profile_arg = profile
        self.weights = weights or CurvatureWeights()
        self.profile = fig10_profile()

    def reset(self, rng: np.random.Generator, geometry: ArmGeometry) -> None:
        self.geometry = geometry
        n = geometry.n_segments
        if isinstance(self.profile_arg, SineProfile):
            self.profile = self.profile_arg
        elif self.profile_arg == "fig10":
            self.profile = fig10_profile(n)
        elif self.profile_arg == "fig11":
            self.profile = fig11_profile(n)
        else:
            self.profile = SineProfile(
                centre=rng.uniform(-15, 15, n),
                amplitude=rng.uniform(0, 8, n),
                period=rng.uniform(4, 12, n),
                phase=rng.uniform(0, 2 * np.pi, n),
            )

    def observation_bounds(self):
        n = self.geometry.n_segments
        high = np.concatenate([np.full(n, 60.0), np.full(n, 120.0), np.full(n, 60.0)])
        return -high, high

    def evaluate(self, state: ArmState, action_change: np.ndarray):
        w = self.weights
        ref = self.profile(state.time)
        err = ref - state.curvatures
        obs = np.concatenate((ref, err, self.profile.rate(state.time)))
        terms = {
            "curvature": -w.curvature * _mean(np.abs(err)) / 5.0,
            "action": -w.action * float(action_change.dot(action_change)),
        }
        info = {"curvature_error": err, "curvature_error_rms": _rms(err)}
        if state.has_truth:
            true_err = ref - state.true_curvatures
            info.update(true_curvature_error=true_err, true_curvature_error_rms=_rms(true_err))
        return obs, terms, info

    def reference_curvatures(self, time: float):
        return self.profile(time)

    def baseline_goal(self, task_observation: np.ndarray) -> Goal:
        return Goal(curvatures=task_observation[: self.geometry.n_segments])


# np.mean and np.sqrt(np.mean(...)) with the same arithmetic (np.mean is a sum divided by
# the count) minus np.mean's Python wrapper, which costs more than the sum of six numbers.
def _mean(values: np.ndarray) -> float:
    return float(np.add.reduce(values)) / values.shape[0]


def _rms(values: np.ndarray) -> float:
    return math.sqrt(_mean(values * values))
