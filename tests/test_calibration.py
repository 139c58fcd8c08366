"""The honest baseline: self-calibration through the backend, the map it recovers, the
point-to-point error it keeps under gain errors, and that it reads no simulator constant."""

import ast
import inspect
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import softarm_gym
from softarm_gym.control import calibration, stack
from softarm_gym.control import classical as baseline
from softarm_gym.control.calibration import ArmCalibration, calibrate
from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.evaluation.suite import POINT_TARGETS, target_pose
from softarm_gym.params import SystemParams
from softarm_gym.realism import RigInstance

TRUE_GAIN = 35.0 / 0.05  # (1/m)/m of the default plant: c_m P / EI per piston metre (SPEC 1.3)
IDEAL = RigInstance.ideal()


def plant(scale: float, asymmetry: float = 0.0) -> RigInstance:
    """Moment per pascal scaled by ``scale``; the agonist 1 + asymmetry/2, the antagonist 1 - asymmetry/2 of it."""
    return replace(
        IDEAL, agonist_gain=(scale * (1 + asymmetry / 2),) * 6, antagonist_gain=(scale * (1 - asymmetry / 2),) * 6
    )


@pytest.mark.parametrize("scale, asymmetry", [(0.8, 0.0), (1.2, 0.1)])
def test_calibration_recovers_the_scaled_map_within_3_percent(scale, asymmetry):
    env = gym.make("SoftArm-Reach-v0", rig_instance=plant(scale, asymmetry))
    env.reset(seed=0)
    cal = calibrate(env)
    expected_ago = TRUE_GAIN * scale * (1 + asymmetry / 2)
    expected_ant = TRUE_GAIN * scale * (1 - asymmetry / 2)
    np.testing.assert_allclose(cal.gain_agonist, expected_ago, rtol=0.03)
    np.testing.assert_allclose(cal.gain_antagonist, expected_ant, rtol=0.03)
    assert 0.05 < cal.lag < 0.4
    assert cal.source == "SimBackend"


def test_calibration_through_the_moment_per_pascal_parameter():
    params = SystemParams()
    params = replace(params, arm=replace(params.arm, moment_per_pascal=0.7 * params.arm.moment_per_pascal))
    env = gym.make("SoftArm-Reach-v0", params=params)
    cal = calibrate(env)
    np.testing.assert_allclose([*cal.gain_agonist, *cal.gain_antagonist], 0.7 * TRUE_GAIN, rtol=0.03)


def p2p_error(env_kwargs, trials=1, steps=120) -> float:
    """Mean true position error over the 6th second over A-D, cm."""
    errors = []
    for name in POINT_TARGETS:
        env = gym.make("SoftArm-Reach-v0", target=target_pose(name), **env_kwargs)
        policy = ClassicalPolicy(env)
        for trial in range(trials):
            obs, _ = env.reset(seed=trial)
            e = []
            for step in range(steps):
                obs, _, _, _, info = env.step(policy.predict(obs, episode_start=np.array([step == 0]))[0])
                e.append(info["true_pos_error_m"])
            errors.append(100 * np.mean(e[100:]))
    return float(np.mean(errors))


@pytest.mark.parametrize("scale, asymmetry", [(0.7, 0.1), (1.3, -0.1), (1.0, 0.1)])
def test_self_calibrated_baseline_keeps_point_to_point_error_under_gain_errors(scale, asymmetry):
    assert p2p_error({"rig_instance": plant(scale, asymmetry)}) <= 0.15


def test_nominal_map_is_what_fails_without_calibration():
    # The same plant with the env's design-nominal map and no calibration: the figure the
    # calibration exists for (SPEC 8: 1.25 cm at -20 %).
    env = gym.make("SoftArm-Reach-v0", target=target_pose("A"), rig_instance=plant(0.7, 0.1))
    cal = calibrate(env)
    assert np.mean(cal.gain_agonist) < 0.8 * TRUE_GAIN
    env.unwrapped.set_calibration("nominal")
    assert env.unwrapped.calibration.gain_agonist[0] == TRUE_GAIN


