"""The two extension points, used from outside the package: a new task (one class and one
registration call) and a new backend (the Backend interface alone)."""

import json
import math
from dataclasses import dataclass, field, replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import softarm_gym
import softarm_gym.learning
from softarm_gym.backend import Backend, BatchedBackend, Measurement, PeriodBatch, SequentialBatch
from softarm_gym.physics.sim import SimBackend
from softarm_gym.realism import RealismRanges, RigInstance, nonideality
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
    assert drawn.render().shape == (256, 512, 3)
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


class BatchedChainBackend(PlanarChainBackend, BatchedBackend):
    """The same arm with the batching capability: its batch steps every arm in one numpy call, as a
    batched GPU simulator would run one kernel. ``batches`` counts the shared runs."""

    batches = 0

    @classmethod
    def batch(cls, backends, num_threads):
        return _ChainBatch(list(backends))


class _ChainBatch(PeriodBatch):
    def __init__(self, backends):
        self.backends, self.stepping = backends, []

    def begin(self, arm):
        self.stepping.append(arm)

    def run(self):
        arms = [self.backends[i] for i in self.stepping]
        k = np.array([b.k for b in arms])
        drive = np.array([35.0 * (b.pistons[1::2] - b.pistons[0::2]) / b.stroke for b in arms])
        k += (drive - k) * (1 - math.exp(-PlanarChainBackend.control_period / 0.2))
        for b, row in zip(arms, k, strict=True):
            b.k, b.time = row, b.time + b.control_period
        self.stepping = []
        BatchedChainBackend.batches += 1

    def end(self, arm):
        return self.backends[arm]._measure()


def test_the_vector_env_runs_a_backend_defined_outside_the_package():
    """gym.make_vec on an outside backend: arm by arm (SequentialBatch) without the batching capability,
    one shared run per step with it, and the same numbers as single envs either way."""
    from softarm_gym.envs.vector import SoftArmVectorEnv

    steps, seeds = 15, [3, 4, 5]
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 3, 6)).astype(np.float32)
    singles = []
    for i, seed in enumerate(seeds):
        env = gym.make("SoftArm-Reach-v0", backend=PlanarChainBackend(), control_mode="curvature")
        obs = [env.reset(seed=seed)[0]] + [env.step(actions[t, i])[0] for t in range(steps)]
        singles.append(np.array(obs))
    for kind in (PlanarChainBackend, BatchedChainBackend):
        envs = gym.make_vec("SoftArm-Reach-v0", num_envs=3, backend=kind, control_mode="curvature")
        assert isinstance(envs.unwrapped, SoftArmVectorEnv)
        batch = envs.unwrapped._local._batch
        assert type(batch) is (SequentialBatch if kind is PlanarChainBackend else _ChainBatch)
        before = BatchedChainBackend.batches
        obs = [envs.reset(seed=seeds)[0]] + [envs.step(actions[t])[0] for t in range(steps)]
        np.testing.assert_array_equal(np.array(obs).transpose(1, 0, 2), np.array(singles))
        assert BatchedChainBackend.batches - before == (steps if kind is BatchedChainBackend else 0)
        envs.close()
    with pytest.raises(ValueError, match="backend of its own"):
        gym.make_vec("SoftArm-Reach-v0", num_envs=2, backend=PlanarChainBackend())
    with pytest.raises(TypeError, match="not a Backend"):
        gym.make("SoftArm-Reach-v0", backend=lambda: object())


def test_another_physics_engine_is_one_batch_class():
    """The batching contract of SimBatch: an engine that steps the shared buffers itself (here plain
    mj_step per arm, standing in for a batched GPU simulator) reuses the drive units, the rig effects,
    the mocap model and the checks, and gives the rollout engine's numbers bit for bit."""
    import mujoco

    from softarm_gym.physics.sim import SimBatch

    full = mujoco.mjtState.mjSTATE_FULLPHYSICS

    class StepBatch(SimBatch):
        def rollout(self):
            io = self.buffers
            for i, model in enumerate(self.models):
                data = mujoco.MjData(model)
                mujoco.mj_setState(model, data, io.initial_state[i], full)
                for t in range(io.control.shape[1]):
                    data.ctrl[:] = io.control[i, t]
                    mujoco.mj_step(model, data)
                    mujoco.mj_getState(model, data, io.states[i, t], full)
                    io.sensordata[i, t] = data.sensordata

    class StepBackend(SimBackend):
        @classmethod
        def batch(cls, backends, num_threads):
            return StepBatch(backends, num_threads)

    def rig_arm():
        return StepBackend(rig_model=True)

    actions = np.random.default_rng(1).uniform(-1, 1, (12, 2, 6)).astype(np.float32)
    runs = []
    for backend, batch in (("sim", SimBatch), (rig_arm, StepBatch)):
        envs = gym.make_vec("SoftArm-Reach-Rig-v0", num_envs=2, backend=backend)
        assert type(envs.unwrapped._local._batch) is batch
        obs = [envs.reset(seed=[7, 8])[0]] + [envs.step(a)[0] for a in actions]
        runs.append(np.array(obs))
        envs.close()
    np.testing.assert_array_equal(runs[0], runs[1])


