"""RecurrentPPO (sb3-contrib) in the pickle-free format: the loaded LSTM policy acts as the model that made it,
state and episode starts included; a damaged recurrent file is refused; its learners train through
``softarm-gym train`` and score on the env their run names."""

import json

import gymnasium as gym
import numpy as np
import pytest

import softarm_gym  # noqa: F401
from softarm_gym.policies.format import export_policy, load_policy


@pytest.fixture(scope="module")
def model():
    from sb3_contrib import RecurrentPPO

    env = gym.make("SoftArm-Reach-v0")
    kwargs = {"lstm_hidden_size": 16, "net_arch": [32], "log_std_init": -1.0}
    return RecurrentPPO("MlpLstmPolicy", env, device="cpu", seed=0, policy_kwargs=kwargs, n_steps=16, batch_size=16)


def test_the_loaded_lstm_policy_acts_as_the_model_step_by_step_and_starts_afresh_each_episode(tmp_path, model):
    loaded = load_policy(export_policy(model, None, tmp_path / "p"))
    assert loaded.recurrent and loaded.actor is None
    assert json.loads((tmp_path / "p.json").read_text())["policy_kwargs"]["n_lstm_layers"] == 1  # every LSTM kwarg
    env = gym.make("SoftArm-Reach-v0")
    state, actions, reference = None, [], []
    for episode in range(2):
        obs, _ = env.reset(seed=episode)
        for step in range(6):
            start = step == 0
            expected, state = model.predict(obs, state, np.array([start]), deterministic=True)
            action = loaded.predict(obs, deterministic=True, episode_start=start)
            np.testing.assert_array_equal(action, expected)  # the same torch forward and the same state
            actions.append(action), reference.append(expected)
            obs, *_ = env.step(action)
    obs, _ = env.reset(seed=0)
    first = loaded.predict(obs, episode_start=True)
    assert not np.array_equal(loaded.predict(obs), first)  # the same observation later: the state has moved
    loaded.reset()
    np.testing.assert_array_equal(loaded.predict(obs), first)  # reset: as at an episode's start


@pytest.mark.parametrize(
    "damage, message",
    [
        ({"lstm_hidden_size": None}, "must give"),
        ({"lstm_hidden_size": 10**6}, "lstm_hidden_size must be an int in 1..4096"),
        ({"lstm_hidden_size": 4000}, "a network of at least"),  # a small file cannot claim a huge network
        ({"n_lstm_layers": True}, "n_lstm_layers must be an int"),
        ({"shared_lstm": True}, "a shared LSTM"),
        ({"enable_critic_lstm": 1}, "enable_critic_lstm must be a flag"),
    ],
)
def test_a_damaged_recurrent_policy_file_gives_a_clear_error(tmp_path, model, damage, message):
    path = export_policy(model, None, tmp_path / "p")
    meta = json.loads(path.read_text())
    for key, value in damage.items():
        if value is None:
            del meta["policy_kwargs"][key]
        else:
            meta["policy_kwargs"][key] = value
    path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=message):
        load_policy(path)


def test_lstm_kwargs_are_no_kwargs_of_a_feed_forward_file(tmp_path):
    from stable_baselines3 import PPO

    path = export_policy(PPO("MlpPolicy", gym.make("SoftArm-Reach-v0"), device="cpu"), None, tmp_path / "p")
    meta = json.loads(path.read_text())
    meta["policy_kwargs"]["lstm_hidden_size"] = 16
    path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="unsupported policy kwargs"):
        load_policy(path)


def test_the_recurrent_residual_trains_with_its_curve_and_runs_on_its_own_env(tmp_path):
    """``residual_lstm_ppo`` is ``residual_memory_ppo_20s``'s residual learned by RecurrentPPO: its run records
    the same env options and rule, and each curve point loads and keeps its state through an episode."""
    from softarm_gym.evaluation.suite import learned_spec
    from softarm_gym.learning import TrainRequest, learner
    from softarm_gym.policies.learned import LearnedPolicy
    from softarm_gym.training.runs import curve_points
    from softarm_gym.training.train import main

    main(["--algo", "residual_lstm_ppo", "--env", "SoftArm-Reach-Medium-v1", "--timesteps", "64", "--n-envs", "2",
          "--runs", str(tmp_path), "--run-name", "m", "--no-progress", "--curve-points", "2",
          "--eval-freq", "1000000", "--checkpoint-freq", "1000000",
          "--hp", "n_steps=16", "--hp", "batch_size=32"])  # fmt: skip
    run = tmp_path / "m"
    config = json.loads((run / "config.json").read_text())
    assert config["algo"] == "recurrent_ppo" and config["residual"] == {"scale": 0.2, "gate": 0.02}
    assert config["env_kwargs"]["max_episode_steps"] == 400 and config["env_kwargs"]["error_integral"]
    request = TrainRequest("SoftArm-Reach-Medium-v1", 64, 0, run)
    assert learner("residual_lstm_ppo").extra_arguments(request) == learner("residual_memory_ppo_20s").extra_arguments(
        request
    )
    spec = learned_spec(run)
    env = gym.make("SoftArm-Reach-Medium-v1", **spec.env_kwargs)
    for _, policy_file in curve_points(run):
        policy = LearnedPolicy(env, policy_file)
        assert policy.model.recurrent
        obs, _ = env.reset(seed=0)
        for step in range(3):
            action, _ = policy.predict(obs, episode_start=np.array([step == 0]))
            assert action.shape == (6,) and np.all(np.abs(action) <= 1)
            obs, *_ = env.step(action)
        assert policy.model.state is not None
        policy.reset()
        assert policy.model.state is None
    # the run's SB3 zip, loaded only when trusted, is the same recurrent policy as its pickle-free files
    for name in ("last_policy.json", "last_policy.safetensors"):
        (run / name).rename(tmp_path / name)
    with pytest.warns(UserWarning, match="unpickling"):
        legacy = LearnedPolicy(env, run, trust_pickle=True)
    (tmp_path / "last_policy.json").rename(run / "last_policy.json")
    (tmp_path / "last_policy.safetensors").rename(run / "last_policy.safetensors")
    safe = LearnedPolicy(env, run)
    assert legacy.model.recurrent
    obs, _ = env.reset(seed=1)
    for step in range(3):
        action, _ = safe.predict(obs, episode_start=np.array([step == 0]))
        np.testing.assert_array_equal(legacy.predict(obs, episode_start=np.array([step == 0]))[0], action)
        obs, *_ = env.step(action)
