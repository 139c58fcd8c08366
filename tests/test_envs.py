"""The Gymnasium envs: registration, both checkers, determinism, bad input, settling, rendering, recording."""

import os
import subprocess
import sys
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import softarm_gym
from softarm_gym import kinematics as kin
from softarm_gym.envs.core import CONTROL_MODES
from softarm_gym.params import ArmParams, SensorParams, SystemParams

HEADLESS_NOTICE = "render_mode='human' needs a display"


@pytest.mark.parametrize("env_id", softarm_gym.ENV_IDS)
@pytest.mark.parametrize("mode", CONTROL_MODES)
def test_both_checkers_pass_without_warnings(env_id, mode):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id, control_mode=mode, render_mode="rgb_array")
        gym_check(env.unwrapped)  # includes the render checks and a re-make in every render mode
        sb3_check(env.unwrapped)
        env.close()
    # The only message allowed is the env's own notice that this machine has no display
    # (the checker re-makes the env with render_mode="human").
    others = [str(w.message) for w in caught if HEADLESS_NOTICE not in str(w.message)]
    assert others == []


def test_prefixed_id_imports_and_registers():
    code = "import gymnasium as gym; env = gym.make('softarm_gym:SoftArm-Reach-v0'); env.reset(seed=0); print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ok"


def rollout(env_id, seed, actions, **kwargs):
    env = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info)]
    for a in actions:
        obs, reward, term, trunc, info = env.step(a)
        out.append((obs, reward, info))
    env.close()
    return out


def assert_same(a, b):
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b, strict=False):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
        assert ia.keys() == ib.keys()
        for key in ia:
            if isinstance(ia[key], dict):
                assert ia[key] == ib[key]
            else:
                np.testing.assert_array_equal(ia[key], ib[key])


@pytest.mark.parametrize("env_id", softarm_gym.ENV_IDS)
def test_determinism_and_seed_dependence(env_id):
    rng = np.random.default_rng(0)
    n_act = gym.make(env_id).action_space.shape[0]
    actions = rng.uniform(-1, 1, (30, n_act)).astype(np.float32)
    a = rollout(env_id, 5, actions)
    b = rollout(env_id, 5, actions)
    assert_same(a, b)
    c = rollout(env_id, 6, actions)
    assert not np.array_equal(a[0][0], c[0][0])  # different targets / references


def test_different_seeds_give_different_reach_targets():
    env = gym.make("SoftArm-Reach-v0")
    targets = {tuple(np.round(env.reset(seed=s)[1]["target"], 6)) for s in range(10)}
    assert len(targets) == 10


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_raise(bad):
    env = gym.make("SoftArm-Reach-v0")
    env.reset(seed=0)
    action = np.zeros(6, dtype=np.float32)
    action[2] = bad
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(action)
    env.step(np.zeros(6, dtype=np.float32))  # the env is still usable


def test_wrong_shape_raises():
    env = gym.make("SoftArm-Reach-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(12, dtype=np.float32))


def test_out_of_range_actions_are_clipped():
    big = rollout("SoftArm-Reach-v0", 1, [np.full(6, 5.0, dtype=np.float32)] * 5)
    one = rollout("SoftArm-Reach-v0", 1, [np.full(6, 1.0, dtype=np.float32)] * 5)
    for (ob, _, _), (oo, _, _) in zip(big, one, strict=False):
        np.testing.assert_array_equal(ob, oo)


def test_observations_never_nan_with_heavy_dropouts_and_outliers():
    noise = SensorParams(noise_std=2e-4, dropout_prob=0.3, outlier_prob=0.05)
    env = gym.make("SoftArm-PathTrack-v0", noise=noise)
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        obs, _, _, _, info = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs))
        assert env.observation_space.contains(obs)


