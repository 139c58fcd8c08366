"""Training at the env's speed: the batched IK against the arm-by-arm one, the residual inside the vector
env against VecResidual, pool calibrations made once, the JAX SAC learner through the pickle-free format,
and ``softarm-gym speed --training`` as a command (its figures are a benchmark's, never asserted here)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import fields

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import softarm_gym  # noqa: F401
from softarm_gym import kinematics as kin
from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.training.sb3 import VecResidual, make_sb3_vec_env

N, L = 6, 0.0381
TIP = kin.end_effector(N, L)


def _cases(rng: np.random.Generator, batch: int) -> tuple[np.ndarray, np.ndarray]:
    k_true = rng.uniform(-30, 30, (batch, N))
    targets = kin.point_poses(k_true, L, TIP)
    targets[rng.random(batch) < 0.3, :, 2] = np.nan  # free orientations
    targets[rng.random(batch) < 0.2, :, :2] *= 1.6  # out of reach
    return targets, k_true + rng.normal(0, 4, (batch, N))


@pytest.mark.parametrize("iterations, step_size", [(1, None), (10, None), (100, None), (10, 5.0)])
def test_batched_ik_is_each_arm_alone_bit_for_bit(iterations, step_size):
    rng = np.random.default_rng(iterations)
    settings = {"rotation_weight": 0.05, "k_limit": 30.0, "max_iterations": iterations, "step_size": step_size,
                "position_tolerance": 2e-4, "rotation_tolerance": np.deg2rad(0.2)}  # fmt: skip
    for _ in range(40):
        targets, k0 = _cases(rng, int(rng.integers(2, 20)))
        batch = kin.solve_ik_batch(targets, L, TIP, k0, **settings)
        for target, start, got in zip(targets, k0, batch, strict=True):
            alone = kin.solve_ik(target, L, TIP, start, **settings)
            assert np.array_equal(got.curvatures, alone.curvatures)
            assert (got.iterations, got.position_error, got.rotation_error, got.converged) == (
                alone.iterations, alone.position_error, alone.rotation_error, alone.converged)  # fmt: skip


def test_batched_ik_checks_its_arguments_and_solves_dls_arm_by_arm():
    targets, k0 = _cases(np.random.default_rng(3), 4)
    with pytest.raises(ValueError, match=r"\(B, P, 3\)"):
        kin.solve_ik_batch(targets[0], L, TIP, k0)
    with pytest.raises(ValueError, match="finite"):
        kin.solve_ik_batch(np.full_like(targets, np.nan), L, TIP, k0)
    dls = kin.solve_ik_batch(targets, L, TIP, k0, method="dls")
    assert all(np.array_equal(a.curvatures, kin.solve_ik(t, L, TIP, k, method="dls").curvatures)
               for a, t, k in zip(dls, targets, k0, strict=True))  # fmt: skip


def test_classical_batch_is_each_arm_alone():
    """One predict over 6 arms (one IK batch) gives each arm's action of a controller that drives it alone."""
    venv = gym.make_vec("SoftArm-Reach-Medium-v1", num_envs=6, control_mode="curvature")
    together = ClassicalPolicy(venv.envs[0], calibration="env", stack="env")
    alone = [ClassicalPolicy(venv.envs[0], calibration="env", stack="env") for _ in range(6)]
    obs, _ = venv.reset(seed=4)
    for step in range(30):
        actions, _ = together.predict(obs, episode_start=np.full(6, step == 0))
        for i, policy in enumerate(alone):
            single, _ = policy.predict(obs[i], episode_start=np.array([step == 0]))
            assert np.array_equal(actions[i], single)
        obs, *_ = venv.step(actions)
    venv.close()


def _run(venv, steps: int, seed: int = 5) -> list:
    venv.seed(seed)
    rng = np.random.default_rng(0)
    out = [venv.reset()]
    for _ in range(steps):
        out.append(venv.step(rng.uniform(-1, 1, (venv.num_envs, *venv.action_space.shape)).astype(np.float32)))
    return out


@pytest.mark.parametrize("env_id, kwargs", [("SoftArm-Reach-v0", {}), ("SoftArm-Reach-Rig-v0", {"rig_pool": 3})])
def test_the_residual_inside_the_vector_env_is_vec_residual(env_id, kwargs):
    """Each worker's classical half for its own arms gives VecResidual's numbers exactly, through episode ends."""
    kwargs = {**kwargs, "max_episode_steps": 7}
    theirs = _run(VecResidual(make_sb3_vec_env(env_id, 4, **kwargs), 0.2), 16)
    native = make_sb3_vec_env(env_id, 4, workers=2, residual=0.2, **kwargs)
    assert native.observation_space.shape == (theirs[0].shape[1],)
    ours = _run(native, 16)
    native.close()
    assert data_equivalence(ours, theirs, exact=True)
    assert "terminal_observation" in ours[7][3][0]


