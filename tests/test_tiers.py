"""Difficulty tiers (v1 ids): tolerances, balanced rotation weights, v0 unchanged, both checkers,
reset options, rig pools with one calibration per arm, and the config each id trains with."""

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import softarm_gym
from softarm_gym.tasks import PathTask, ReachTask
from softarm_gym.tasks.tiers import POSITION_SCALE, ROTATION_SCALE, TIERS, tier


@pytest.mark.parametrize("name", ["medium", "hard"])
def test_a_tiers_two_tolerances_cost_the_same_in_the_reward(name):
    t = TIERS[name]
    w = ReachTask(difficulty=name).weights
    assert w.rot * t.rotation / ROTATION_SCALE == pytest.approx(w.pos * t.position / POSITION_SCALE, rel=1e-12)
    assert PathTask(difficulty=name).weights.rot == w.rot


def test_tier_tolerances_are_the_issues_and_easy_scores_position_only():
    assert (TIERS["easy"].position, TIERS["easy"].rotation) == (0.02, None)
    assert (TIERS["medium"].position, TIERS["medium"].rotation) == (0.01, math.radians(5))
    assert (TIERS["hard"].position, TIERS["hard"].rotation) == (0.005, math.radians(3))
    assert TIERS["easy"].success(0.019, math.pi) and not TIERS["easy"].success(0.021, 0.0)
    assert not TIERS["medium"].success(0.005, math.radians(6))
    assert ReachTask(difficulty="easy").weights.rot == 0.0
    with pytest.raises(ValueError, match="difficulty must be one of"):
        tier("impossible")
    with pytest.raises(ValueError, match="difficulty sets the success tolerances"):
        ReachTask(difficulty="hard", success_position=0.01)


def test_v0_keeps_its_reward_and_tolerances():
    task = ReachTask()
    assert (task.success_position, task.success_rotation, task.weights.rot) == (0.005, math.radians(3), 0.5)
    env = gym.make("SoftArm-Reach-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(6, np.float32))
    assert set(info["reward_terms"]) == {"pos", "rot", "action", "success"}
    path = gym.make("SoftArm-PathTrack-v0")
    path.reset(seed=0)
    _, _, _, _, info = path.step(np.zeros(6, np.float32))
    assert set(info["reward_terms"]) == {"pos", "rot", "action"} and "is_success" not in info


def test_the_precision_term_is_minus_the_log_of_the_error_in_millimetres():
    env = gym.make("SoftArm-Reach-Medium-v1", reward_precision_weight=2.0)
    plain = gym.make("SoftArm-Reach-Medium-v1")
    env.reset(seed=1)
    plain.reset(seed=1)
    for action in np.random.default_rng(0).uniform(-1, 1, (5, 6)).astype(np.float32):
        _, reward, _, _, info = env.step(action)
        _, plain_reward, _, _, plain_info = plain.step(action)
        expected = -2.0 * math.log1p(info["pos_error_m"] / 0.001)
        assert info["reward_terms"]["precision"] == pytest.approx(expected, rel=1e-12)
        assert reward == pytest.approx(plain_reward + expected, rel=1e-12)
        assert "precision" not in plain_info["reward_terms"]  # off by default: the v1 reward is unchanged
    path = PathTask(difficulty="medium", weights=replace(PathTask().weights, precision=1.0))
    assert path.weights.precision == 1.0  # path tracking takes the same term (tasks/base.py: precision_term)


def test_the_tiered_ids_and_their_rig_twins_are_registered():
    for env_id in softarm_gym.TIERED_ENV_IDS:
        assert env_id in gym.registry and env_id.replace("-v1", "-Rig-v1") in gym.registry
    assert gym.make("SoftArm-PathTrack-Hard-Rig-v1").unwrapped.realism == "rig"


@pytest.mark.parametrize(
    "env_id", ["SoftArm-Reach-Easy-v1", "SoftArm-Reach-Medium-Rig-v1", "SoftArm-PathTrack-Hard-v1"]
)
def test_tiers_pass_both_env_checkers(env_id):
    env = gym.make(env_id).unwrapped
    check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=True)


def test_path_tier_counts_steps_on_track():
    env = gym.make("SoftArm-PathTrack-Easy-v1")
    env.reset(seed=3)
    _, reward, _, _, info = env.step(np.zeros(6, np.float32))
    assert info["is_success"] == (info["pos_error_m"] < 0.02)
    assert info["reward_terms"]["success"] == float(info["is_success"])
    assert reward == pytest.approx(sum(info["reward_terms"].values()))


