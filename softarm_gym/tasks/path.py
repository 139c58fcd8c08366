"""Path tracking (paper Sec. V-C): follow a time-parameterized pose trajectory with the end effector."""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from softarm_gym import kinematics as kin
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

__all__ = ["PosePath", "l_path", "random_path", "PathWeights", "PathTask", "SPEEDS", "MAX_SPEED", "check_speed"]


@dataclass(frozen=True)
class PosePath:
    """Piecewise-linear pose trajectory: ``poses[i]`` (x, y, theta) reached at ``times[i]`` (s).

    Orientation is interpolated along the shorter way round; before the first
    and after the last knot the pose is held.
    """

    times: np.ndarray
    poses: np.ndarray
    _knots: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.times.ndim != 1 or self.poses.shape != (self.times.shape[0], 3) or np.any(np.diff(self.times) < 0):
            raise ValueError("PosePath needs increasing times (K,) and poses (K, 3)")
        # Python lists for the per-step lookup (bisect and float arithmetic beat numpy calls on 3 numbers).
        object.__setattr__(self, "_knots", (self.times.tolist(), self.poses.tolist()))

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def __call__(self, t: float) -> np.ndarray:
        return np.array(self._pose_at(t))

    def _pose_at(self, t: float) -> tuple[float, float, float]:
        """The pose at time ``t`` as Python floats (the per-step form of calling the path)."""
        times, poses = self._knots
        t = min(max(float(t), times[0]), times[-1])
        i = min(max(bisect.bisect_right(times, t) - 1, 0), len(times) - 2)
        t0, t1 = times[i], times[i + 1]
        f = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
        a, b = poses[i], poses[i + 1]
        theta = a[2] + f * kin._wrap_scalar(b[2] - a[2])
        return a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), kin._wrap_scalar(theta)


def l_path(speed: float = 1.0) -> PosePath:
    """The paper's L-shaped path (Fig. 13-14) in our frame (SPEC 5.1).

    From rest, reach A = (-0.12, 0.08) m with orientation pi and hold (5 s);
    along the vertical leg to C = (-0.12, 0.13) m (10 s, orientation pi); along
    the horizontal leg to B = (-0.08, 0.13) m, turning to pi/2 (10 s); hold (5 s).
    ``speed``: the legs take ``10 / speed`` s each; the holds keep their 5 s.
    """
    A, C, B = (-0.12, 0.08, np.pi), (-0.12, 0.13, np.pi), (-0.08, 0.13, np.pi / 2)
    if speed == 1.0:  # the paper's knots, as they always were
        return PosePath(np.array([0.0, 5.0, 15.0, 25.0, 30.0]), np.array([A, A, C, B, B]))
    leg = 10.0 / speed
    return PosePath(np.array([0.0, 5.0, 5.0 + leg, 5.0 + 2 * leg, 10.0 + 2 * leg]), np.array([A, A, C, B, B]))


def random_path(
    rng: np.random.Generator,
    geometry: ArmGeometry,
    legs: int = 3,
    hold: float = 5.0,
    leg_time: float = 7.0,
    sample_range: float = 25.0,
    knots_per_leg: int = 8,
) -> PosePath:
    """A random reachable path: the tip poses of a curvature vector moving linearly between
    random curvature waypoints (drawn in +-sample_range), so every point on it is reachable."""
    waypoints = rng.uniform(-sample_range, sample_range, (legs + 1, geometry.n_segments))
    tip = kin.end_effector(geometry.n_segments, geometry.segment_length)
    ks, times = [waypoints[0]], [0.0]
    for i in range(legs):
        for j in range(1, knots_per_leg + 1):
            f = j / knots_per_leg
            ks.append((1 - f) * waypoints[i] + f * waypoints[i + 1])
            times.append(hold + i * leg_time + f * leg_time)
    ks.insert(1, waypoints[0])
    times.insert(1, hold)
    poses = kin.point_poses(np.array(ks), geometry.segment_length, tip, geometry.base_angle)[:, 0, :]
    poses[:, 2] = kin.wrap_angle(poses[:, 2])
    times.append(times[-1] + hold)
    poses = np.vstack([poses, poses[-1]])
    return PosePath(np.array(times), poses)


PathWeights = PoseWeights
"""The path task's weights (the same terms as a reach's)."""


def check_speed(speed: object) -> float:
    """``speed`` as a path's speed-up: a real number in ``(0, MAX_SPEED]`` (bools are not numbers)."""
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not 0.0 < speed <= MAX_SPEED:
        raise ValueError(f"speed must be a number in (0, {MAX_SPEED:g}] (times the paper's leg speed), got {speed!r}")
    return float(speed)


MAX_SPEED = 16.0
"""The fastest path speed-up taken: at 16x a random path's 7 s leg takes 0.44 s, under 9 control periods."""