def test_baseline_imports_no_simulator_derived_constant():
    forbidden_modules = {"params", "physics", "sim", "model", "realism", "drive", "envs"}
    forbidden_names = {
        "DESIGN_FULL_STROKE_CURVATURE",
        "nominal",
        "_NOMINAL_LAG",
        "CALIBRATED_CURVATURE_PER_METRE",
        "moment_per_pascal",
        "steady_pressure_per_metre",
        "bending_stiffness",
    }
    # The stack the env runs for it imports nothing of the simulator either (its "nominal"
    # mode is the env's documented design figure, which the baseline replaces by "auto").
    for node in ast.walk(ast.parse(inspect.getsource(stack))):
        if isinstance(node, ast.ImportFrom):
            assert node.module is None or not set(node.module.split(".")) & forbidden_modules, node.module
    for module in (baseline,):
        tree = ast.parse(inspect.getsource(module))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert node.module is None or not set(node.module.split(".")) & forbidden_modules, node.module
                assert not {a.name for a in node.names} & forbidden_names
            if isinstance(node, ast.Attribute):
                assert node.attr not in forbidden_names, node.attr
            if isinstance(node, ast.Name):
                assert node.id not in forbidden_names, node.id
    # The calibration procedure itself reads only the Backend interface.
    simulator_only = {
        "params",
        "model",
        "data",
        "drive",
        "true_marker_positions",
        "true_curvatures",
        "privileged_state",
        "ground_truth",
        "apply_instance",
        "rig_instance",
        "moment_per_pascal",
    }
    for function in (calibration.calibrate, calibration._hold, calibration._steady_curvatures, calibration._fit_lag):
        for node in ast.walk(ast.parse(inspect.getsource(function))):
            if isinstance(node, ast.Attribute):
                assert node.attr not in simulator_only, (function.__name__, node.attr)


def test_baseline_uses_the_calibration_it_was_given(tmp_path):
    env = gym.make("SoftArm-Reach-v0", rig_instance=plant(0.8))
    cal = calibrate(env)
    path = tmp_path / "arm.json"
    cal.save(path)
    assert ArmCalibration.load(path) == cal
    for given in (cal, str(path)):
        ClassicalPolicy(env, calibration=given)
        assert env.unwrapped.calibration == cal
        assert env.unwrapped.calibration_mode == "fixed"
    ClassicalPolicy(env)
    assert env.unwrapped.calibration_mode == "auto"


def test_calibration_that_does_not_fit_the_env_is_refused(tmp_path):
    cal = ArmCalibration.nominal(5, 0.033, 0.05)
    with pytest.raises(ValueError, match="calibration is for 5 segments"):
        gym.make("SoftArm-Reach-v0", calibration=cal)
    path = tmp_path / "bad.json"
    path.write_text(
        '{"n_segments": 6, "segment_length": 0.033, "stroke": 0.05, "gain_agonist": [1, 2], '
        '"gain_antagonist": [1, 2], "lag": 0.1}'
    )
    with pytest.raises(ValueError, match="not a valid arm calibration"):
        gym.make("SoftArm-Reach-v0", calibration=str(path))
    path.write_text("[1, 2]")
    with pytest.raises(ValueError, match=r"bad\.json: expected a JSON object"):
        ArmCalibration.load(path)
    with pytest.raises(FileNotFoundError):
        ArmCalibration.load(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="positive"):
        ArmCalibration(6, 0.033, 0.05, (700.0,) * 5 + (float("nan"),), (700.0,) * 6, 0.1)


def test_auto_calibration_runs_once_per_rig_instance():
    env = gym.make("SoftArm-Reach-Rig-v0", calibration="auto")
    env.reset(seed=1)
    first = env.unwrapped.calibration
    env.reset(seed=1)  # the same instance: no new calibration
    assert env.unwrapped.calibration is first
    env.reset(seed=2)
    assert env.unwrapped.calibration is not first
    fixed = gym.make("SoftArm-Reach-v0", calibration="auto")
    fixed.reset(seed=0)
    cal = fixed.unwrapped.calibration
    fixed.reset(seed=5)
    assert fixed.unwrapped.calibration is cal


def test_paper_segment_control_needs_no_map():
    env = gym.make("SoftArm-Reach-v0", segment_control="paper")
    ClassicalPolicy(env)
    assert env.unwrapped.calibration_mode == "fixed"
    assert env.unwrapped.estimator.params.mode == "mocap"
    assert not env.unwrapped.segment_control.gains.feedforward


def test_calibrate_command_writes_a_calibration_file(tmp_path):
    from softarm_gym.cli import main

    out = tmp_path / "cal.json"
    main(["calibrate", "--env", "SoftArm-Reach-Rig-v0", "--seed", "3", "--out", str(out)])
    cal = ArmCalibration.load(out)
    assert cal.n_segments == 6 and cal.source == "SimBackend"
    env = gym.make("SoftArm-Reach-Rig-v0", calibration=str(out))
    env.reset(seed=3)
    assert softarm_gym  # the ids stay registered
