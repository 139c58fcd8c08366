"""Wrappers for learning on top of the softarm envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from softarm_gym.control.classical import ClassicalPolicy

__all__ = ["ResidualWrapper"]


class ResidualWrapper(gym.Wrapper):
    """Residual policy learning: the agent corrects the classical baseline's action.

    The env runs with the baseline's command ``a_c`` (from
    :class:`~softarm_gym.control.classical.ClassicalPolicy` on the same observation) plus
    the agent's correction: ``a = clip(a_c + scale * a_agent, -1, 1)``. With
    ``scale = 0.1`` in curvature mode a correction is at most 3.5 1/m per
    segment. The observation is the env's with ``a_c`` appended, so the agent
    sees what it corrects. A zero correction reproduces the baseline exactly.

    Results of residual policies are labelled as such in the comparison:
    they are not from-scratch learning. ``calibration`` goes to the baseline
    (:class:`~softarm_gym.control.classical.ClassicalPolicy`: None calibrates the env itself).
    """

    def __init__(self, env: gym.Env, scale: float = 0.1, calibration=None) -> None:
        super().__init__(env)
        if not 0 < scale <= 2:
            raise ValueError(f"residual scale must be in (0, 2], got {scale}")
        self.scale = float(scale)
        self.base_policy = ClassicalPolicy(env, calibration)
        inner = env.observation_space
        n = env.action_space.shape[0]
        self.observation_space = spaces.Box(
            np.concatenate([inner.low, -np.ones(n, np.float32)]),
            np.concatenate([inner.high, np.ones(n, np.float32)]), dtype=np.float32)
        self._base_action = np.zeros(n, np.float32)

    def _augment(self, obs: np.ndarray, start: bool) -> np.ndarray:
        self._base_action, _ = self.base_policy.predict(obs, episode_start=np.array([start]))
        return np.concatenate([obs, self._base_action]).astype(np.float32)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.base_policy.reset()
        return self._augment(obs, True), info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or inf: {a}")
        command = np.clip(self._base_action + self.scale * np.clip(a, -1, 1), -1, 1).astype(np.float32)
        obs, reward, terminated, truncated, info = self.env.step(command)
        return self._augment(obs, False), reward, terminated, truncated, info
