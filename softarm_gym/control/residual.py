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
With a ``stall`` of ``k`` control steps (and ``stall_above``, m, default 5 mm) a row hands its arm back to the
baseline for the rest of its episode once its position error has gone ``k`` steps without a new low (by 2 %) while
still above ``stall_above``, and past its first ``stall_after`` steps: a correction that holds the arm still off
the target is switched off, and the baseline pulls it to its own equilibrium (``g`` is then 0 for that row).
The rule is given as its scale, or as ``{"scale": s, "gate": g, "hold": h, "stall": k, "stall_above": e}`` (a run's
``config.json``; all but the scale optional). The single-env wrapper
(:class:`~softarm_gym.envs.wrappers.ResidualWrapper`), the SB3 vector wrapper
(:class:`~softarm_gym.training.sb3.VecResidual`) and the evaluation of a trained model
(:class:`~softarm_gym.policies.learned.LearnedPolicy`) all use :class:`Residual`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from softarm_gym.control.classical import ClassicalPolicy

__all__ = ["Residual", "RULE_KEYS"]

RULE_KEYS = ("scale", "gate", "hold", "stall", "stall_above", "stall_after")
STALL_ABOVE_M = 0.005
"""m: with a ``stall``, an arm is handed back only while its error is above this."""
STALL_PROGRESS = 0.98
"""A new low of the error must be this fraction of the last one (2 % lower) to count as progress."""


class Residual:
    """The residual rule over a batch of ``B`` arms that share one baseline (one memory per row)."""

    def __init__(self, base_policy: ClassicalPolicy, scale: float | Mapping[str, Any], action_size: int) -> None:
        gate = hold = stall = None
        above, after = STALL_ABOVE_M, 0
        if isinstance(scale, Mapping):
            unknown = set(scale) - set(RULE_KEYS)
            if unknown or "scale" not in scale:
                raise ValueError(f"a residual rule has the keys {RULE_KEYS} (scale needed), got {dict(scale)!r}")
            rule = dict(scale)
            scale, gate, hold, stall = rule["scale"], rule.get("gate"), rule.get("hold"), rule.get("stall")
            above, after = rule.get("stall_above", above), rule.get("stall_after", after)
        if isinstance(scale, bool) or not (isinstance(scale, (int, float)) and 0 < scale <= 2):
            raise ValueError(f"residual scale must be in (0, 2], got {scale}")
        if gate is not None and (isinstance(gate, bool) or not (isinstance(gate, (int, float)) and 0 < gate <= 1)):
            raise ValueError(f"residual gate must be a position error in (0, 1] m, got {gate!r}")
        if hold is not None and (isinstance(hold, bool) or not (isinstance(hold, (int, float)) and 0 < hold <= scale)):
            raise ValueError(f"residual hold must be a rate per step in (0, scale], got {hold!r}")
        if stall is not None and (isinstance(stall, bool) or not (isinstance(stall, int) and stall >= 1)):
            raise ValueError(f"residual stall must be a number of control steps >= 1, got {stall!r}")
        if isinstance(above, bool) or not (isinstance(above, (int, float)) and 0 <= above <= 1):
            raise ValueError(f"residual stall_above must be a position error in [0, 1] m, got {above!r}")
        if isinstance(after, bool) or not (isinstance(after, int) and after >= 0):
            raise ValueError(f"residual stall_after must be a number of control steps >= 0, got {after!r}")
        self.stall = stall
        self.stall_above = float(above)
        self.stall_after = after
        self.base_policy = base_policy
        self.scale = float(scale)
        self.gate = None if gate is None else float(gate)
        self.hold = None if hold is None else float(hold)
        self.action_size = int(action_size)
        if (self.gate is not None or self.stall is not None) and base_policy.task.error_features is None:
            raise ValueError(
                f"a gated residual needs a task with error features; {type(base_policy.task).__name__} has none"
            )
        self.base_actions: NDArray[np.float32] = np.zeros((1, self.action_size), np.float32)
        self.gains: NDArray[np.float64] = np.ones((1, 1))
        self.held: NDArray[np.float64] = np.zeros((0, self.action_size))
        """Every row's held correction (with a ``hold`` rate), in action units."""
        self._best: NDArray[np.float64] = np.zeros(0)  # with a stall: each row's lowest error so far,
        self._since: NDArray[np.int64] = np.zeros(0, np.int64)  # the steps since it was reached,
        self._off: NDArray[np.bool_] = np.zeros(0, np.bool_)  # and whether the row's arm is handed back
        self._steps: NDArray[np.int64] = np.zeros(0, np.int64)  # the steps since the episode began

    def observation_space(self, inner: spaces.Box) -> spaces.Box:
        """The env's observation space with the baseline's action (in [-1, 1]) appended, and with a ``hold``
        rate the held correction over the scale (in [-1, 1])."""
        ones = np.ones(self.action_size * (1 if self.hold is None else 2), np.float32)
        return spaces.Box(np.concatenate([inner.low, -ones]), np.concatenate([inner.high, ones]), dtype=np.float32)

    def reset(self) -> None:
        """Forget every row's episode memory."""
        self.base_policy.reset()
        self.held = np.zeros((0, self.action_size))
        self._best, self._since, self._off = np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.bool_)
        self._steps = np.zeros(0, np.int64)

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
        if self.gate is not None or self.stall is not None:
            task = obs[:, self.base_policy.layout["task"]].astype(np.float64)
            delta = task[:, self.base_policy.task.error_features][:, :2]  # (dx, dy)
            error = np.hypot(delta[:, 0], delta[:, 1])
            self.gains = np.ones((len(obs), 1)) if self.gate is None else np.minimum(1.0, error / self.gate)[:, None]
            if self.stall is not None:
                self.gains = np.where(self._handed_back(error, starts)[:, None], 0.0, self.gains)
        parts = [obs, self.base_actions] + ([] if self.hold is None else [self._memory(len(obs), starts)])
        return np.concatenate(parts, axis=1).astype(np.float32)

    def _handed_back(self, error: NDArray[np.float64], starts: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Each row's hand-back flag after this step's error (a start row begins again)."""
        assert self.stall is not None
        rows = len(error)
        if len(self._best) < rows:
            grow = rows - len(self._best)
            self._best = np.concatenate([self._best, np.full(grow, np.inf)])
            self._since = np.concatenate([self._since, np.zeros(grow, np.int64)])
            self._off = np.concatenate([self._off, np.zeros(grow, np.bool_)])
            self._steps = np.concatenate([self._steps, np.zeros(grow, np.int64)])
        best, since, off, steps = self._best[:rows], self._since[:rows], self._off[:rows], self._steps[:rows]
        best[starts], since[starts], off[starts], steps[starts] = np.inf, 0, False, 0
        steps += 1
        lower = error < STALL_PROGRESS * best
        best[lower] = error[lower]
        since[:] = np.where(lower, 0, since + 1)
        off |= (since >= self.stall) & (error > self.stall_above) & (steps > self.stall_after)
        return off.copy()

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
        gated = self.gate is not None or self.stall is not None
        if gated:
            correction = self.gains * correction
        if self.hold is not None:
            step = self.hold * a if not gated else self.gains * (self.hold * a)
            self.held[: len(a)] = np.clip(self.held[: len(a)] + step, -self.scale, self.scale)
            correction = correction + self.held[: len(a)]
        return np.clip(self.base_actions + correction, -1, 1).astype(np.float32)
