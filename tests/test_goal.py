"""The goal-conditioned reach env: both checkers, compute_reward against the step reward and over
batches, relabelled goals, and HER training on it with SB3's HerReplayBuffer (tiny budget)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import softarm_gym  # noqa: F401  (registers the ids)


@pytest.mark.parametrize("env_id", ["SoftArm-ReachGoal-Easy-v1", "SoftArm-ReachGoal-Medium-Rig-v1"])
def test_goal_env_passes_both_checkers(env_id):
    env = gym.make(env_id).unwrapped
    check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=True)
    sb3_check_env(gym.make(env_id), warn=True)  # as gym.make gives it, TimeLimit and all: compute_reward outermost


def test_step_reward_is_compute_reward_and_batches_agree():
    env = gym.make("SoftArm-ReachGoal-Medium-v1")
    obs, _ = env.reset(seed=4)
    achieved, desired, infos, rewards = [], [], [], []
    for _ in range(5):
        obs, reward, _, _, info = env.step(env.action_space.sample())
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        rewards.append(reward)
        assert reward == env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    batch = env.unwrapped.compute_reward(np.array(achieved), np.array(desired), np.array(infos, dtype=object))
    assert batch.shape == (5,) and np.allclose(batch, rewards)
    # the achieved goal is the measured pose the flat env reports an error for
    flat = gym.make("SoftArm-Reach-Medium-v1")
    flat.reset(seed=4)
    env.reset(seed=4)
    a = np.zeros(6, np.float32)
    g_obs, _, _, _, g_info = env.step(a)
    _, _, _, _, f_info = flat.step(a)
    assert np.hypot(*(g_obs["achieved_goal"][:2] - g_obs["desired_goal"][:2])) == pytest.approx(
        f_info["pos_error_m"], abs=1e-6
    )
    assert g_info["is_success"] == f_info["is_success"]


def test_relabelled_goal_at_the_achieved_pose_succeeds_and_costs_only_the_action():
    env = gym.make("SoftArm-ReachGoal-Hard-v1").unwrapped
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.full(6, 0.3, np.float32))
    reward = env.compute_reward(obs["achieved_goal"], obs["achieved_goal"], info)
    assert reward == pytest.approx(env.task.weights.success + info["action_reward"])
    with pytest.raises(ValueError, match="goals are"):
        env.compute_reward(np.zeros(3), np.zeros(3), None)


def test_her_trains_on_the_goal_env():
    from stable_baselines3 import SAC, HerReplayBuffer

    env = gym.make("SoftArm-ReachGoal-Easy-v1")
    model = SAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 2, "goal_selection_strategy": "future"},
        learning_starts=130,
        batch_size=32,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )
    model.learn(200)
    assert model.num_timesteps == 200 and model.replay_buffer.size() > 0
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action)