def test_a_residual_vector_env_needs_same_step_autoreset():
    with pytest.raises(ValueError, match="SAME_STEP"):
        gym.make_vec("SoftArm-Reach-v0", num_envs=2, residual=0.2)


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))


def test_pool_arms_are_calibrated_once_and_every_arm_uses_those_calibrations():
    venv = gym.make_vec("SoftArm-Reach-Rig-v0", num_envs=3, rig_pool=2, calibration="auto")
    other = gym.make("SoftArm-Reach-Rig-v0", rig_pool=2).unwrapped
    made = other.calibrate_pool()
    assert len(made) == 2  # the same pool and noise streams in any env: the same calibrations
    assert len(venv.calibrate_pool()) == 2
    for env in venv.envs:
        for _ in range(4):
            env.reset()
            index = next(i for i, arm in enumerate(env.arms.pool) if arm is env.rig_instance)
            assert _same(env.calibration, made[index])
    with pytest.raises(ValueError, match="one calibration per pool arm"):
        venv.envs[0].use_pool_calibrations(made[:1])
    assert gym.make("SoftArm-Reach-Rig-v0").unwrapped.calibrate_pool() == []
    assert venv.calibrate_pool(made) == made  # given: handed to every arm, nothing measured
    venv.close()


def test_jax_sac_trains_and_its_policy_file_is_its_network(tmp_path):
    """``softarm-gym train --algo sac_jax``: the pickle-free policy's numpy forward equals sbx's own within
    float32 rounding on 1,000 random observations, and LearnedPolicy drives an env with it. In a spawned process:
    JAX starts threads, and a later test of this worker that forks (the vector env's workers) must not inherit them."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        pool.submit(_jax_sac_trains_and_its_policy_file_is_its_network, tmp_path).result()


def _jax_sac_trains_and_its_policy_file_is_its_network(tmp_path) -> None:
    import sbx

    from softarm_gym.policies.format import load_policy
    from softarm_gym.policies.learned import LearnedPolicy
    from softarm_gym.training.train import main

    main(["--algo", "sac_jax", "--env", "SoftArm-Reach-Easy-v1", "--timesteps", "600", "--n-envs", "4",
          "--workers", "1", "--runs", str(tmp_path), "--run-name", "r", "--no-progress",
          "--eval-freq", "1000000", "--checkpoint-freq", "1000000",
          "--hp", "learning_starts=200"])  # fmt: skip
    run = tmp_path / "r"
    assert json.loads((run / "config.json").read_text())["algo"] == "sac_jax"
    loaded = load_policy(run / "last_policy.json")
    assert loaded.actor is not None
    model = sbx.SAC.load(run / "last.zip", device="cpu")
    obs = np.random.default_rng(0).normal(0, 3, (1000, model.observation_space.shape[0])).astype(np.float32)
    theirs, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(loaded.actor(obs), theirs, rtol=0, atol=2e-6)
    env = gym.make("SoftArm-Reach-Easy-v1", control_mode="curvature")
    policy = LearnedPolicy(env, run)
    obs0, _ = env.reset(seed=0)
    action, _ = policy.predict(obs0)
    assert env.action_space.contains(action)


def test_speed_training_runs_and_prints_its_table(tmp_path):
    out = tmp_path / "t.json"
    env = {**os.environ, "SOFTARM_GYM_PROGRESS": "0"}
    argv = [sys.executable, "-m", "softarm_gym", "speed", "--training", "--quick", "--chunk", "512",
            "--env", "SoftArm-Reach-Easy-v1", "--learners", "ppo", "--out", str(out)]  # fmt: skip
    result = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "| SoftArm-Reach-Easy-v1 | ppo |" in result.stdout and "| SoftArm-Reach-Easy-v1 | bc |" in result.stdout
    rows = json.loads(out.read_text())["rows"]
    ppo = rows[0]
    assert ppo["train_steps_per_s"] > 0 and ppo["env_only_steps_per_s"] > 0
    assert sum(ppo["profile"].values()) == pytest.approx(1.0, abs=0.05)
