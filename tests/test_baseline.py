"""The classical baseline on the benchmark suite (reduced counts; the full suite is marked slow)."""

import gymnasium as gym
import numpy as np
import pytest

from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.control.loops import IntegrityParams
from softarm_gym.evaluation.suite import (
    BenchmarkResult,
    classical_spec,
    random_spec,
    run_curvature,
    run_l_path,
    run_point_to_point,
    run_suite,
    target_pose,
)
from softarm_gym.params import SensorParams


@pytest.fixture(scope="module")
def p2p():
    return run_point_to_point(classical_spec(), trials=2)


def test_point_to_point_beats_the_papers_hardware_result(p2p):
    assert p2p["overall"]["pos_error_cm"] <= 0.71
    assert p2p["overall"]["rot_error_deg"] <= 1.1
    assert p2p["overall"]["max_trial_pos_error_cm"] < 2.0
    assert p2p["overall"]["success_rate"] == 1.0


def test_piston_level_baseline_runs_the_outer_pi_itself():
    r = run_point_to_point(classical_spec("piston"), trials=1)
    assert r["overall"]["pos_error_cm"] <= 0.71


def test_l_path_follows_both_legs():
    r = run_l_path(classical_spec(), trials=1)
    assert r["closest_to_C_cm"] < 1.0
    assert r["final_to_B_cm"] < 1.0
    assert np.isfinite(r["time_avg_pos_error_cm"])


def test_curvature_tracking_fig10_and_fig11():
    r = run_curvature(classical_spec(), trials=1)
    assert r["profiles"]["fig10"]["rms_error"]["mean"] <= 1.0
    assert r["profiles"]["fig11"]["zero_crossing_spike"] <= 3.0


def test_integrity_check_rejects_outliers():
    outliers = SensorParams(outlier_prob=0.01)
    clean = run_point_to_point(classical_spec(), trials=2)["overall"]["pos_error_cm"]
    checked = run_point_to_point(classical_spec(), trials=2, noise=outliers)["overall"]["pos_error_cm"]
    unchecked = run_point_to_point(
        classical_spec(), trials=2, noise=outliers, integrity=IntegrityParams(enabled=False)
    )["overall"]["pos_error_cm"]
    assert abs(checked - clean) <= 0.2 * clean
    assert unchecked > 1.5 * clean


def test_evaluate_policy_accepts_the_baseline():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from softarm_gym.control.classical import RandomPolicy

    env = Monitor(gym.make("SoftArm-Reach-v0", target=target_pose("C")))
    classical, _ = evaluate_policy(ClassicalPolicy(env), env, n_eval_episodes=2)
    rand, _ = evaluate_policy(RandomPolicy(env), env, n_eval_episodes=2)
    assert np.isfinite(classical) and classical > 0.3 * rand  # rewards are negative: a third of the cost


def test_batched_predict_matches_single():
    env = gym.make("SoftArm-Reach-v0")
    obs, _ = env.reset(seed=3)
    single = ClassicalPolicy(env).predict(obs)[0]
    batch = ClassicalPolicy(env).predict(np.stack([obs, obs]))[0]
    np.testing.assert_allclose(batch[0], single, atol=1e-6)
    np.testing.assert_allclose(batch[1], single, atol=1e-6)


def test_random_suite_baseline_far_better_than_random(tmp_path):
    classical = run_suite(classical_spec(), parts=("random_reach", "random_path"), quick=True)
    rand = run_suite(random_spec(), parts=("random_reach", "random_path"), quick=True)
    c, r = classical.summary(), rand.summary()
    assert c["random_reach_success"] >= 0.9 and r["random_reach_success"] <= 0.1
    assert c["random_reach_pos_cm"] < 0.2 * r["random_reach_pos_cm"]
    assert c["random_path_pos_cm"] < 0.2 * r["random_path_pos_cm"]
    classical.to_json(tmp_path / "c.json")
    classical.to_csv(tmp_path / "c.csv")
    again = BenchmarkResult.from_json(tmp_path / "c.json")
    assert again.summary() == pytest.approx(c)
    assert "seed" in (tmp_path / "c.csv").read_text().splitlines()[0]


@pytest.mark.slow
def test_full_suite_acceptance():
    result = run_suite(classical_spec())
    s = result.summary()
    assert s["p2p_pos_error_cm"] <= 0.71 and s["p2p_rot_error_deg"] <= 1.1
    assert s["p2p_max_trial_pos_error_cm"] < 2.0
    assert s["lpath_closest_to_C_cm"] < 1.0 and s["lpath_final_to_B_cm"] < 1.0
    assert s["fig10_rms"] <= 1.0 and s["fig11_zero_crossing_spike"] <= 3.0
    assert s["random_reach_success"] >= 0.9
