"""The tuned classical stack: its gains file (validated on load, naming the file and the field), the stack
ClassicalPolicy runs by default, that it beats the stack before it on rig-grade arms it was not tuned on,
and the tuning command from the wheel's module with a tiny budget."""

import json
import math
import subprocess
import sys
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.control.gains import DEFAULT_GAINS_FILE, FORMAT, ClassicalGains
from softarm_gym.realism import draw_instance


def _write(path, **changes):
    data = json.loads(DEFAULT_GAINS_FILE.read_text())
    data.update(changes)
    path.write_text(json.dumps(data))  # NaN as Python writes it
    return path


def test_the_shipped_gains_load_and_say_how_they_were_made():
    gains = ClassicalGains.load()
    assert gains.n_segments == 6 and gains.bias_time_constant < 3.0  # the markers correct the map faster
    assert "training_arms" in gains.provenance and "command" in gains.provenance


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"kp": math.nan}, r"kp must be a positive finite number, got nan"),
        ({"settled_band": -1.0}, r"settled_band must be a positive finite number"),
        ({"colour": "red"}, r"unknown field\(s\) \['colour'\]"),
        ({"format": "other/1"}, "format must be"),
    ],
)
def test_a_bad_gains_file_names_the_file_and_the_field(tmp_path, changes, message):
    path = _write(tmp_path / "gains.json", **changes)
    with pytest.raises(ValueError, match=message) as err:
        ClassicalGains.load(path)
    assert str(path) in str(err.value)


def test_a_missing_gains_file_or_one_for_another_arm_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"classical gains file not found: .*nope\.json"):
        ClassicalGains.load(tmp_path / "nope.json")
    other = _write(tmp_path / "other.json", stroke=0.04)
    with pytest.raises(ValueError, match=r"other\.json is for 6 segments of 0\.033 m and a 0\.04 m stroke"):
        gym.make("SoftArm-Reach-v0", segment_control="tuned", gains=other)


def test_classical_policy_runs_the_tuned_stack_and_keeps_the_papers():
    env = gym.make("SoftArm-Reach-v0").unwrapped
    ClassicalPolicy(env)
    gains = ClassicalGains.load()
    assert env.segment_control_mode == "tuned"
    assert env.estimator.params.bias_time_constant == gains.bias_time_constant
    assert (env.segment_control.gains.kp, env.segment_control.gains.ki) == (gains.kp, gains.ki)
    kept = gym.make("SoftArm-Reach-v0").unwrapped
    ClassicalPolicy(kept, stack="env")
    assert kept.segment_control_mode == "default"
    paper = gym.make("SoftArm-Reach-v0", segment_control="paper").unwrapped
    ClassicalPolicy(paper)
    assert paper.segment_control_mode == "paper"
    with pytest.raises(ValueError, match="stack must be 'tuned' or 'env'"):
        ClassicalPolicy(env, stack="best")


def _errors(arm, seed, steps, stack="tuned", mode="curvature", offset=0.0):
    """True tip error (cm) at every step of one episode from rest: the classical stack driving ``mode``, with a
    constant ``offset`` added to every action (``arm`` None: the ideal arm)."""
    rig = {} if arm is None else {"realism": "rig", "rig_instance": arm}
    env = gym.make("SoftArm-Reach-v0", control_mode=mode, max_episode_steps=steps, **rig)
    policy = ClassicalPolicy(env, stack=stack)
    obs, _ = env.reset(seed=seed)
    errors = []
    for step in range(steps):
        action = policy.predict(obs, episode_start=np.array([step == 0]))[0]
        obs, _, _, _, info = env.step(np.clip(action + offset, -1, 1).astype(np.float32))
        errors.append(info["true_pos_error_m"])
    return 100 * np.array(errors)


def _sixth_second_error(stack, arm, seed):
    return float(np.mean(_errors(arm, seed, 120, stack=stack)[100:]))


def test_the_tuned_stack_pushes_through_friction_where_the_default_settles_short():
    """Held-out rig arms (the evaluation's stream, not the tuning's): the markers correct the static map
    within a second, so the arm is not left short of the target where stiction held it."""
    arms = [draw_instance(np.random.default_rng([9001, i]), 1.0) for i in range(2)]
    tuned = [_sixth_second_error("tuned", arm, 70_000 + 100 * i) for i, arm in enumerate(arms)]
    default = [_sixth_second_error("env", arm, 70_000 + 100 * i) for i, arm in enumerate(arms)]
    assert np.mean(tuned) < 0.6 * np.mean(default), (tuned, default)
    assert max(tuned) < max(default), (tuned, default)