def settle(setpoints, seconds, seed=0):
    env = gym.make("SoftArm-Reach-v0", control_mode="curvature", max_episode_steps=10_000)
    env.reset(seed=seed)
    est, true = [], []
    for k in setpoints:
        for _ in range(round(seconds / 0.05)):
            env.step((np.asarray(k) / 35.0).astype(np.float32))
            est.append(env.unwrapped.arm_state.curvatures.copy())
            true.append(env.unwrapped.arm_state.true_curvatures.copy())
    return np.array(est), np.array(true)


@pytest.mark.parametrize(
    "k",
    [
        np.full(6, 20.0),
        np.full(6, -15.0),
        np.array([-20.0, 10.0, -5.0, 25.0, -30.0, 15.0]),
    ],
)
def test_curvature_mode_settles_within_one_per_metre_in_three_seconds(k):
    est, true = settle([k], 4.0)
    after = slice(60, 80)  # 3 s to 4 s
    assert np.max(np.abs(true[after] - k)) < 1.0
    assert np.max(np.abs(est[after].mean(axis=0) - k)) < 1.0  # measured, averaged over the last second


def test_curvature_mode_settles_across_zero():
    est, true = settle([np.full(6, -10.0), np.full(6, 10.0)], 4.0)
    after = slice(80 + 60, 80 + 80)
    assert np.max(np.abs(true[after] - 10.0)) < 1.0
    assert np.max(np.abs(est[after].mean(axis=0) - 10.0)) < 1.0


def test_reward_terms_and_weights():
    env = gym.make("SoftArm-Reach-v0")
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(6, dtype=np.float32))
    assert set(info["reward_terms"]) == {"pos", "rot", "action", "success"}
    assert r == pytest.approx(sum(info["reward_terms"].values()))
    assert {"pos_error_m", "rot_error_rad", "is_success"} <= set(info)
    heavy = gym.make("SoftArm-Reach-v0", reward_pos_weight=3.0)
    heavy.reset(seed=0)
    _, _, _, _, info3 = heavy.step(np.zeros(6, dtype=np.float32))
    assert info3["reward_terms"]["pos"] == pytest.approx(3 * info["reward_terms"]["pos"])
    with pytest.raises(TypeError, match="unknown reward term"):
        gym.make("SoftArm-Reach-v0", reward_speed_weight=1.0)


def test_divergence_terminates_with_flag_and_finite_observation():
    arm = replace(ArmParams(), segment_mass=1e-7, material_damping=0.0, transfer_drag=0.0)
    env = gym.make("SoftArm-Reach-v0", params=SystemParams(arm=arm), control_mode="piston")
    obs, _ = env.reset(seed=0)
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(np.array([-1, 1] * 6, dtype=np.float32))
        if terminated:
            break
    assert terminated and info["diverged"] and "diverged" in info["fault"]
    assert np.all(np.isfinite(obs)) and reward == -100.0


def test_domain_randomization_changes_dynamics_and_is_seeded():
    def final_curvature(seed, spread):
        env = gym.make("SoftArm-Reach-v0", control_mode="piston", randomize=spread, noise="noise_free")
        env.reset(seed=seed)
        for _ in range(60):
            env.step(np.array([-1, 1] * 6, dtype=np.float32))
        return env.unwrapped.arm_state.true_curvatures

    nominal = final_curvature(0, 0.0)
    np.testing.assert_allclose(nominal, 35.0, atol=1.0)
    a, b = final_curvature(1, 0.2), final_curvature(2, 0.2)
    assert np.max(np.abs(a - nominal)) > 1.0 and np.max(np.abs(a - b)) > 0.5
    np.testing.assert_array_equal(a, final_curvature(1, 0.2))


def camera_pixel(xy, width, height, cam_pos=(0.0, 0.09, 0.29), fovy=45.0, z=0.0105):
    """Pinhole projection for the scene's top-down camera (looking along -z, image up = +y) of a point at
    height ``z`` (default: the top of a marker sphere, what the camera sees)."""
    f = (height / 2) / np.tan(np.deg2rad(fovy) / 2)
    depth = cam_pos[2] - z
    col = width / 2 + f * (xy[0] - cam_pos[0]) / depth
    row = height / 2 - f * (xy[1] - cam_pos[1]) / depth
    return round(row), round(col)


