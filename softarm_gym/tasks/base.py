"""What every task sees and provides. Tasks never touch the backend: they read an
:class:`ArmState` (what the rig can measure, after the integrity check and the
curvature estimate) and return observations and reward terms."""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from softarm_gym import kinematics as kin

__all__ = ["ArmGeometry", "ArmState", "Goal", "PoseWeights", "Task", "apply_weights", "pose_error"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ArmGeometry:
    """The arm's kinematic parameters as the tasks need them."""

    n_segments: int
    segment_length: float
    base_angle: float
    curvature_limit: float
    """Largest curvature magnitude a policy may command, 1/m."""

    def point_pose(self, curvatures: Array, point: Array) -> Array:
        """Pose (x, y, theta) of one ``(segment, s)`` point for the given curvatures."""
        return kin.point_poses(curvatures, self.segment_length, point[None], self.base_angle)[0]


class ArmState(NamedTuple):
    """The measured state of the arm at the end of a control period (immutable; a
    named tuple rather than a frozen dataclass because one is made every step)."""

    time: float
    """Time since reset, s."""
    markers: Array
    """Marker positions after the integrity check, m, (n+1, 2)."""
    curvatures: Array
    """Estimated segment curvatures, 1/m, (n,)."""
    piston_positions: Array
    """Piston feedback, m, (2n,)."""
    true_curvatures: Array | None = None
    """Ground truth (simulation only), 1/m."""
    true_markers: Array | None = None
    """Ground truth (simulation only), m."""

    def point_pose(self, geometry: ArmGeometry, point: Array, truth: bool = False) -> Array:
        """Pose of a ``(segment, s)`` point: orientation from the curvatures; at a
        segment end the position is the marker's itself (a direct measurement)
        and the tangent is ``theta0 + L sum_(j <= segment) k_j``, so no FK is needed."""
        segment, s = int(point[0]), float(point[1])
        if abs(s - geometry.segment_length) < 1e-12:
            return np.array(self.segment_end_pose(geometry, segment, truth))
        return geometry.point_pose(self._curvatures(truth), np.asarray(point, dtype=float))

    def segment_end_pose(self, geometry: ArmGeometry, segment: int, truth: bool = False) -> tuple[float, float, float]:
        """``(x, y, theta)`` at the end of ``segment``: its end marker and the tangent
        ``theta0 + L sum_(j <= segment) k_j`` (the per-step path of :meth:`point_pose`)."""
        k = self._curvatures(truth)
        markers = self.true_markers if truth else self.markers
        if markers is None:
            raise ValueError("no ground truth in this state (a rig measurement)")
        x, y = markers[segment + 1].tolist()
        return x, y, geometry.base_angle + geometry.segment_length * sum(k[: segment + 1].tolist())

    def _curvatures(self, truth: bool) -> Array:
        k = self.true_curvatures if truth else self.curvatures
        if k is None:
            raise ValueError("no ground truth in this state (a rig measurement)")
        return k

    @property
    def has_truth(self) -> bool:
        return self.true_curvatures is not None


def pose_error(target: Array | Sequence[float], pose: Array | Sequence[float]) -> tuple[Array, float, float]:
    """``(error vector (dx, dy, dtheta wrapped), position error m, |rotation error| rad)``
    of two ``(x, y, theta)`` poses (arrays or sequences of floats)."""
    dx, dy, dtheta = _pose_delta(target, pose)
    return np.array([dx, dy, dtheta]), math.hypot(dx, dy), abs(dtheta)


def _pose_delta(target: Array | Sequence[float], pose: Array | Sequence[float]) -> tuple[float, float, float]:
    """``target - pose`` as floats ``(dx, dy, dtheta)``, dtheta wrapped to (-pi, pi] (the per-step form)."""
    (tx, ty, tt), (px, py, pt) = _floats(target), _floats(pose)
    return tx - px, ty - py, kin._wrap_scalar(tt - pt)


def _floats(values: Array | Sequence[float]) -> Sequence[float]:
    # Python floats: scalar arithmetic on numpy scalars costs several times more.
    return values.tolist() if isinstance(values, np.ndarray) else values


def _pose_feature_floats(pose: Array | Sequence[float]) -> tuple[float, float, float, float]:
    """A pose as Python floats (x, y, cos theta, sin theta): continuous in theta."""
    x, y, theta = _floats(pose)
    return float(x), float(y), math.cos(theta), math.sin(theta)


PRECISION_SCALE = 0.001
"""m: the position error at which the precision term is -log 2."""


def precision_term(weights: PoseWeights, position_error: float) -> dict[str, float]:
    """The precision reward term, ``{}`` at weight 0 (the reward's sum is then the same, bit for bit)."""
    if not weights.precision:
        return {}
    return {"precision": -weights.precision * math.log1p(position_error / PRECISION_SCALE)}


def apply_weights(weights: Any, overrides: dict[str, float]) -> Any:
    """Replace fields of a weights dataclass from ``{"pos": 2.0, ...}``, with a clear error for unknown terms."""
    names = {f.name for f in dataclasses.fields(weights)}
    unknown = set(overrides) - names
    if unknown:
        raise TypeError(
            f"unknown reward term(s) {sorted(unknown)} for {type(weights).__name__}; "
            f"known: {sorted(names)} (pass them as reward_<term>_weight)"
        )
    return dataclasses.replace(weights, **overrides)


class Goal(NamedTuple):
    """What the classical baseline steers to, read from the task's part of one observation:
    reference curvatures (the outer PI alone), or a target pose for the IK."""

    curvatures: Array | None = None
    """Reference curvatures, 1/m, (n,)."""
    pose: Array | None = None
    """Target pose ``(x, y, theta)`` of ``point``, m and rad."""
    point: Array | None = None
    """The controlled point ``(segment, s)`` (s in m along the segment)."""


@dataclass(frozen=True)
class PoseWeights:
    """Weights of the pose reward terms of reach and path tracking (env kwargs ``reward_<term>_weight``)."""

    pos: float = 1.0
    """Times -(position error / 1 cm)."""
    rot: float = 0.5
    """Times -(|rotation error| / 10 deg) (v0; a tier sets its balanced weight, :mod:`~softarm_gym.tasks.tiers`)."""
    action: float = 0.05
    """Times -|a_t - a_(t-1)|^2 (smooth commands; a in [-1, 1])."""
    success: float = 1.0
    """Times 1 while within the success tolerances (reach), or while on track within them (tiered paths only:
    a v0 path has no such term)."""
    precision: float = 0.0
    """Times -log(1 + position error / 1 mm): a term that still pays near the target, where the linear one is
    flat (0 by default: no such term)."""


class Task(abc.ABC):
    """A task: targets, observation part, reward terms and success; everything task-specific.

    A new task is a subclass of this in one file plus one
    :func:`softarm_gym.register_task` call; the env, the vector env, the classical
    baseline, training and rendering read what they need from the attributes and
    methods below. Its constructor's keyword arguments become ``gym.make`` kwargs.
    """

    default_control_mode: str
    """The control mode of the registered env: ``"curvature"``, ``"piston"`` or ``"voltage"``."""
    max_episode_steps: int
    """Episode length of the registered env, control periods."""
    weights: Any
    """A frozen dataclass of reward weights (env kwargs ``reward_<term>_weight``)."""
    info_keys: tuple[str, ...] = ()
    """Scalar info entries that summarize an episode (logged per episode by training)."""
    reset_options: tuple[str, ...] = ()
    """The ``env.reset(options=...)`` keys the task takes; they reach :meth:`reset` as keyword arguments."""
    error_features: slice | None = None
    """Where the task's observation holds the error a controller drives to zero (the env's ``error_integral``
    integrates it); None: the task has none."""

    def configure(self, geometry: ArmGeometry) -> None:
        """Bind the task to an arm (called once by the env, before the spaces are built)."""
        self.geometry = geometry

    @abc.abstractmethod
    def reset(self, rng: np.random.Generator, geometry: ArmGeometry) -> None:
        """Sample this episode's targets (a task with :attr:`reset_options` also takes them as keywords)."""

    def check_reset_options(self, **options: Any) -> None:
        """Raise ``ValueError`` for a bad reset option (the env calls this before anything moves)."""

    @abc.abstractmethod
    def observation_bounds(self) -> tuple[Array, Array]:
        """Low and high bounds of the task observation."""

    @abc.abstractmethod
    def evaluate(self, state: ArmState, action_change: Array) -> tuple[Array, dict[str, float], dict]:
        """One pass over the measured state: the task's part of the observation,
        the weighted reward terms (their sum is the reward) and task info."""

    def target_poses(self, time: float) -> Array | None:
        """Target pose(s) to draw at ``time`` ((P, 3)), or None."""
        return None

    def render_path(self) -> Array | None:
        """A polyline ``(P, 2)`` (m) to draw under the arm (a path task's path), or None."""
        return None

    def baseline_goal(self, task_observation: Array) -> Goal:
        """The classical baseline's goal from the task's part of one observation (what the
        policy sees, so the baseline works on any backend). Tasks without one raise."""
        raise NotImplementedError(f"{type(self).__name__} gives the classical baseline no goal")

    def reference_curvatures(self, time: float) -> Array | None:
        """Reference curvatures at ``time`` (curvature task), or None."""
        return None
