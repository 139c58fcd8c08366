"""Stable-Baselines3 on the native vector env: the adapter against SB3's own DummyVecEnv, and PPO training."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import data_equivalence
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

import softarm_gym  # noqa: F401
from softarm_gym.envs.wrappers import ResidualWrapper
from softarm_gym.training.sb3 import SB3VecEnv, VecResidual, make_sb3_vec_env

ID = "SoftArm-Reach-v0"


def _run(venv, steps, seed=0):
    venv.seed(seed)
    rng = np.random.default_rng(5)
    out = [venv.reset()]
    for _ in range(steps):
        out.append(venv.step(rng.uniform(-1, 1, (venv.num_envs, *venv.action_space.shape)).astype(np.float32)))
    return out


def test_adapter_equals_dummy_vec_env_through_an_episode_end():
    # 12 steps with episodes of 5: terminal observations, TimeLimit.truncated and the reset obs.
    venv = make_sb3_vec_env(ID, 3, max_episode_steps=5, workers=2)
    ours = _run(venv, 12)
    venv.close()
    theirs = _run(DummyVecEnv([lambda: gym.make(ID, max_episode_steps=5) for _ in range(3)]), 12)
    assert data_equivalence(ours, theirs, exact=True)
    _, _, dones, infos = ours[5]
    assert dones.all() and all(i["TimeLimit.truncated"] and "terminal_observation" in i for i in infos)


def test_vectorized_residual_equals_the_single_env_wrapper():
    ours = _run(VecResidual(make_sb3_vec_env(ID, 2, max_episode_steps=4), 0.1), 9)
    theirs = _run(DummyVecEnv([lambda: ResidualWrapper(gym.make(ID, max_episode_steps=4), 0.1) for _ in range(2)]), 9)
    assert data_equivalence(ours, theirs, exact=True)


def test_a_gated_residual_is_the_same_in_every_form_and_fades_at_the_target():
    rule = {"scale": 0.2, "gate": 1.0}  # 1 m: the gate scales every correction here (the arms are 7-10 cm off)
    ours = _run(VecResidual(make_sb3_vec_env(ID, 2, max_episode_steps=4), rule), 9)
    native = _run(make_sb3_vec_env(ID, 2, max_episode_steps=4, residual=rule), 9)
    theirs = _run(DummyVecEnv([lambda: ResidualWrapper(gym.make(ID, max_episode_steps=4), rule) for _ in range(2)]), 9)
    assert data_equivalence(ours, theirs, exact=True) and data_equivalence(native, theirs, exact=True)

    from softarm_gym.control.classical import ClassicalPolicy
    from softarm_gym.control.residual import Residual

    env = gym.make(ID)
    residual = Residual(ClassicalPolicy(env), {"scale": 0.2, "gate": 0.01}, 6)
    obs, _ = env.reset(seed=0)
    task = env.unwrapped.obs_layout["task"]
    far, near = obs.copy(), obs.copy()
    far[task.start + 4 : task.start + 6] = (0.03, 0.04)  # 5 cm off: the whole correction
    near[task.start + 4 : task.start + 6] = (0.003, 0.004)  # 5 mm off: half of it
    residual.augment(np.stack([far, near]), [True, True])
    base = residual.base_actions.astype(np.float64)
    composed = residual.compose(np.full((2, 6), 0.5))
    np.testing.assert_allclose(composed - base, np.clip(base + np.array([[0.1], [0.05]]), -1, 1) - base, atol=1e-6)
    for bad in ({"scale": 0.2, "gate": 0.0}, {"scale": 0.2, "width": 1}, {"gate": 0.01}):
        with pytest.raises(ValueError, match="residual"):
            Residual(ClassicalPolicy(env), bad, 6)


def test_a_held_residual_is_the_same_in_every_form_and_integrates_its_output():
    rule = {"scale": 0.2, "gate": 1.0, "hold": 0.05}
    ours = _run(VecResidual(make_sb3_vec_env(ID, 2, max_episode_steps=4), rule), 9)
    native = _run(make_sb3_vec_env(ID, 2, max_episode_steps=4, residual=rule), 9)
    theirs = _run(DummyVecEnv([lambda: ResidualWrapper(gym.make(ID, max_episode_steps=4), rule) for _ in range(2)]), 9)
    assert data_equivalence(ours, theirs, exact=True) and data_equivalence(native, theirs, exact=True)
    assert not ours[4][0][:, -6:].any() and ours[4][3][0]["terminal_observation"][-6:].any()  # reset, kept

    from softarm_gym.control.classical import ClassicalPolicy
    from softarm_gym.control.residual import Residual

    env = gym.make(ID)
    residual = Residual(ClassicalPolicy(env), {"scale": 0.2, "gate": 0.01, "hold": 0.05}, 6)
    obs, _ = env.reset(seed=0)
    task = env.unwrapped.obs_layout["task"]
    far, near = obs.copy(), obs.copy()
    far[task.start + 4 : task.start + 6] = (0.03, 0.04)  # 5 cm off: gate 1
    near[task.start + 4 : task.start + 6] = (0.003, 0.004)  # 5 mm off: gate 0.5
    gates, a = np.array([[1.0], [0.5]]), np.full((2, 6), 0.5)
    for step in range(1, 4):
        seen = residual.augment(np.stack([far, near]), [step == 1, step == 1])
        np.testing.assert_allclose(seen[:, -6:], gates * 0.05 * 0.5 * (step - 1) / 0.2 * np.ones(6), atol=1e-6)
        base = residual.base_actions.astype(np.float64)
        held = np.minimum(gates * 0.05 * 0.5 * step, 0.2)
        expected = np.clip(base + gates * 0.2 * 0.5 + held, -1, 1) - base
        np.testing.assert_allclose(residual.compose(a) - base, expected, atol=1e-6)
    assert residual.augment(np.stack([far, near]), [True, False])[0, -6:].tolist() == [0.0] * 6
    for bad in ({"scale": 0.2, "hold": 0.3}, {"scale": 0.2, "hold": 0.0}, {"scale": 0.2, "hold": True}):
        with pytest.raises(ValueError, match="residual hold"):
            Residual(ClassicalPolicy(env), bad, 6)


def test_a_stalled_residual_hands_its_arm_back_to_the_baseline_in_every_form():
    rule = {"scale": 0.2, "gate": 0.01, "stall": 2, "stall_above": 0.005}
    ours = _run(VecResidual(make_sb3_vec_env(ID, 2, max_episode_steps=4), rule), 9)
    native = _run(make_sb3_vec_env(ID, 2, max_episode_steps=4, residual=rule), 9)
    theirs = _run(DummyVecEnv([lambda: ResidualWrapper(gym.make(ID, max_episode_steps=4), rule) for _ in range(2)]), 9)
    assert data_equivalence(ours, theirs, exact=True) and data_equivalence(native, theirs, exact=True)

    from softarm_gym.control.classical import ClassicalPolicy
    from softarm_gym.control.residual import Residual

    env = gym.make(ID)
    residual = Residual(ClassicalPolicy(env), {"scale": 0.2, "stall": 2, "stall_above": 0.005}, 6)
    obs, _ = env.reset(seed=0)
    task = env.unwrapped.obs_layout["task"]

    def at(error_m: float) -> np.ndarray:
        row = obs.copy()
        row[task.start + 4 : task.start + 6] = (error_m, 0.0)
        return row

    a = np.full((3, 6), 0.5)
    # rows: stuck 2 cm off; stuck 3 mm off (below stall_above: kept); 2 cm off and still closing in
    paths = [(0.02, 0.02, 0.02, 0.02, 0.01), (0.003,) * 5, (0.02, 0.019, 0.018, 0.017, 0.016)]
    handed = []
    for step in range(5):
        residual.augment(np.stack([at(p[step]) for p in paths]), [step == 0] * 3)
        handed.append((residual.compose(a) == residual.base_actions).all(axis=1).tolist())
    assert handed == [[False] * 3, [False] * 3, [True, False, False], [True, False, False], [True, False, False]]
    # a new episode takes the first row back; the second, 5 steps without a new low, is now above 5 mm
    residual.augment(np.stack([at(0.02)] * 3), [True, False, False])
    assert (residual.compose(a) == residual.base_actions).all(axis=1).tolist() == [False, True, False]
    for bad in ({"scale": 0.2, "stall": 0}, {"scale": 0.2, "stall": 1.5}, {"scale": 0.2, "stall": 2, "stall_above": 2}):
        with pytest.raises(ValueError, match="residual stall"):
            Residual(ClassicalPolicy(env), bad, 6)


def test_adapter_needs_same_step_autoreset():
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(gym.make_vec(ID, num_envs=2))
    with pytest.raises(TypeError, match="SoftArmVectorEnv"):
        SB3VecEnv(DummyVecEnv([lambda: gym.make(ID)]))


def test_ppo_trains_on_the_vector_env():
    venv = make_sb3_vec_env(ID, 4, workers=2)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=2, seed=0, device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(256)
    assert model.num_timesteps == 256
    assert any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=False))
    venv.close()
