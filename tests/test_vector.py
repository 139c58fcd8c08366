"""The native vector env against Gymnasium's reference SyncVectorEnv over single envs, and its contracts."""

from __future__ import annotations

import multiprocessing as mp
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space

import softarm_gym  # noqa: F401
from softarm_gym.envs.vector import SoftArmVectorEnv, merge_infos
from softarm_gym.params import ArmParams, SystemParams

ID = "SoftArm-Reach-v0"


def _sync(n, mode=AutoresetMode.NEXT_STEP, **kwargs):
    """Gymnasium's own vector env over n single envs made by gym.make (the reference)."""
    return SyncVectorEnv([lambda: gym.make(ID, **kwargs) for _ in range(n)], autoreset_mode=mode)


def _rollout(envs, steps, seed=0, action_seed=1):
    """Every return of reset and step, for a fixed action sequence."""
    rng = np.random.default_rng(action_seed)
    out = [envs.reset(seed=seed)]
    for _ in range(steps):
        out.append(envs.step(rng.uniform(-1, 1, envs.action_space.shape).astype(np.float32)))
    return out


def test_make_vec_gives_the_native_env_with_declared_autoreset_and_batched_spaces():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # make_vec warns when autoreset metadata is missing
        envs = gym.make_vec(ID, num_envs=8)
    assert isinstance(envs, SoftArmVectorEnv) and envs.num_envs == 8
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    single = gym.make(ID)
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space == batch_space(single.observation_space, 8)
    assert envs.action_space == batch_space(single.action_space, 8)
    obs, info = envs.reset(seed=3)
    assert obs in envs.observation_space and obs.dtype == np.float32
    obs, rewards, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert obs in envs.observation_space
    assert rewards.shape == (8,) and rewards.dtype == np.float64
    assert terminated.dtype == np.bool_ and truncated.dtype == np.bool_
    assert info["pos_error_m"].shape == (8,) and info["_pos_error_m"].all()
    envs.close()
    envs.close()  # idempotent


def test_trajectories_equal_eight_single_envs_across_the_time_limit_and_autoreset():
    # 125 steps cross the 120-step truncation: the NEXT_STEP reset step must match too.
    native = _rollout(gym.make_vec(ID, num_envs=8), 125)
    reference = _rollout(_sync(8), 125)
    assert data_equivalence(native, reference, exact=True)
    truncated = [step[3] for step in native[1:]]
    assert truncated[119].all() and not truncated[120].any()  # ends at step 120, then the reset step
    assert np.all(native[121][1] == 0.0)  # the autoreset step has reward 0


def _children() -> set:
    return {p.pid for p in mp.active_children() if p.is_alive()}


def test_worker_processes_and_threads_give_identical_results():
    before = _children()
    reference = _rollout(_sync(5, control_mode="piston"), 20, seed=7)
    for kwargs in ({"workers": 2}, {"workers": 3, "num_threads": 2}, {"workers": 1, "num_threads": 2}):
        envs = gym.make_vec(ID, num_envs=5, control_mode="piston", **kwargs)
        assert data_equivalence(_rollout(envs, 20, seed=7), reference, exact=True), kwargs
        envs.close()
    assert _children() <= before  # close() stopped every worker


def test_same_step_autoreset_matches_gymnasium_with_final_obs():
    native = gym.make_vec(ID, num_envs=3, max_episode_steps=5, autoreset_mode=AutoresetMode.SAME_STEP)
    reference = SyncVectorEnv(
        [lambda: gym.make(ID, max_episode_steps=5) for _ in range(3)], autoreset_mode=AutoresetMode.SAME_STEP
    )
    a, b = _rollout(native, 12), _rollout(reference, 12)
    assert data_equivalence(a, b, exact=True)
    info = a[5][4]  # the step where every episode ended
    assert info["_final_obs"].all() and info["final_obs"][0].shape == native.single_observation_space.shape


def test_bad_actions_raise_and_change_nothing():
    envs = gym.make_vec(ID, num_envs=4)
    reference = gym.make_vec(ID, num_envs=4)
    envs.reset(seed=0)
    reference.reset(seed=0)
    bad = np.zeros((4, 6))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf \(arms \[2\]\)"):
        envs.step(bad)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((3, 6)))
    a = np.full((4, 6), 0.3)
    assert data_equivalence(envs.step(a), reference.step(a), exact=True)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2, "workers": 3}, "workers"),
        ({"num_envs": 2, "num_threads": 0}, "num_threads"),
        ({"num_envs": 2, "autoreset_mode": AutoresetMode.DISABLED}, "DISABLED"),
        ({"num_envs": 2, "render_mode": "human"}, "rgb_array"),
    ],
)
def test_invalid_arguments_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make_vec(ID, **kwargs)


def test_an_error_in_a_worker_is_raised_here_and_leaves_no_process():
    before = _children()
    with pytest.raises(ValueError, match="control_mode"):
        gym.make_vec(ID, num_envs=2, workers=2, control_mode="bogus")
    assert _children() <= before


def test_a_diverged_arm_terminates_alone_and_is_reset_next_step():
    arm = replace(ArmParams(), segment_mass=1e-7, material_damping=0.0, transfer_drag=0.0)
    envs = gym.make_vec(ID, num_envs=2, control_mode="piston", params=SystemParams(arm=arm))
    envs.reset(seed=0)
    push = np.array([[-1, 1] * 6, [0] * 12], dtype=np.float32)  # only arm 0 is driven into instability
    for _ in range(100):
        obs, rewards, terminated, _, info = envs.step(push)
        if terminated.any():
            break
    assert terminated.tolist() == [True, False] and rewards[0] == -100.0
    assert info["_diverged"].tolist() == [True, False] and info["diverged"][0]
    assert np.isfinite(obs).all()
    obs, rewards, terminated, _, _ = envs.step(np.zeros((2, 12)))  # arm 0 autoresets
    assert rewards[0] == 0.0 and not terminated.any()


def test_render_gives_one_frame_per_arm():
    envs = gym.make_vec(ID, num_envs=2, render_mode="rgb_array", width=64, height=48)
    envs.reset(seed=0)
    frames = envs.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3) and frames[0].dtype == np.uint8
    envs.close()


def test_call_get_and_set_attr_reach_every_arm_including_workers():
    envs = gym.make_vec(ID, num_envs=3, workers=2)
    assert envs.get_attr("control_mode") == ("curvature",) * 3
    envs.set_attr("divergence_penalty", [1.0, 2.0, 3.0])
    assert envs.get_attr("divergence_penalty") == (1.0, 2.0, 3.0)
    envs.close()


def test_merge_infos_equals_gymnasiums_add_info():
    envs = gym.make_vec(ID, num_envs=3)
    infos = [
        {"a": 1.0, "b": np.arange(3), "c": {"x": True}, "name": "s"},
        {"a": 2.0, "final_obs": np.zeros(2), "c": {"y": 1}},
        {"b": np.arange(3) + 1, "name": None},
    ]
    same_keys = [{"a": 1.0, "b": np.arange(3), "c": {"x": np.float32(i)}, "d": np.float32([i, 2])} for i in range(3)]
    for case in (infos, same_keys):
        reference = {}
        for i, info in enumerate(case):
            reference = envs._add_info(reference, info, i)
        assert data_equivalence(merge_infos(case), reference, exact=True)
