"""The probes of the classical controller's late window (``train/classical_integral.py``): each variant does
what its docstring says, on the real env, for a few steps (the probes' figures are in docs/leaderboard.md)."""

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np

import softarm_gym  # noqa: F401
from softarm_gym.control.classical import ClassicalPolicy

REPO = Path(__file__).resolve().parents[1]


def _probe(name: str = "classical_integral"):
    spec = importlib.util.spec_from_file_location(name, REPO / "train" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _env():
    return gym.make("SoftArm-Reach-v0", max_episode_steps=200, control_mode="curvature")


def test_the_dither_is_a_square_wave_on_the_classical_set_points_in_opposite_phase_along_the_arm():
    probe = _probe()
    dithered_env, plain_env = _env(), _env()
    dithered, plain = probe.Dithered(dithered_env, 1.0, 2), ClassicalPolicy(plain_env)
    obs, _ = dithered_env.reset(seed=3)
    plain_obs, _ = plain_env.reset(seed=3)
    assert np.array_equal(obs, plain_obs)
    limit = dithered_env.unwrapped.curvature_limit
    for step in range(8):
        start = np.array([step == 0])
        action, _ = dithered.predict(obs, start)
        reference, _ = plain.predict(obs, episode_start=start)  # the classical action for the same observation
        sign = 1.0 if (step // 2) % 2 == 0 else -1.0
        expected = np.clip(reference + sign * np.array([1, -1, 1, -1, 1, -1]) / limit, -1, 1)
        np.testing.assert_allclose(action, expected, rtol=0, atol=1e-6)
        obs, *_ = dithered_env.step(action)


def test_a_fading_dither_holds_its_amplitude_then_falls_linearly_to_zero():
    probe = _probe()
    env, held_env, plain_env = _env(), _env(), _env()
    period = env.unwrapped.backend.control_period
    faded, held = probe.Dithered(env, 1.0, 2, (2 * period, 6 * period)), probe.Dithered(held_env, 1.0, 2)
    plain = ClassicalPolicy(plain_env)
    obs, _ = env.reset(seed=3)
    for other in (held_env, plain_env):  # the same arm and target: each policy reads the observations of `env`
        assert np.array_equal(other.reset(seed=3)[0], obs)
    for step in range(9):
        start = np.array([step == 0])
        action, _ = faded.predict(obs, start)
        reference, _ = plain.predict(obs, episode_start=start)
        full, _ = held.predict(obs, start)
        scale = float(np.clip((6 - step) / 4, 0, 1))  # 1 until step 2, then down to 0 at step 6
        np.testing.assert_allclose(action - reference, scale * (full - reference), rtol=0, atol=1e-6)
        obs, *_ = env.step(action)
    assert np.allclose(action, reference, atol=1e-6)  # faded out: the classical controller's own action


def test_the_error_budget_removes_one_effect_from_the_same_arms():
    budget = _probe("classical_error_budget")
    name, drawn = budget.run("as drawn", quick=True)
    _, exact = budget.run("exact markers and frame", quick=True)
    assert name == "as drawn" and len(drawn["true 10th"]) == len(exact["true 10th"]) == 8  # 2 arms x 4 targets
    # With exact markers and frame the mocap sees the true tip (but for its noise): measured and true errors agree.
    np.testing.assert_allclose(exact["true 10th"], exact["measured 10th"], atol=0.05)
    assert not np.allclose(drawn["true 10th"], drawn["measured 10th"], atol=0.05)  # registered arms differ


def test_the_frame_bias_is_what_alg_1_reads_on_a_straight_arm_in_a_rotated_frame():
    from softarm_gym import kinematics as kin

    budget = _probe("classical_error_budget")
    length, n, angle = 0.033, 6, np.deg2rad(0.7)
    straight = np.column_stack([np.zeros(n + 1), length * np.arange(n + 1)])  # along the base angle, pi/2
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    shifted = straight @ rotation.T + np.array([4e-4, -3e-4])  # the frame's shift changes no chord
    np.testing.assert_allclose(kin.curvatures_from_markers(shifted)[0], budget.frame_bias(angle, length, n), atol=1e-9)


def test_the_frame_estimate_through_the_backend_finds_a_rotated_frame():
    from dataclasses import replace

    from softarm_gym.evaluation import headline
    from softarm_gym.evaluation.classical_eval import CALIBRATION_SEED

    budget = _probe("classical_error_budget")
    arm = headline.cases("tuning", quick=True)[0][0]  # a rig-grade arm as drawn: friction, hysteresis, markers
    for angle in (np.deg2rad(0.6), np.deg2rad(-0.3)):
        env = gym.make("SoftArm-Reach-v0", control_mode="curvature", realism="rig",
                       rig_instance=replace(arm, mocap_angle=angle))  # fmt: skip
        ClassicalPolicy(env)  # calibrates at the next reset, as the probe's arms do
        env.reset(seed=CALIBRATION_SEED)
        assert abs(budget.estimated_rotation(env) - angle) < np.deg2rad(0.15)  # the model's frame: up to 0.74 deg
        env.close()


def test_the_re_solve_waits_for_a_settled_arm_then_jumps_once_a_gap():
    probe = _probe()
    env = _env()
    agent = probe.ResolveWhenSettled(env, 3e-4, 0.3)
    layout = env.unwrapped.obs_layout
    obs, _ = env.reset(seed=0)
    obs = obs.copy()
    task = layout["task"].start
    obs[task + 4 : task + 6] = (0.005, 0.0)  # a still tip 5 mm short of the target in x
    offsets = []
    for step in range(probe.STILL_STEPS + probe.RESOLVE_GAP):
        agent.predict(obs, np.array([step == 0]))
        obs[layout["curvatures"]] = agent.set_points  # every segment at its set-point: settled
        offsets.append(agent.offset.copy())
    still = probe.STILL_STEPS
    assert not np.any(offsets[still - 2])  # not before the tip has been still for 0.5 s
    np.testing.assert_allclose(offsets[still - 1], [0.005, 0.0], atol=1e-7)  # then one jump by the error
    np.testing.assert_allclose(offsets[still - 1 + probe.RESOLVE_GAP - 1], [0.005, 0.0], atol=1e-7)
    agent.predict(obs, np.array([False]))  # a gap later, the next
    np.testing.assert_allclose(agent.offset, [0.01, 0.0], atol=1e-7)


def test_the_re_solve_is_the_classical_controller_until_its_first_jump():
    """Episode for episode the classical controller's actions to the bit, until a settled error above 1 mm moves
    the goal (seed 1, ideal arm: at 5.2 s, 1.2 mm off)."""
    probe = _probe()
    probe_env, plain_env = _env(), _env()
    agent, plain = probe.ResolveWhenSettled(probe_env, 6e-4, 1.0), ClassicalPolicy(plain_env)
    obs, _ = probe_env.reset(seed=1)
    plain_obs, _ = plain_env.reset(seed=1)
    task = probe_env.unwrapped.obs_layout["task"]
    for step in range(200):
        start = np.array([step == 0])
        error = float(np.hypot(*obs[task][4:6]))
        action, _ = agent.predict(obs, start)
        reference, _ = plain.predict(plain_obs, episode_start=start)
        if np.any(agent.offset):
            assert error > probe.RESOLVE_ABOVE_M and not np.array_equal(action, reference)
            break
        assert np.array_equal(action, reference)
        obs, *_ = probe_env.step(action)
        plain_obs, *_ = plain_env.step(reference)
    else:
        raise AssertionError("no jump in 200 steps")
    assert step > probe.STILL_STEPS  # not before the arm could have settled


def test_the_split_table_pairs_each_variant_with_the_first_on_the_same_cases():
    probe = _probe()
    plain, dither = ("integral", 0.0, 0.01), ("dither", 1.0, 2)
    errors = {"true 6th": [1.0, 2.0, 3.0], "true 10th": [0.5, 0.5, 0.5]}
    lower = {"true 6th": [1.0, 1.0, 3.0], "true 10th": [0.4, 0.3, 0.5]}
    results = {("heldout", plain): errors, ("heldout", dither): lower}
    rows = probe.split_table(results, [plain, dither], ["heldout"]).splitlines()
    zero = "+0.000 [+0.000, +0.000]"
    assert rows[2] == f"| heldout | integral, 0 1/s | 3 | 2.000 | 0.500 | {zero} | {zero} |"
    assert rows[3].startswith("| heldout | dither, 1 1/m every 2 steps | 3 | 1.667 | 0.400 | -0.333 [-1.000, +0.000] |")
    assert "-0.100 [-0.200, +0.000]" in rows[3]


def test_the_late_error_splits_along_and_across_the_tips_last_motion():
    late = _probe("classical_late_error")
    errors, motions = np.array([[2.0, 0.0], [0.0, -1.0], [3.0, 4.0]]), np.array([[5.0, 0.0], [0.0, 2.0], [-1.0, 0.0]])
    along, across = late.along_and_across(errors, motions)
    np.testing.assert_allclose(along, [2.0, -1.0, -3.0])  # ahead, behind, behind
    np.testing.assert_allclose(np.hypot(along, across), np.hypot(*errors.T))
    targets, errors, per_arm, motions = late.late_errors(quick=True)
    assert targets.shape == (8, 3) and errors.shape == motions.shape == (8, 2) and per_arm == 4
    assert np.isfinite(errors).all() and (np.linalg.norm(motions, axis=1) > 0).all()
