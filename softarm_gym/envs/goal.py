"""The goal-conditioned reach env (``SoftArm-ReachGoal-<Tier>-v1``): Gymnasium-Robotics' GoalEnv contract.

The observation is a ``Dict`` of

* ``observation``: everything the reach env observes that does not depend on the goal
  (markers, curvature estimate, piston feedback, last action; see :class:`~softarm_gym.envs.core.SoftArmEnv`);
* ``achieved_goal``: the measured pose of the controlled point as ``(x, y, cos theta, sin theta)``;
* ``desired_goal``: the target pose in the same form;

and ``compute_reward(achieved_goal, desired_goal, info)`` recomputes the reward of any
(relabelled) goal, over one transition or a batch, so SB3's ``HerReplayBuffer`` and
Gymnasium-Robotics-style code work unchanged. The step reward *is* ``compute_reward``
of the step: the tier's ``pos``, ``rot`` and ``success`` terms of the goal, plus the
action-smoothness term, which does not depend on the goal and is read back from
``info["action_reward"]``. ``info["is_success"]`` is the tier's success of the goal.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from softarm_gym.envs.core import ReachEnv
from softarm_gym.tasks.reach import ReachTask
from softarm_gym.tasks.tiers import POSITION_SCALE, ROTATION_SCALE

__all__ = ["GoalReachEnv", "GoalAccess"]

_GOAL_PARTS = ("markers", "curvatures", "pistons", "last_action")


class GoalReachEnv(ReachEnv):
    """``SoftArm-ReachGoal-{Easy,Medium,Hard}-v1``: the tiered reach env with a goal-conditioned Dict observation.

    Takes the :class:`~softarm_gym.envs.core.ReachEnv` arguments (``difficulty`` is
    required: the tier defines the reward). Episode end, actions, timing and faults
    are the reach env's. A fault step's reward stays ``-divergence_penalty``.

    ## Version history
    * v1: initial release (with the reach tiers).
    """

    task: ReachTask

    def __init__(self, difficulty: str = "medium", privileged_obs: bool = False, **kwargs: Any) -> None:
        if privileged_obs:
            raise ValueError("the goal-conditioned env has no privileged observation")
        super().__init__(difficulty=difficulty, **kwargs)
        flat = self.observation_space
        assert isinstance(flat, spaces.Box)
        index = np.concatenate([np.arange(self.obs_layout[k].start, self.obs_layout[k].stop) for k in _GOAL_PARTS])
        self._keep = index
        self._task_slice = self.obs_layout["task"]
        goal_low = np.array([-0.25, -0.25, -1, -1], np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(flat.low[index], flat.high[index], dtype=np.float32),
                "achieved_goal": spaces.Box(goal_low, -goal_low, dtype=np.float32),
                "desired_goal": spaces.Box(goal_low, -goal_low, dtype=np.float32),
            }
        )

    # ------------------------------------------------------------- goals
    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray | float:
        """The reward of reaching ``achieved_goal`` when ``desired_goal`` was asked, ``(..., 4)`` each;
        ``info`` a dict or a sequence of dicts (the action term, ``info["action_reward"]``, if there)."""
        pos, rot = _pose_errors(np.asarray(achieved_goal, np.float64), np.asarray(desired_goal, np.float64))
        w, task = self.task.weights, self.task
        success = (pos < task.success_position) & (rot < task.success_rotation)
        reward = -w.pos * pos / POSITION_SCALE - w.rot * rot / ROTATION_SCALE + w.success * success
        reward = reward + _action_rewards(info, np.shape(reward))
        return float(reward) if np.ndim(reward) == 0 else reward

    def _goal_observation(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        task = flat[self._task_slice].astype(np.float64)
        x, y, c, s, dx, dy, dtheta = task
        theta = np.arctan2(s, c) - dtheta  # the measured pose = target - error
        achieved = np.array([x - dx, y - dy, np.cos(theta), np.sin(theta)], np.float32)
        return {
            "observation": flat[self._keep],
            "achieved_goal": _clip_goal(achieved),
            "desired_goal": flat[self._task_slice][:4].copy(),
        }

    # ------------------------------------------------------------ episodes
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        flat, info = super().reset(seed=seed, options=options)
        obs = self._goal_observation(flat)
        info["is_success"] = self._success(obs)
        return obs, info

    def step(self, action):
        flat, reward, terminated, truncated, info = super().step(action)
        obs = self._goal_observation(flat)
        if "fault" in info:
            return obs, reward, terminated, truncated, info
        info["action_reward"] = info["reward_terms"]["action"]
        reward = self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        info["is_success"] = self._success(obs)
        return obs, float(reward), terminated, truncated, info

    def _success(self, obs: dict[str, np.ndarray]) -> bool:
        """The tier's success of the observed goals (what ``compute_reward``'s success term counts)."""
        pos, rot = _pose_errors(obs["achieved_goal"].astype(np.float64), obs["desired_goal"].astype(np.float64))
        return bool(pos < self.task.success_position and rot < self.task.success_rotation)


def _clip_goal(goal: np.ndarray) -> np.ndarray:
    return np.clip(goal, [-0.25, -0.25, -1, -1], [0.25, 0.25, 1, 1]).astype(np.float32)


def _pose_errors(achieved: np.ndarray, desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error (m) and |rotation error| (rad) of ``(x, y, cos, sin)`` goals, batched on the last axis."""
    if achieved.shape[-1:] != (4,) or desired.shape[-1:] != (4,):
        raise ValueError(f"goals are (x, y, cos theta, sin theta), got shapes {achieved.shape} and {desired.shape}")
    pos = np.hypot(achieved[..., 0] - desired[..., 0], achieved[..., 1] - desired[..., 1])
    ca, sa, cd, sd = achieved[..., 2], achieved[..., 3], desired[..., 2], desired[..., 3]
    rot = np.abs(np.arctan2(sd * ca - cd * sa, cd * ca + sd * sa))
    return pos, rot


def _action_rewards(info: Any, shape: tuple[int, ...]) -> np.ndarray | float:
    """The action-smoothness term(s) from ``info`` (a dict, a sequence of dicts, or None: 0)."""
    if info is None:
        return 0.0
    if isinstance(info, dict):
        return float(info.get("action_reward", 0.0))
    values = np.array([float(i.get("action_reward", 0.0)) for i in np.asarray(info, dtype=object).reshape(-1)])
    return values.reshape(shape) if values.size == int(np.prod(shape)) else values


class GoalAccess(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The outermost wrapper of the ``SoftArm-ReachGoal-*`` ids: ``compute_reward`` on the env ``gym.make``
    returns. Gymnasium 1.x wrappers forward no attributes, and SB3's ``check_env`` calls ``env.compute_reward``
    on what it is given, so without it the TimeLimit-wrapped env failed the check."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> np.ndarray | float:
        """:meth:`GoalReachEnv.compute_reward` of the wrapped env."""
        return self.env.unwrapped.compute_reward(achieved_goal, desired_goal, info)  # type: ignore[attr-defined]