def _late_errors(mode, offset, arm=None, seed=5):
    """True tip error (cm) over the 6th and the 10th second (:func:`_errors`)."""
    errors = _errors(arm, seed, 200, mode=mode, offset=offset)
    return float(np.mean(errors[100:120])), float(np.mean(errors[180:200]))


def test_the_outer_pi_rejects_a_constant_offset_on_its_piston_set_points_and_not_on_its_curvature_set_points():
    """What an ungated piston-level residual rests on: the classical stack at the piston level (its own outer PI)
    is the curvature level's to float32, and a constant offset added to its piston set-points is integrated away,
    where the same offset on the curvature set-points moves the target itself."""
    arm = draw_instance(np.random.default_rng([9001, 0]), 1.0)
    assert _late_errors("piston", 0.0, arm) == pytest.approx(_late_errors("curvature", 0.0, arm), abs=1e-5)
    clean = _late_errors("piston", 0.0)
    on_pistons, on_curvatures = _late_errors("piston", 0.05), _late_errors("curvature", 0.05)
    assert on_pistons[1] == pytest.approx(clean[1], abs=2e-3)  # by the 10th second, nothing is left of it
    assert on_curvatures[1] > 1.0 and on_curvatures[1] > 100 * clean[1]


def test_the_tuning_command_runs_resumes_and_writes_a_gains_file(tmp_path):
    cmd = [sys.executable, "-m", "softarm_gym.evaluation.tune_classical", "--quick", "--out", str(tmp_path / "t")]
    first = subprocess.run([*cmd, "--write", str(tmp_path / "g.json")], capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr[-2000:]
    assert len(list((tmp_path / "t" / "points").glob("*.json"))) == 2
    gains = ClassicalGains.load(tmp_path / "g.json")
    assert gains.provenance["training_arms"].startswith("draw_instance(default_rng([22, i])")
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)  # resumes: nothing left to measure
    assert again.returncode == 0 and "<- chosen" in again.stdout
    assert replace(gains, provenance={}).bias_time_constant in (0.6, 3.0)
    assert json.loads((tmp_path / "g.json").read_text())["format"] == FORMAT


def test_the_policies_refuse_a_vector_env_saying_what_to_pass():
    from softarm_gym.policies.learned import SHIPPED_POLICY, LearnedPolicy

    envs = gym.make_vec("SoftArm-Reach-v0", num_envs=2)
    for make in (ClassicalPolicy, lambda env: LearnedPolicy(env, SHIPPED_POLICY)):
        with pytest.raises(TypeError, match=r"drives one softarm env \(gym.make\(id, ...\)\), not a vector env"):
            make(envs)
    envs.close()


def test_the_speed_objective_takes_the_fastest_point_that_keeps_the_10th_second(tmp_path):
    from softarm_gym.evaluation.tune_classical import ACCURACY_POINT, fastest

    def result(pi, late, settle):
        return {"point": {**ACCURACY_POINT, "pi_scale": pi}, "ideal_6th_cm": 0.03, "rig_10th_cm": late,
                "rig_settle_rmst_s": settle}  # fmt: skip

    results = [result(1.0, 0.17, 6.9), result(2.0, 0.175, 6.0), result(3.0, 0.30, 4.0)]
    assert fastest(results, 0.035, 0.01)["point"]["pi_scale"] == 2.0  # 3.0 is faster but loses the 10th second
    assert fastest(results, 0.035, 0.001)["point"] == ACCURACY_POINT  # nothing faster keeps it: the reference
    cmd = [sys.executable, "-m", "softarm_gym.evaluation.tune_classical", "--quick", "--objective", "speed",
           "--out", str(tmp_path / "t"), "--write", str(tmp_path / "speed.json")]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "to 0.25 cm" in out.stdout and "<- chosen" in out.stdout
    assert (
        "least rig restricted mean settling time"
        in ClassicalGains.load(tmp_path / "speed.json").provenance["objective"]
    )
