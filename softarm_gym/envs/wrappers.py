"""Wrappers for learning on top of the softarm envs."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.control.residual import Residual

__all__ = ["ResidualWrapper"]


class ResidualWrapper(gym.Wrapper):
    """Residual policy learning: the agent corrects the classical baseline's action.

    The env runs with the baseline's command ``a_c`` (from
    :class:`~softarm_gym.control.classical.ClassicalPolicy` on the same observation) plus
    the agent's correction: ``a = clip(a_c + scale * a_agent, -1, 1)``
    (:class:`~softarm_gym.control.residual.Residual`). With
    ``scale = 0.1`` in curvature mode a correction is at most 3.5 1/m per
    segment. The observation is the env's with ``a_c`` appended, so the agent
    sees what it corrects. A zero correction reproduces the baseline exactly.

    Results of residual policies are labelled as such in the comparison:
    they are not from-scratch learning. ``calibration`` goes to the baseline
    (:class:`~softarm_gym.control.classical.ClassicalPolicy`: None calibrates the env itself). The baseline
    runs the env's own stack (``stack="env"``, as in training): make the env with ``segment_control="tuned"``
    to correct the tuned classical stack.
    """

    def __init__(self, env: gym.Env, scale: float = 0.1, calibration: Any = None) -> None:
        super().__init__(env)
        n = env.action_space.shape[0]  # type: ignore[index]
        self.residual = Residual(ClassicalPolicy(env, calibration, stack="env"), scale, n)
        self.scale = self.residual.scale
        self.base_policy = self.residual.base_policy
        self.observation_space = self.residual.observation_space(env.observation_space)  # type: ignore[arg-type]

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(**kwargs)
        self.residual.reset()
        return self.residual.augment(np.asarray(obs)[None], [True])[0], info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        command = self.residual.compose(a[None])[0]
        obs, reward, terminated, truncated, info = self.env.step(command)
        return self.residual.augment(np.asarray(obs)[None], [False])[0], float(reward), terminated, truncated, info