# --------------------------------------------------------------------- a new learner
class LinearImitation(softarm_gym.learning.Learner):
    """A learner from outside the package, not SB3: ridge regression of the classical controller's
    actions on the observations of a few of its episodes; the policy is a JSON matrix run in numpy."""

    name = "linear_imitation"
    summary = "A linear map fitted to the classical controller's actions"
    budget_unit = "episodes"
    default_budget = 2

    def train(self, request):
        env = gym.make(request.env_id)
        expert = softarm_gym.ClassicalPolicy(env)
        obs_rows, actions = [], []
        for episode in range(request.budget):
            obs, _ = env.reset(seed=request.seed * 1000 + episode)
            for _ in range(40):
                action = expert.predict(obs)[0]
                obs_rows.append(np.append(obs, 1.0))
                actions.append(action)
                obs, *_ = env.step(action)
        x, y = np.array(obs_rows), np.array(actions)
        weights = np.linalg.solve(x.T @ x + 1e-3 * np.eye(x.shape[1]), x.T @ y)
        request.run_dir.mkdir(parents=True)
        (request.run_dir / "weights.json").write_text(json.dumps(weights.tolist()))
        return request.run_dir

    def policy(self, env, run_dir, name):
        weights = np.array(json.loads((run_dir / "weights.json").read_text()))

        class Linear:
            def predict(self, obs, state=None, episode_start=None, deterministic=True):
                return np.clip(np.append(obs, 1.0) @ weights, -1, 1).astype(np.float32), state

        return Linear()


def test_a_learner_defined_outside_the_package_runs_a_leaderboard_cell(tmp_path, monkeypatch):
    from softarm_gym.leaderboard.protocol import Cell, default_budgets, run_cell
    from softarm_gym.leaderboard.scoring import Scoring

    monkeypatch.setattr(softarm_gym.learning, "_REGISTRY", dict(softarm_gym.learning._REGISTRY))
    softarm_gym.learning.register_learner("linear_imitation", LinearImitation)
    assert default_budgets()["linear_imitation"] == 2
    result = run_cell(Cell("linear_imitation", "easy", "ideal", 0, 2), tmp_path, Scoring(2, 1, 1))
    assert (tmp_path / "linear_imitation__easy__ideal__0" / "run" / "weights.json").is_file()
    errors = result["scores"]["targets"]["pos_error_cm"] + result["scores"]["shifted"]["pos_error_cm"]
    assert len(errors) == 3 and all(np.isfinite(errors)), result["scores"]
    with pytest.raises(ValueError, match="already registered"):
        softarm_gym.learning.register_learner("linear_imitation", LinearImitation)
    with pytest.raises(ValueError, match=r"algo must be one of .*linear_imitation.*, got 'nope'"):
        Cell("nope", "easy", "ideal", 0, 1)


# --------------------------------------------------------------------- a new non-ideality
@dataclass(frozen=True)
class ClampInstance(RigInstance):
    """A rig instance with one more non-ideality: the base clamp stiffens the first segment."""

    clamp_stiffening: float = nonideality(0.0, "magnitude", (0.0, 0.5))
    """Extra bending stiffness of segment 0 from the clamp, as a fraction of its own."""


def _clamp_nominal() -> ClampInstance:
    return replace(ClampInstance.from_dict(RealismRanges().nominal.to_dict()), clamp_stiffening=0.2)


@dataclass(frozen=True)
class ClampRanges(RealismRanges):
    nominal: RigInstance = field(default_factory=_clamp_nominal)
    clamp_stiffening: tuple[float, float] = (0.5, 1.5)
    """Factor on the nominal stiffening."""

    def draw_extra(self, rng, width, n_segments, rig):
        low, high = (f * self.nominal.clamp_stiffening for f in self.clamp_stiffening)
        return {"clamp_stiffening": float(rng.uniform(low, high))} if rig else {}


class ClampSim(SimBackend):
    def apply_instance(self, instance):
        super().apply_instance(instance)
        extra = getattr(instance, "clamp_stiffening", 0.0)
        per_segment = self.model.njnt // self.n_segments
        self.model.jnt_stiffness[:per_segment] *= 1.0 + extra


def test_a_non_ideality_is_a_field_a_range_and_its_physics():
    """One file from outside: the instance's field (files, checks and sysid's lists read its metadata), its
    range and draw (from a stream of its own: every other draw, and the env's stream after it, unchanged),
    and where the simulator applies it."""
    from softarm_gym.realism import ArmSource, draw_instance, fields_of

    instance = draw_instance(np.random.default_rng(5), 1.0, ranges=ClampRanges())
    assert isinstance(instance, ClampInstance) and 0.1 <= instance.clamp_stiffening <= 0.3
    assert ClampInstance.from_dict(instance.to_dict()) == instance
    assert "clamp_stiffening" in fields_of(instance, "magnitude")
    with pytest.raises(ValueError, match=r"clamp_stiffening=0\.9 outside \[0, 0\.5\]"):
        ClampRanges().check(replace(instance, clamp_stiffening=0.9))
    plain_rng, clamp_rng = np.random.default_rng(5), np.random.default_rng(5)
    plain = draw_instance(plain_rng, 1.0)
    clamped = draw_instance(clamp_rng, 1.0, ranges=ClampRanges())
    assert {k: v for k, v in clamped.to_dict().items() if k != "clamp_stiffening"} == plain.to_dict()
    assert plain_rng.bit_generator.state == clamp_rng.bit_generator.state

    def env(**kwargs):
        return gym.make("SoftArm-Reach-v0", backend=lambda: ClampSim(rig_model=True), **kwargs).unwrapped

    clamp_env, plain_env = env(arms=ArmSource("rig", ranges=ClampRanges())), env(realism="rig")
    clamp_env.reset(seed=3)
    plain_env.reset(seed=3)
    assert clamp_env.np_random.bit_generator.state == plain_env.np_random.bit_generator.state
    per_segment = clamp_env.backend.model.njnt // 6
    stiffening = clamp_env.backend.model.jnt_stiffness[0] / plain_env.backend.model.jnt_stiffness[0]
    assert stiffening == pytest.approx(1.0 + clamp_env.rig_instance.clamp_stiffening)
    np.testing.assert_array_equal(
        clamp_env.backend.model.jnt_stiffness[per_segment:], plain_env.backend.model.jnt_stiffness[per_segment:]
    )