SPEEDS = (1.0, 2.0, 4.0, 8.0)
"""The speeds at which tracking is reported (times the paper's leg speed)."""


class PathTask(Task):
    """Follow ``path`` ("L": the paper's L path; "random": a new random reachable
    path each episode; or a :class:`PosePath`). The observation holds the
    current target and a preview of the targets ``preview`` seconds ahead.
    ``speed``: "L" and "random" paths run their legs this many times faster than the paper's leg times (the
    holds keep their 5 s, the path's shape and, for "random", its draws are the same at every speed).

    ``difficulty="easy" | "medium" | "hard"`` (v1, :mod:`softarm_gym.tasks.tiers`): the
    tier's balanced rotation weight, a ``success`` term while on track and
    ``info["is_success"]``; ``None`` (v0): no success term.
    """

    weights: PathWeights
    default_control_mode = "curvature"
    max_episode_steps = 600
    info_keys: tuple[str, ...] = ("pos_error_m", "rot_error_rad")
    error_features = slice(4, 7)  # (dx, dy, dtheta) to the path's pose now

    def __init__(
        self,
        path: str | PosePath = "random",
        preview: tuple[float, ...] = (0.5, 1.0),
        weights: PathWeights | None = None,
        difficulty: str | None = None,
        speed: float = 1.0,
    ) -> None:
        if not (isinstance(path, PosePath) or path in ("L", "random")):
            raise ValueError(f"path must be 'L', 'random' or a PosePath, got {path!r}")
        self.speed = check_speed(speed)
        if isinstance(path, PosePath) and self.speed != 1.0:
            raise ValueError("speed applies to the 'L' and 'random' paths; a PosePath carries its own times")
        self.path_arg = path
        try:
            self.preview = tuple(float(p) for p in preview)
        except (TypeError, ValueError) as err:
            raise ValueError(f"preview must be a sequence of look-ahead times (s), got {preview!r}") from err
        if not all(math.isfinite(p) and p >= 0 for p in self.preview):
            raise ValueError(f"preview times must be finite and >= 0 s, got {preview!r}")
        self.tier: Tier | None = None if difficulty is None else tier(difficulty)
        if self.tier is not None:
            self.info_keys = (*self.info_keys, "is_success")
        self.weights = weights or (PathWeights() if self.tier is None else PathWeights(rot=self.tier.rotation_weight()))
        self.path: PosePath = l_path(self.speed)

    def reset(self, rng: np.random.Generator, geometry: ArmGeometry) -> None:
        self.geometry = geometry
        self.point = kin.end_effector(geometry.n_segments, geometry.segment_length)[0]
        self._segment = int(self.point[0])
        if isinstance(self.path_arg, PosePath):
            self.path = self.path_arg
        elif self.path_arg == "L":
            self.path = l_path(self.speed)
        else:
            self.path = random_path(rng, geometry, leg_time=7.0 / self.speed)

    def observation_bounds(self):
        low = np.concatenate(
            [[-0.25, -0.25, -1, -1, -0.5, -0.5, -np.pi], np.tile([-0.25, -0.25, -1, -1], len(self.preview))]
        )
        return low, -low

    def evaluate(self, state: ArmState, action_change: np.ndarray):
        w = self.weights
        target = self.path._pose_at(state.time)
        segment = self._segment  # the end effector: its marker and tangent, measured directly
        dx, dy, dtheta = _pose_delta(target, state.segment_end_pose(self.geometry, segment))
        pos, rot = math.hypot(dx, dy), abs(dtheta)
        features = [*_pose_feature_floats(target), dx, dy, dtheta]
        for dt in self.preview:
            features += _pose_feature_floats(self.path._pose_at(state.time + dt))
        obs = np.array(features)
        terms = {
            "pos": -w.pos * pos / POSITION_SCALE,
            "rot": -w.rot * rot / ROTATION_SCALE,
            "action": -w.action * float(action_change @ action_change),
            **precision_term(w, pos),
        }
        info = {"pos_error_m": pos, "rot_error_rad": rot, "target": np.array(target)}
        if self.tier is not None:
            on_track = self.tier.success(pos, rot)
            terms["success"] = w.success * float(on_track)
            info["is_success"] = on_track
        if state.has_truth:
            tdx, tdy, tdtheta = _pose_delta(target, state.segment_end_pose(self.geometry, segment, truth=True))
            info.update(true_pos_error_m=math.hypot(tdx, tdy), true_rot_error_rad=abs(tdtheta))
        return obs, terms, info

    def target_poses(self, time: float):
        return self.path(time)[None]

    def render_path(self) -> np.ndarray:
        return np.array([self.path(s)[:2] for s in np.linspace(0.0, self.path.duration, 60)])

    def baseline_goal(self, task_observation: np.ndarray) -> Goal:
        x, y, c, s = task_observation[:4]
        return Goal(pose=np.array([x, y, np.arctan2(s, c)]), point=self.point)
