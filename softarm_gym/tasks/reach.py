"""Point reach (paper Sec. V-B): move a point of the arm (default the end effector) to a target pose."""

from __future__ import annotations

import math

import numpy as np

from softarm_gym.params import MAX_CURVATURE
from softarm_gym.tasks.base import (
    ArmGeometry,
    ArmState,
    Goal,
    PoseWeights,
    Task,
    _pose_delta,
    _pose_feature_floats,
    precision_term,
)
from softarm_gym.tasks.tiers import POSITION_SCALE, ROTATION_SCALE, Tier, tier

__all__ = ["ReachWeights", "ReachTask", "POSITION_SCALE", "ROTATION_SCALE"]


ReachWeights = PoseWeights
"""The reach task's weights (the same terms as a path's)."""


class ReachTask(Task):
    """Targets are the poses of ``point`` for curvatures drawn uniformly in
    ``+-sample_range`` (1/m), so every target is reachable; ``target`` fixes one.

    Success: position error below ``success_position`` and rotation error below
    ``success_rotation``, both measured. ``difficulty=None`` (v0): 5 mm and 3 deg,
    rotation weight 0.5. ``difficulty="easy" | "medium" | "hard"`` (v1): the tier's
    tolerances and balanced rotation weight (:mod:`softarm_gym.tasks.tiers`; easy
    scores position only); the tolerances then come from the tier alone.
    """

    weights: ReachWeights
    default_control_mode = "curvature"
    max_episode_steps = 120
    info_keys = ("is_success", "pos_error_m", "rot_error_rad")
    reset_options = ("target",)
    error_features = slice(4, 7)  # (dx, dy, dtheta) to the target

    def __init__(
        self,
        point: tuple[int, float] | None = None,
        sample_range: float = 25.0,
        target: tuple[float, float, float] | None = None,
        weights: ReachWeights | None = None,
        success_position: float | None = None,
        success_rotation: float | None = None,
        difficulty: str | None = None,
    ) -> None:
        self.point_arg = point
        if not (
            isinstance(sample_range, (int, float))
            and not isinstance(sample_range, bool)
            and math.isfinite(sample_range)
            and 0 < sample_range <= MAX_CURVATURE
        ):
            raise ValueError(f"sample_range must be a curvature in (0, {MAX_CURVATURE}] 1/m, got {sample_range!r}")
        self.sample_range = sample_range
        self.fixed_target = None if target is None else np.asarray(target, dtype=float)
        if self.fixed_target is not None and (
            self.fixed_target.shape != (3,) or not np.all(np.isfinite(self.fixed_target))
        ):
            raise ValueError(f"target must be a finite (x, y, theta) pose, got {target!r}")
        self.tier: Tier | None = None if difficulty is None else tier(difficulty)
        if self.tier is not None and (success_position is not None or success_rotation is not None):
            raise ValueError("difficulty sets the success tolerances; do not pass success_position/success_rotation")
        self.weights = weights or (
            ReachWeights() if self.tier is None else ReachWeights(rot=self.tier.rotation_weight())
        )
        if self.tier is not None:
            success_position = self.tier.position
            success_rotation = math.inf if self.tier.rotation is None else self.tier.rotation
        self.success_position = 0.005 if success_position is None else float(success_position)
        self.success_rotation = math.radians(3.0) if success_rotation is None else float(success_rotation)
        self.point = np.zeros(2)
        self.target = np.zeros(3)
        self.target_curvatures: np.ndarray | None = None

    def configure(self, geometry: ArmGeometry) -> None:
        """Check the point and the fixed target against the arm: clear errors at make time."""
        super().configure(geometry)
        n, L = geometry.n_segments, geometry.segment_length
        if self.point_arg is not None:
            point = np.asarray(self.point_arg, dtype=float)
            if (
                point.shape != (2,)
                or not (float(point[0]).is_integer() and 0 <= point[0] < n)
                or not (0.0 <= point[1] <= L)
            ):
                raise ValueError(f"point must be (segment in 0..{n - 1}, s in [0, {L}] m), got {self.point_arg!r}")
        if self.fixed_target is not None:
            self._check_reachable(self.fixed_target)

    def check_reset_options(self, target=None, **options) -> None:
        if target is not None:
            self._target_option(target)

    def _target_option(self, target) -> np.ndarray:
        pose = np.asarray(target, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"reset option target must be a finite (x, y, theta) pose, got {target!r}")
        self._check_reachable(pose)
        return pose.copy()

    def _check_reachable(self, target: np.ndarray) -> None:
        n, L = self.geometry.n_segments, self.geometry.segment_length
        segment, s = self.point_arg if self.point_arg is not None else (n - 1, L)
        reach = segment * L + s  # the arc length from the base: nothing farther is reachable
        distance = float(np.hypot(*target[:2]))
        if distance > reach + 1e-9:
            raise ValueError(
                f"target {tuple(target.tolist())} is unreachable: {distance:.3f} m from "
                f"the base, the point is {reach:.3f} m along the arm"
            )

    def reset(self, rng: np.random.Generator, geometry: ArmGeometry, target=None) -> None:
        """This episode's target: ``target`` (the reset option), else the fixed one, else a random one."""
        self.geometry = geometry
        n, L = geometry.n_segments, geometry.segment_length
        self.point = np.array(self.point_arg if self.point_arg is not None else (n - 1, L), dtype=float)
        if target is not None:
            self.target = self._target_option(target)
            self.target_curvatures = None
        elif self.fixed_target is not None:
            self.target = self.fixed_target.copy()
            self.target_curvatures = None
        else:
            self.target_curvatures = rng.uniform(-self.sample_range, self.sample_range, n)
            self.target = geometry.point_pose(self.target_curvatures, self.point)
            self.target[2] = float(np.arctan2(np.sin(self.target[2]), np.cos(self.target[2])))
        self._feature_floats = _pose_feature_floats(self.target)
        self._target_floats = tuple(self.target.tolist())
        segment, s = int(self.point[0]), float(self.point[1])
        # The default point (and any segment end) is measured directly: its marker and tangent.
        self._segment_end = segment if abs(s - L) < 1e-12 else None

    def observation_bounds(self):
        low = np.array([-0.25, -0.25, -1, -1, -0.5, -0.5, -np.pi])
        return low, -low

    def evaluate(self, state: ArmState, action_change: np.ndarray):
        w = self.weights
        dx, dy, dtheta = _pose_delta(self._target_floats, self._pose(state))
        pos, rot = math.hypot(dx, dy), abs(dtheta)
        obs = np.array((*self._feature_floats, dx, dy, dtheta))
        success = pos < self.success_position and rot < self.success_rotation
        terms = {
            "pos": -w.pos * pos / POSITION_SCALE,
            "rot": -w.rot * rot / ROTATION_SCALE,
            "action": -w.action * float(action_change.dot(action_change)),
            "success": w.success * float(success),
            **precision_term(w, pos),
        }
        info = {"pos_error_m": pos, "rot_error_rad": rot, "is_success": bool(success), "target": self.target.copy()}
        if state.has_truth:
            tdx, tdy, tdtheta = _pose_delta(self._target_floats, self._pose(state, truth=True))
            info.update(true_pos_error_m=math.hypot(tdx, tdy), true_rot_error_rad=abs(tdtheta))
        return obs, terms, info

    def _pose(self, state: ArmState, truth: bool = False):
        if self._segment_end is not None:
            return state.segment_end_pose(self.geometry, self._segment_end, truth)
        return state.point_pose(self.geometry, self.point, truth)

    def target_poses(self, time: float):
        return self.target[None]

    def baseline_goal(self, task_observation: np.ndarray) -> Goal:
        x, y, c, s = task_observation[:4]
        return Goal(pose=np.array([x, y, np.arctan2(s, c)]), point=self.point)