def test_rendered_frame_shows_the_arm_where_fk_says():
    env = gym.make("SoftArm-Reach-v0", render_mode="rgb_array", control_mode="curvature", noise="noise_free")
    env.reset(seed=0)
    k = np.array([20.0, 20.0, -10.0, -10.0, 15.0, 15.0])
    for _ in range(80):
        env.step((k / 35).astype(np.float32))
    frame = env.render()
    assert frame.shape == (256, 512, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # not blank
    markers = kin.marker_positions(env.unwrapped.arm_state.true_curvatures, 0.033)
    background = np.array([235, 235, 230])
    for xy in markers[1:]:
        r, c = camera_pixel(xy, 512, 256)
        pixel = frame[r, c].astype(float)
        assert np.linalg.norm(pixel - background) > 60, (xy, pixel)  # arm or marker there
        assert pixel[2] > pixel[0]  # the blue marker disc
    far = camera_pixel(-markers[-1] * [1, 0] + [0.0, -0.02], 512, 256)  # below the base: empty table
    assert np.linalg.norm(frame[far].astype(float) - background) < 40
    # the workspace fills the frame: the arm's reach (0.198 m up, +-0.198 m across) is inside it, with little table
    top, left = camera_pixel((-0.198, 0.198), 512, 256, z=0.0)
    bottom, right = camera_pixel((0.198, 0.0), 512, 256, z=0.0)
    assert 0 <= top < 20 and 0 <= left < 50 and 256 - 40 < bottom < 256 and 512 - 50 < right < 512


def test_rerun_recording_reads_back(tmp_path):
    from rerun.chunk import RrdReader

    from softarm_gym.envs.recording import RerunRecorder

    path = tmp_path / "episode.rrd"
    env = RerunRecorder(gym.make("SoftArm-Reach-v0"), path=str(path))
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    env.close()
    rows: dict[str, int] = {}
    for chunk in RrdReader(str(path)).stream():
        rows[str(chunk.entity_path)] = rows.get(str(chunk.entity_path), 0) + chunk.num_rows
    for entity in (
        "/arm/backbone",
        "/arm/markers",
        "/arm/target",
        "/curvature/seg0/estimate",
        "/curvature/seg5/setpoint",
        "/piston/cyl11/position",
        "/pressure/cyl0",
        "/reward/pos",
        "/reward/total",
        "/error/position_mm",
    ):
        assert entity in rows, sorted(rows)
    assert rows["/arm/markers"] == 11 and rows["/reward/total"] == 10


def test_grouped_options_are_the_keywords_they_stand_for():
    from softarm_gym.control.stack import StackOptions
    from softarm_gym.envs.options import EnvOptions

    def run(**kwargs):
        env = gym.make("SoftArm-Reach-v0", **kwargs)
        obs = [env.reset(seed=4)[0]]
        obs += [env.step(np.full(env.action_space.shape, 0.3, np.float32))[0] for _ in range(5)]
        return np.array(obs)

    flat = run(control_mode="piston", curvature_limit=30.0, segment_control="paper", noise="noise_free")
    grouped = run(
        options=EnvOptions(control_mode="piston", curvature_limit=30.0),
        stack=StackOptions(segment_control="paper"),
        noise="noise_free",
    )
    np.testing.assert_array_equal(flat, grouped)
    assert gym.make("SoftArm-Reach-v0").unwrapped.options == EnvOptions(control_mode="curvature")
    with pytest.raises(ValueError, match=r"give options= or its keywords \['width'\], not both"):
        gym.make("SoftArm-Reach-v0", options=EnvOptions(), width=64)
    with pytest.raises(TypeError, match="stack must be a StackOptions"):
        gym.make("SoftArm-Reach-v0", stack={"segment_control": "paper"})
    with pytest.raises(TypeError, match="unexpected keyword argument 'colour'"):
        gym.make("SoftArm-Reach-v0", colour="red")


def test_error_integral_is_the_running_sum_of_the_task_error_times_the_period():
    """Against the closed form: after k steps the part is sum_i period * (dx, dy, dtheta)_i, zero at reset; the
    rest of the observation is the plain env's, step for step; the vector env observes the same."""
    env = gym.make("SoftArm-Reach-Medium-Rig-v1", error_integral=True)
    plain = gym.make("SoftArm-Reach-Medium-Rig-v1")
    layout = env.unwrapped.obs_layout
    assert env.observation_space.shape[0] == plain.observation_space.shape[0] + 3
    obs, _ = env.reset(seed=3)
    ref, _ = plain.reset(seed=3)
    assert np.all(obs[layout["error_integral"]] == 0) and np.array_equal(obs[: ref.shape[0]], ref)
    total, rng = np.zeros(3), np.random.default_rng(0)
    for _ in range(30):
        action = rng.uniform(-1, 1, 6).astype(np.float32)
        obs, *_ = env.step(action)
        ref, *_ = plain.step(action)
        assert np.array_equal(obs[: ref.shape[0]], ref)
        total += 0.05 * ref[layout["task"]][4:7].astype(np.float64)
        np.testing.assert_allclose(obs[layout["error_integral"]], total, rtol=1e-5, atol=1e-7)
    obs, _ = env.reset(seed=4)
    assert np.all(obs[layout["error_integral"]] == 0)
    vec = gym.make_vec("SoftArm-Reach-Medium-Rig-v1", num_envs=2, error_integral=True)
    assert vec.single_observation_space.shape == env.observation_space.shape
    vec.close()


def test_error_integral_needs_a_task_with_an_error():
    with pytest.raises(ValueError, match="error_integral needs a task with error features"):
        gym.make("SoftArm-Curvature-v0", error_integral=True)
    with pytest.raises(TypeError, match="error_integral must be True or False"):
        gym.make("SoftArm-Reach-v0", error_integral=1)


_HEADLESS = """
import os, sys
if sys.argv[1] == "mujoco-first":
    import mujoco  # noqa: F401  (loaded before softarm_gym: too late to choose a backend)
import gymnasium as gym
import softarm_gym  # noqa: F401
env = gym.make("SoftArm-Reach-v0", render_mode="rgb_array")
env.reset(seed=0)
for _ in range(2):  # the second call once aborted the interpreter
    try:
        frame = env.render()
        print("frame", frame.shape, os.environ.get("MUJOCO_GL"))
    except RuntimeError as error:
        print("error", error)
"""


@pytest.mark.parametrize("order", ["softarm-first", "mujoco-first"])
def test_rendering_needs_no_setting_without_a_display(order):
    """No DISPLAY, no MUJOCO_GL: importing softarm_gym picks EGL and frames render; where mujoco was loaded
    first, each render says in one line what to set, and the interpreter lives on."""
    env = {
        k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")
    }
    out = subprocess.run([sys.executable, "-c", _HEADLESS, order], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    if order == "softarm-first":
        assert lines == ["frame (256, 512, 3) egl"] * 2
    else:
        assert len(lines) == 2 and all(line.startswith("error MuJoCo could not render") for line in lines)
        assert "set MUJOCO_GL=egl" in lines[0]


def test_the_gymnasium_checker_passes_its_render_test_headless():
    code = (
        "import gymnasium as gym, softarm_gym\n"
        "from gymnasium.utils.env_checker import check_env\n"
        "check_env(gym.make('SoftArm-Reach-v0', render_mode='rgb_array').unwrapped)\n"
        "print('ok')"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-3000:]
