"""Stable-Baselines3 on the native vector env: :class:`SB3VecEnv`.

SB3 has its own ``VecEnv`` API (reset returns observations only; a finished
episode is reset in the same step, its last observation in
``infos[i]["terminal_observation"]``; ``infos[i]["TimeLimit.truncated"]``
separates time limits from terminations). :class:`SB3VecEnv` gives that API over
a :class:`~softarm_gym.envs.vector.SoftArmVectorEnv` run with
``AutoresetMode.SAME_STEP``, so PPO / SAC step all arms in one batched call::

    from stable_baselines3 import PPO
    from softarm_gym.training.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("SoftArm-Reach-v0", num_envs=16, workers=2)
    PPO("MlpPolicy", venv).learn(200_000)

Wrap it in SB3's ``VecNormalize`` / ``VecMonitor`` as usual (``VecMonitor`` gives
the episode statistics ``Monitor`` would).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.control.residual import Residual
from softarm_gym.envs.vector import SoftArmVectorEnv

__all__ = ["SB3VecEnv", "VecResidual", "make_sb3_vec_env"]


class SB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over a :class:`SoftArmVectorEnv` with ``autoreset_mode=SAME_STEP``."""

    def __init__(self, venv: SoftArmVectorEnv) -> None:
        if not isinstance(venv, SoftArmVectorEnv):
            raise TypeError(f"SB3VecEnv needs a SoftArmVectorEnv, got {type(venv).__name__}")
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                "SB3 resets finished episodes in the same step: make the vector env "
                "with autoreset_mode=AutoresetMode.SAME_STEP (make_sb3_vec_env does)"
            )
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    def reset(self) -> np.ndarray:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options[0] else None  # SB3 sets one dict for all by default
        obs, self.reset_infos = self.venv.reset_arms(seed=seeds, options=options)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        obs, rewards, terminated, truncated, arm_infos = self.venv.step_arms(self._actions)
        self._actions = None
        infos = []
        for i, info in enumerate(arm_infos):
            if "final_obs" in info:  # the episode ended: info is the reset's, final_info the step's
                step_info = dict(info["final_info"])
                step_info["terminal_observation"] = info["final_obs"]
                self.reset_infos[i] = {k: v for k, v in info.items() if k not in ("final_obs", "final_info")}
            else:
                step_info = info
            step_info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos.append(step_info)
        return obs, rewards.astype(np.float32), terminated | truncated, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        values = self.venv.get_attr(attr_name)
        return [values[i] for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        values = list(self.venv.get_attr(attr_name))
        for i in self._get_indices(indices):
            values[i] = value
        self.venv.set_attr(attr_name, values)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        values = self.venv.call(method_name, *method_args, **method_kwargs)
        return [values[i] for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]  # the arms are bare envs

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)


class VecResidual(VecEnvWrapper):
    """:class:`~softarm_gym.envs.wrappers.ResidualWrapper` for a whole :class:`SB3VecEnv`.

    Every arm runs ``clip(a_c + scale * a_agent, -1, 1)`` where ``a_c`` is the
    classical baseline's action for that arm's observation (one
    :class:`~softarm_gym.control.classical.ClassicalPolicy` keeps each arm's memory), and
    observations carry ``a_c`` appended, exactly as the single-env wrapper does
    (a terminal observation is augmented before its arm's memory is reset). The baseline's IK runs
    for all arms in one batch (:func:`~softarm_gym.kinematics.solve_ik_batch`, each arm exactly as
    alone), and the arms of a rig pool are calibrated once before training
    (:meth:`~softarm_gym.envs.vector.SoftArmVectorEnv.calibrate_pool`), not once per arm that meets them.
    """

    def __init__(self, venv: SB3VecEnv, scale: float = 0.1) -> None:
        # Every arm calibrates itself (at its first reset and on each new rig instance), as
        # ClassicalPolicy(env) makes a single env do; the arms of a rig pool are calibrated once, for all.
        venv.venv.call("set_calibration", "auto")
        venv.venv.calibrate_pool()
        n = venv.action_space.shape[0]  # type: ignore[index]
        self.residual = Residual(ClassicalPolicy(venv.venv.envs[0], calibration="env", stack="env"), scale, n)
        super().__init__(venv, observation_space=self.residual.observation_space(venv.observation_space))  # type: ignore[arg-type]
        self.scale = self.residual.scale
        self.base_policy = self.residual.base_policy

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.residual.reset()
        return self.residual.augment(np.asarray(obs), np.ones(self.num_envs, np.bool_))

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.residual.compose(actions))

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):  # the terminal observation, with the arm's memory of its episode
            infos[i]["terminal_observation"] = self.residual.augment_row(int(i), infos[i]["terminal_observation"])
        return self.residual.augment(np.asarray(obs), dones), rewards, dones, infos


def make_sb3_vec_env(env_id: str, num_envs: int, torch_threads: int | None = 1, **kwargs: Any) -> SB3VecEnv:
    """``gym.make_vec(env_id, num_envs, autoreset_mode=SAME_STEP, **kwargs)`` as an SB3 ``VecEnv``.

    It also sets ``torch.set_num_threads(torch_threads)`` (1 by default; None leaves torch alone): with
    torch's default of one thread per core, the small MLPs of these envs update up to 24x slower on two
    cores (SAC's gradient steps: 31 s against 1.3 s for 30), because the threads fight the env workers
    for the cores. ``softarm-gym train`` sets it too."""
    if torch_threads is not None:
        import torch

        torch.set_num_threads(torch_threads)
    venv = gym.make_vec(env_id, num_envs=num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    if not isinstance(venv, SoftArmVectorEnv):
        raise TypeError(f"{env_id} has no native softarm vector env (got {type(venv).__name__})")
    return SB3VecEnv(venv)
