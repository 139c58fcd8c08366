"""The two extension points, used from outside the package: a new task (one class and one
registration call) and a new backend (the Backend interface alone)."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import softarm_gym
from softarm_gym.backend import Backend, Measurement
from softarm_gym.tasks import Task
from softarm_gym.tasks.base import Goal


# --------------------------------------------------------------------- a new task
class HoldTask(Task):
    """Hold every segment at one curvature ``level`` (1/m); success after ``hold_time`` within 2 1/m."""

    default_control_mode = "curvature"
    max_episode_steps = 40
    info_keys = ("mean_error",)

    def __init__(self, level: float = 10.0, hold_time: float = 0.5) -> None:
        self.level, self.hold_time = float(level), float(hold_time)
        self.weights = None

    def reset(self, rng, geometry):
        self.reference = np.full(geometry.n_segments, self.level)

    def observation_bounds(self):
        return np.full(len(self.reference), -100.0), np.full(len(self.reference), 100.0)

    def configure(self, geometry):
        super().configure(geometry)
        self.reference = np.full(geometry.n_segments, self.level)

    def evaluate(self, state, action_change):
        error = self.reference - state.curvatures
        mean = float(np.abs(error).mean())
        return (
            error,
            {"hold": -mean / 5.0},
            {"mean_error": mean, "is_success": state.time >= self.hold_time and mean < 2},
        )

    def baseline_goal(self, task_observation):
        return Goal(curvatures=self.reference)


def test_a_task_defined_outside_the_package_registers_in_one_call():
    ids = softarm_gym.register_task("Tests/SoftArm-Hold-v0", HoldTask)
    assert ids == ["Tests/SoftArm-Hold-v0", "Tests/SoftArm-Hold-Rig-v0"]
    assert gym.spec(ids[0]).max_episode_steps == HoldTask.max_episode_steps
    env = gym.make(ids[0], level=12.0, noise="noise_free")
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.task.level == 12.0  # the task's kwargs reach the task, the rest the env

    # the classical baseline drives it through the task's goal; the episode ends at the task's length
    policy = softarm_gym.ClassicalPolicy(env)
    obs, _ = env.reset(seed=0)
    for steps in range(1, 100):  # noqa: B007 - the count is checked after the loop
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        if terminated or truncated:
            break
    assert truncated and steps == HoldTask.max_episode_steps
    assert info["is_success"], info  # the outer PI holds 12 1/m within 2 1/m after 2 s

    # the native vector env and the rig twin come with the registration
    envs = gym.make_vec(ids[0], num_envs=2)
    obs, _ = envs.reset(seed=1)
    assert obs.shape == (2, env.observation_space.shape[0])
    envs.step(np.zeros((2, 6), np.float32))
    envs.close()
    rig = gym.make(ids[1])
    assert rig.unwrapped.realism == "rig"
    rig.close()
    env.close()
    with pytest.raises(ValueError, match="already registered"):
        softarm_gym.register_task("Tests/SoftArm-Hold-v0", HoldTask)
    with pytest.raises(TypeError, match="Task subclass"):
        softarm_gym.register_task("Tests/NotATask-v0", dict)


# --------------------------------------------------------------------- a new backend
class PlanarChainBackend(Backend):
    """A minimal arm: each segment's curvature is a first-order lag (0.2 s) of
    35 1/m x (antagonist - agonist piston fraction); pistons follow their targets at once.
    Markers come from the PCC kinematics. Nothing of the simulator is used."""

    n_segments = 6
    segment_length = 0.033
    base_angle = math.pi / 2
    stroke = 0.05
    control_period = 0.05

    def __init__(self) -> None:
        self.closed = False
        self.stops: list[str] = []

    def reset(self, rng):
        self.k = np.zeros(self.n_segments)
        self.pistons = np.zeros(self.n_cylinders)
        self.time = 0.0
        return self._measure()

    def set_piston_targets(self, targets):
        self.pistons = np.clip(np.asarray(targets, float), 0.0, self.stroke)
        return self.pistons.copy()

    def advance(self):
        drive = 35.0 * (self.pistons[1::2] - self.pistons[0::2]) / self.stroke
        self.k += (drive - self.k) * (1 - math.exp(-self.control_period / 0.2))
        self.time += self.control_period
        return self._measure()

    def _measure(self):
        from softarm_gym import kinematics as kin

        markers = kin.marker_positions(self.k, self.segment_length, self.base_angle)
        return Measurement(self.time, markers, self.pistons.copy(), self.pistons.copy())

    def safe_stop(self, reason):
        self.stops.append(reason)

    def close(self):
        self.closed = True


@pytest.mark.parametrize("env_id", ["SoftArm-Reach-v0", "SoftArm-Curvature-v0"])
def test_the_env_runs_on_a_backend_defined_outside_the_package(env_id):
    backend = PlanarChainBackend()
    # the paper's stack (Alg. 1 from the markers): exact on this noise-free PCC arm
    env = gym.make(env_id, backend=backend, control_mode="curvature", segment_control="paper")
    check_env(env.unwrapped, skip_render_check=True)
    # a backend without a scene is drawn from the estimate; without instances, realism is refused
    drawn = gym.make(env_id, backend=PlanarChainBackend(), render_mode="rgb_array")
    drawn.reset(seed=0)
    assert drawn.render().shape == (256, 256, 3)
    with pytest.raises(ValueError, match="simulation backend"):
        gym.make(env_id, backend=PlanarChainBackend(), realism="rig")

    # the classical baseline closes the loop on it: the estimate is the arm's curvature
    policy = softarm_gym.ClassicalPolicy(env)
    obs, _ = env.reset(seed=0)
    for _ in range(60):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
    assert not terminated
    estimate = obs[env.unwrapped.obs_layout["curvatures"]]
    # at rest on a target exact; following a moving reference within the estimator's smoothing
    assert np.abs(estimate - backend.k).max() < (0.05 if env_id == "SoftArm-Reach-v0" else 1.0)  # 1/m
    if env_id == "SoftArm-Reach-v0":
        assert info["pos_error_m"] < 0.001, info
    else:
        assert info["curvature_error_rms"] < 3.0, info  # references swing +-8 1/m
    env.close()
    assert backend.closed


def test_the_default_stack_calibrates_itself_on_a_backend_defined_outside_the_package():
    backend = PlanarChainBackend()
    env = gym.make("SoftArm-Reach-v0", backend=backend)
    policy = softarm_gym.ClassicalPolicy(env)  # calibrates through the Backend interface alone
    obs, _ = env.reset(seed=0)
    gain = env.unwrapped.calibration.static_map.gain_agonist
    np.testing.assert_allclose(gain, 35.0 / backend.stroke, rtol=0.01)  # 1/m per m of piston
    for _ in range(60):
        obs, _, _, _, info = env.step(policy.predict(obs)[0])
    assert info["pos_error_m"] < 0.015, info
