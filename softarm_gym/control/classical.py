"""The paper's controller as a policy: the reference baseline every learned policy is scored against.

The main control algorithm (paper Sec. IV-D) reads the env observation, which
already holds the integrity-checked markers and the curvature estimate (the
env's measurement pipeline, shared with every policy), runs inverse
kinematics (Alg. 3) toward the requested pose and hands curvature set-points
to the segment controllers:

* ``level="curvature"`` (env ``control_mode="curvature"``): the env's built-in
  outer PI and inner PIDs track the set-points.
* ``level="piston"`` (env ``control_mode="piston"``): the policy runs the
  outer PI with the four drive states itself (the same
  :class:`~softarm_gym.control.loops.SegmentController` the env uses) and outputs
  piston set-points.

For the curvature-tracking task there is no IK: the set-points are the
reference curvatures (the outer PI alone).

The baseline is honest: it knows only what it could know on the rig. Its
static map (the estimator's piston part and the feedforward) comes from a
calibration run through the backend (:func:`softarm_gym.control.calibration.calibrate`),
never from the simulator's parameters. ``ClassicalPolicy(env)`` switches the
env to ``calibration="auto"``: the env calibrates itself at its next reset and
whenever a reset brings a new rig instance (72 s of arm time, about 0.6 s of CPU
in simulation, each time); ``ClassicalPolicy(env, calibration=cal)`` uses a
given :class:`~softarm_gym.control.calibration.ArmCalibration` (or its file);
``calibration="env"`` keeps whatever the env was configured with (for wrappers
that configured it already). With the env's ``segment_control="paper"`` (Alg. 1 estimate and a pure PI) no map is
needed and nothing is calibrated.

The stack: ``ClassicalPolicy(env)`` runs the env's built-in estimator and outer loop with the tuned
gains (``segment_control="tuned"``, :mod:`softarm_gym.control.gains`; it switches an env on
``"default"`` to it), the strongest classical controller on both models (docs/control.md); an env on
``"paper"`` keeps the paper's stack. ``stack="env"`` keeps the env's stack as it is (a residual
policy's classical half: the stack it was trained with).

The interface is Stable-Baselines3's: ``predict(obs, state=None,
episode_start=None, deterministic=True) -> (action, state)`` for one
observation or a batch, so ``stable_baselines3.common.evaluation.evaluate_policy``
accepts it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym import kinematics as kin
from softarm_gym.control.calibration import ArmCalibration
from softarm_gym.control.loops import OuterPIGains, SegmentController

__all__ = ["IKSettings", "ClassicalPolicy", "RandomPolicy", "single_env"]


@dataclass(frozen=True)
class IKSettings:
    """Inverse kinematics of the baseline, run once per control step, warm-started.

    Defaults: the paper's Jacobian transpose (Alg. 3) with the error-minimizing
    step size (it beats every fixed step: docs/control.md), 10 iterations a
    step from the previous solution. Point to point is the same from 2 to 100
    iterations a step (the warm start accumulates iterations faster than the
    arm moves); path tracking needs about 10 (5 lags: 0.6 vs 0.34 mm on the L path).
    """

    method: kin.IKMethod = "transpose"
    """``"transpose"`` (paper Alg. 3) or ``"dls"`` (damped least squares)."""
    iterations: int = 10
    """Iterations per control step (warm-started from the last solution)."""
    rotation_weight: float = 0.05
    """m per rad: weight of the orientation error against the position error."""
    curvature_limit: float = 30.0
    """Set-points are kept within +-this, 1/m (inside the actuated +-35)."""


@dataclass
class _Memory:
    """What the controller keeps between steps of one episode."""

    k: np.ndarray | None = None
    """The last IK solution (the warm start)."""
    controller: SegmentController | None = None
    """The outer PI (piston level only)."""


def single_env(env: Any, owner: str) -> Any:
    """``env.unwrapped``, a single softarm env; a vector env (or any other) is refused with what to pass instead:
    the policies keep per-episode state for one arm."""
    base = env.unwrapped
    if not hasattr(base, "control_mode") or not hasattr(base, "obs_layout"):
        kind = "a vector env" if hasattr(env, "num_envs") else f"a {type(base).__name__}"
        raise TypeError(
            f"{owner} drives one softarm env (gym.make(id, ...)), not {kind}: make one policy per arm on envs of "
            "gym.make, or train and run on the vector env through its residual= option"
        )
    return base


class ClassicalPolicy:
    """The paper's cascaded controller for a softarm env (built from the env: it needs the layout)."""

    def __init__(
        self,
        env,
        calibration: ArmCalibration | str | Path | None = None,
        ik: IKSettings | None = None,
        outer_gains: OuterPIGains | None = None,
        stack: str = "tuned",
    ) -> None:
        base = single_env(env, "ClassicalPolicy")
        self.level = base.control_mode
        if self.level not in ("curvature", "piston"):
            raise ValueError(f"the classical baseline drives curvature or piston mode, not {self.level!r}")
        if stack not in ("tuned", "env"):
            raise ValueError(f"stack must be 'tuned' or 'env', got {stack!r}")
        self.env = base
        if stack == "tuned" and base.segment_control_mode == "default":
            base.set_segment_control("tuned")
        if base.segment_control_mode != "paper" and not (isinstance(calibration, str) and calibration == "env"):
            base.set_calibration("auto" if calibration is None else calibration)
        self.task = base.task
        self.layout = base.obs_layout
        self.geometry = base.geometry
        self.stroke = base.backend.stroke
        self.period = base.backend.control_period
        self.curvature_limit = base.curvature_limit
        self.ik = ik or IKSettings()
        self.outer_gains = outer_gains or base.segment_control.gains
        self.name = f"classical-{self.level}"
        self._memory: dict[int, _Memory] = {}

    # --------------------------------------------------------------- SB3 API
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        # Without episode_start a row's memory starts on its first call and then persists.
        starts = np.zeros(len(batch), bool) if episode_start is None else np.asarray(episode_start, bool).reshape(-1)
        actions = self._act(range(len(batch)), batch, starts).astype(np.float32)
        return (actions[0] if single else actions), state

    def predict_row(self, row: int, observation, episode_start: bool = False) -> np.ndarray:
        """The action for one observation of batch row ``row`` (using and updating that row's memory)."""
        obs = np.asarray(observation, dtype=np.float64)[None]
        return self._act([int(row)], obs, np.array([bool(episode_start)]))[0].astype(np.float32)

    def reset(self) -> None:
        """Forget all episode memory (warm starts, integrators)."""
        self._memory.clear()

    # ------------------------------------------------------------ internals
    def _act(self, indices, batch: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """Actions for the rows ``indices`` of the batch memory, one observation each (``batch``)."""
        memories = []
        for index, start in zip(indices, starts, strict=True):
            mem = self._memory.get(index)
            if mem is None or start:
                mem = self._memory[index] = _Memory()
            memories.append(mem)
        k_measured = batch[:, self.layout["curvatures"]]
        k_set = self._setpoints(batch, k_measured, memories)
        if self.level == "curvature":
            return np.clip(k_set / self.curvature_limit, -1.0, 1.0)
        rows = zip(k_set, k_measured, memories, strict=True)
        return np.stack([self._piston_targets(k, km, mem) for k, km, mem in rows])

    def _piston_targets(self, k_set: np.ndarray, k_measured: np.ndarray, mem: _Memory) -> np.ndarray:
        if mem.controller is None:  # the env's calibration in force for this episode
            mem.controller = SegmentController(
                self.geometry.n_segments, self.stroke, self.period, self.outer_gains, self.env.calibration.static_map
            )
        targets = mem.controller.update(k_set, k_measured)
        return np.clip(2.0 * targets / self.stroke - 1.0, -1.0, 1.0)

    def _setpoints(self, batch: np.ndarray, k_measured: np.ndarray, memories: list[_Memory]) -> np.ndarray:
        """Every row's curvature set-points: the task's reference, or IK toward its goal pose, the arms
        that share a controlled point solved in one batch (each row exactly as alone)."""
        k_set = np.empty_like(k_measured)
        poses: dict[bytes, list[tuple[int, np.ndarray, np.ndarray]]] = {}  # by controlled point
        for i, row in enumerate(batch):
            goal = self.task.baseline_goal(row[self.layout["task"]])
            if goal.curvatures is not None:
                k_set[i] = goal.curvatures  # the reference: outer PI alone
            else:
                assert goal.pose is not None and goal.point is not None, "a Goal holds curvatures or a pose, point"
                point = np.asarray(goal.point, dtype=float)
                warm = memories[i].k
                start = k_measured[i] if warm is None else warm
                poses.setdefault(point.tobytes(), []).append((i, goal.pose, start))
        g, ik = self.geometry, self.ik
        for key, group in poses.items():
            rows = [i for i, _, _ in group]
            results = kin.solve_ik_batch(
                np.stack([pose[None] for _, pose, _ in group]),
                g.segment_length,
                np.frombuffer(key)[None],
                np.stack([start for _, _, start in group]),
                g.base_angle,
                method=ik.method,
                rotation_weight=ik.rotation_weight,
                k_limit=ik.curvature_limit,
                max_iterations=ik.iterations,
                position_tolerance=2e-4,
                rotation_tolerance=np.deg2rad(0.2),
            )
            for i, result in zip(rows, results, strict=True):
                memories[i].k = k_set[i] = result.curvatures
        return k_set


class RandomPolicy:
    """Uniform random actions (the floor of every comparison), seeded."""

    def __init__(self, env, seed: int = 0) -> None:
        self.space = env.action_space
        self.rng = np.random.default_rng(seed)
        self.name = "random"

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)
        shape = self.space.shape if obs.ndim == 1 else (obs.shape[0], *self.space.shape)
        return self.rng.uniform(-1, 1, shape).astype(np.float32), state

    def reset(self) -> None:
        pass