def test_reach_takes_a_target_as_a_reset_option_and_rejects_bad_ones():
    env = gym.make("SoftArm-Reach-Medium-v1")
    _, info = env.reset(seed=0, options={"target": (-0.1, 0.1, 3.0)})
    assert np.allclose(info["target"], (-0.1, 0.1, 3.0))
    _, info = env.reset(seed=0)
    assert not np.allclose(info["target"], (-0.1, 0.1, 3.0))  # the option holds for one episode
    before = env.unwrapped.arm_state
    for options, match in (({"goal": 1}, "unknown reset option"), ({"target": (1, 1, 0)}, "unreachable")):
        with pytest.raises(ValueError, match=match):
            env.reset(seed=1, options=options)
    assert env.unwrapped.arm_state is before  # nothing moved
    with pytest.raises(ValueError, match="unknown reset option"):
        gym.make("SoftArm-PathTrack-v0").reset(options={"target": (0, 0.1, 0)})


def test_a_rig_pool_reuses_its_arms_and_calibrates_each_once(monkeypatch):
    from softarm_gym.control import stack

    calls = []
    real = stack.calibrate
    monkeypatch.setattr(stack, "calibrate", lambda backend, rng: calls.append(1) or real(backend, rng=rng))
    env = gym.make("SoftArm-Reach-Rig-v0", rig_pool=2, calibration="auto").unwrapped
    seen = []
    for seed in range(6):
        env.reset(seed=seed)
        seen.append(env.rig_instance)
    assert {id(i) for i in seen} == {id(i) for i in env.rig_pool} and len(env.rig_pool) == 2
    assert len(calls) == 2  # one calibration per arm of the pool, however often it comes back
    other = gym.make("SoftArm-Reach-Rig-v0", rig_pool=2).unwrapped
    assert other.rig_pool == env.rig_pool  # the same pool whatever the env
    for kwargs, match in (
        ({"realism": "ideal"}, "needs realism='rig'"),
        ({"realism": "rig", "rig_pool": 0}, "positive"),
    ):
        with pytest.raises(ValueError, match=match):
            gym.make("SoftArm-Reach-v0", **{"rig_pool": 2, **kwargs})


def test_every_tier_and_twin_trains_with_its_tasks_v1_config():
    from softarm_gym.training.runs import config_path, load_config

    assert config_path("SoftArm-Reach-Hard-Rig-v1").name == "SoftArm-Reach-v1.toml"
    assert config_path("SoftArm-Reach-Rig-v0").name == "SoftArm-Reach-v0.toml"
    assert config_path("SoftArm-PathTrack-Easy-v1").name == "SoftArm-PathTrack-v1.toml"
    assert load_config("SoftArm-Reach-Medium-v1", "sac")["total_timesteps"] > 0
    with pytest.raises(FileNotFoundError, match="no training config"):
        config_path("SoftArm-Curvature-Easy-v1")


def test_command_line_hyperparameters_win_over_the_residual_overrides(tmp_path):
    import argparse

    from softarm_gym.training.runs import prepare_run

    args = argparse.Namespace(
        resume=None, env="SoftArm-Reach-Medium-v1", hp=[("learning_rate", 3e-4)], control_mode=None,
        residual=0.2, n_envs=None, workers=None, timesteps=None, runs=str(tmp_path), seed=0, run_name="r",
    )  # fmt: skip
    _, config = prepare_run(args, "ppo")
    assert config["hyperparameters"]["learning_rate"] == 3e-4  # not the override's 1e-4
    assert config["n_envs"] == 128 and config["hyperparameters"]["n_steps"] == 16  # the overrides' own values


def test_env_ids_are_spelled_in_one_place():
    from softarm_gym.envs.registration import EnvId, rig_twin_id

    parts = EnvId.parse("MyLab/SoftArm-Reach-Medium-Rig-v1")
    assert parts == EnvId("MyLab/SoftArm-Reach", "medium", True, 1)
    assert parts.format(rig=False) == "MyLab/SoftArm-Reach-Medium-v1"
    assert parts.format(tier="", rig=False) == "MyLab/SoftArm-Reach-v1"
    assert rig_twin_id("SoftArm-Hold-Easy-v0") == "SoftArm-Hold-Easy-Rig-v0"
    for id_ in softarm_gym.ENV_IDS + softarm_gym.RIG_ENV_IDS + softarm_gym.TIERED_ENV_IDS:
        assert EnvId.parse(id_).format() == id_
    with pytest.raises(ValueError, match="must end in -v<version>"):
        EnvId.parse("SoftArm-Reach")
