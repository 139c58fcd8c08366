"""Residual policies: a learned correction on top of the classical baseline, in one place.

The rule, for every arm: the agent sees the env's observation with the baseline's action
``a_c`` (for that same observation) appended, and the env runs
``a = clip(a_c + g * scale * clip(a_agent, -1, 1), -1, 1)``, computed in float64 and handed
over as float32. A zero correction reproduces the baseline exactly. ``g`` is 1, or with a
``gate`` (m) ``min(1, e / gate)`` for the position error ``e`` the observation holds (the task's
``error_features``): the correction fades at the target, so it cannot hold the arm off it.
With a ``hold`` rate ``h`` the correction also has an integrator: each step adds ``g * h * clip(a_agent, -1, 1)``
to a held correction ``c`` (kept within ``+-scale``, zero at each episode start), and the env runs
``a = clip(a_c + g * scale * clip(a_agent, -1, 1) + c, -1, 1)``; the agent sees ``c / scale`` after ``a_c``.
A zero output then keeps what the correction has learned to hold, where a gated offset alone fades as the
error does (a proportional correction on a static error cannot remove it).
The rule is given as its scale, or as ``{"scale": s, "gate": g, "hold": h}`` (a run's ``config.json``; gate and
hold optional). The single-env wrapper (:class:`~softarm_gym.envs.wrappers.ResidualWrapper`), the SB3 vector
wrapper (:class:`~softarm_gym.training.sb3.VecResidual`) and the evaluation of a trained model
(:class:`~softarm_gym.policies.learned.LearnedPolicy`) all use :class:`Residual`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from softarm_gym.control.classical import ClassicalPolicy

__all__ = ["Residual"]


class Residual:
    """The residual rule over a batch of ``B`` arms that share one baseline (one memory per row)."""

    def __init__(self, base_policy: ClassicalPolicy, scale: float | Mapping[str, Any], action_size: int) -> None:
        gate = hold = None
        if isinstance(scale, Mapping):
            unknown = set(scale) - {"scale", "gate", "hold"}
            if unknown or "scale" not in scale:
                raise ValueError(f"a residual rule is {{'scale': s, 'gate': g, 'hold': h}}, got {dict(scale)!r}")
            rule = dict(scale)
            scale, gate, hold = rule["scale"], rule.get("gate"), rule.get("hold")
        if isinstance(scale, bool) or not (isinstance(scale, (int, float)) and 0 < scale <= 2):
            raise ValueError(f"residual scale must be in (0, 2], got {scale}")
        if gate is not None and (isinstance(gate, bool) or not (isinstance(gate, (int, float)) and 0 < gate <= 1)):
            raise ValueError(f"residual gate must be a position error in (0, 1] m, got {gate!r}")
        if hold is not None and (isinstance(hold, bool) or not (isinstance(hold, (int, float)) and 0 < hold <= scale)):
            raise ValueError(f"residual hold must be a rate per step in (0, scale], got {hold!r}")
        self.base_policy = base_policy
        self.scale = float(scale)
        self.gate = None if gate is None else float(gate)
        self.hold = None if hold is None else float(hold)
        self.action_size = int(action_size)
        if self.gate is not None and base_policy.task.error_features is None:
            raise ValueError(
                f"a gated residual needs a task with error features; {type(base_policy.task).__name__} has none"
            )
        self.base_actions: NDArray[np.float32] = np.zeros((1, self.action_size), np.float32)
        self.gains: NDArray[np.float64] = np.ones((1, 1))
        self.held: NDArray[np.float64] = np.zeros((0, self.action_size))
        """Every row's held correction (with a ``hold`` rate), in action units."""

    def observation_space(self, inner: spaces.Box) -> spaces.Box:
        """The env's observation space with the baseline's action (in [-1, 1]) appended, and with a ``hold``
        rate the held correction over the scale (in [-1, 1])."""
        ones = np.ones(self.action_size * (1 if self.hold is None else 2), np.float32)
        return spaces.Box(np.concatenate([inner.low, -ones]), np.concatenate([inner.high, ones]), dtype=np.float32)

    def reset(self) -> None:
        """Forget every row's episode memory."""
        self.base_policy.reset()
        self.held = np.zeros((0, self.action_size))

    def _memory(self, rows: int, starts: NDArray[np.bool_]) -> NDArray[np.float32]:
        """The held corrections over the scale, with the starting rows' (and any new row's) set to zero."""
        if len(self.held) < rows:
            self.held = np.concatenate([self.held, np.zeros((rows - len(self.held), self.action_size))])
        self.held[:rows][starts] = 0.0
        return (self.held[:rows] / self.scale).astype(np.float32)

    def augment(self, observations: ArrayLike, starts: ArrayLike) -> NDArray[np.float32]:
        """Observations ``(B, O)`` -> ``(B, O + A)``; keeps the baseline's actions for :meth:`compose`."""
        obs = np.asarray(observations)
        starts = np.asarray(starts, np.bool_).reshape(-1)
        self.base_actions, _ = self.base_policy.predict(obs, episode_start=starts)
        if self.gate is not None:
            task = obs[:, self.base_policy.layout["task"]].astype(np.float64)
            error = task[:, self.base_policy.task.error_features][:, :2]  # (dx, dy)
            self.gains = np.minimum(1.0, np.hypot(error[:, 0], error[:, 1]) / self.gate)[:, None]
        parts = [obs, self.base_actions] + ([] if self.hold is None else [self._memory(len(obs), starts)])
        return np.concatenate(parts, axis=1).astype(np.float32)

    def augment_row(self, row: int, observation: ArrayLike) -> NDArray[np.float32]:
        """One row's observation (e.g. a terminal one) augmented with that row's memory, which it updates."""
        obs = np.asarray(observation, dtype=np.float32)
        parts = [obs, self.base_policy.predict_row(row, obs)]
        if self.hold is not None:
            parts.append((self.held[row] / self.scale).astype(np.float32))
        return np.concatenate(parts).astype(np.float32)

    def compose(self, actions: ArrayLike) -> NDArray[np.float32]:
        """The agent's corrections ``(B, A)`` -> the commands the env runs."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.base_actions.shape:
            raise ValueError(f"actions must have shape {self.base_actions.shape[1:]} per arm, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action contains NaN or inf: {a}")
        a = np.clip(a, -1, 1)
        correction = self.scale * a
        if self.gate is not None:
            correction = self.gains * correction
        if self.hold is not None:
            step = self.hold * a if self.gate is None else self.gains * (self.hold * a)
            self.held[: len(a)] = np.clip(self.held[: len(a)] + step, -self.scale, self.scale)
            correction = correction + self.held[: len(a)]
        return np.clip(self.base_actions + correction, -1, 1).astype(np.float32)
