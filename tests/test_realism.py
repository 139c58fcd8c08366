"""Rig-grade realism: each non-ideality's own behaviour against an independent reference,
the rig instance draws and their validation, and the rig ids through both checkers."""

import math
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import softarm_gym
from softarm_gym.params import SensorParams, SystemParams
from softarm_gym.physics.sim import SimBackend
from softarm_gym.realism import TRANSFERS_PER_FOOT, RealismRanges, RigInstance, draw_instance

IDEAL = RigInstance.ideal()
EI, L = 2.0e-3, 0.033


def rig_backend(instance: RigInstance, **sensor) -> SimBackend:
    backend = SimBackend(
        SystemParams(sensor=SensorParams(**{**vars(SensorParams.noise_free()), **sensor})), rig_model=True
    )
    backend.apply_instance(instance)
    backend.reset(np.random.default_rng(0))
    return backend


def hold(backend: SimBackend, targets, seconds: float):
    backend.set_piston_targets(np.asarray(targets, dtype=float))
    return [backend.advance() for _ in range(round(seconds / backend.control_period))]


def antagonists(x: float) -> np.ndarray:
    t = np.zeros(12)
    t[1::2] = x
    return t


def tip_offset_from_rest(backend: SimBackend) -> float:
    tip = backend.true_marker_positions()[-1]
    return float(math.hypot(tip[0], tip[1] - 6 * L))


# ---------------------------------------------------------------- friction
def test_friction_stick_slip_stops_short_of_rest_by_the_tip_compliance():
    f = 2e-3
    backend = rig_backend(replace(IDEAL, transfer_friction=f, stiction_ratio=1.0))
    hold(backend, antagonists(0.02), 4.0)  # bend all segments to 14 1/m
    hold(backend, antagonists(0.0), 6.0)  # release
    before = backend.true_marker_positions()
    hold(backend, antagonists(0.0), 2.0)
    offset = tip_offset_from_rest(backend)
    # Cantilever (beam theory): a force F at distance a from the base moves the tip by
    # F a^2 (3 l - a) / (6 EI); the feet at the segment ends hold at most their friction.
    arm = 6 * L
    bound = sum(
        f * n * ((m + 1) * L) ** 2 * (3 * arm - (m + 1) * L) / (6 * EI) for m, n in enumerate(TRANSFERS_PER_FOOT)
    )
    assert 0.5 * bound <= offset <= 1.05 * bound
    assert np.max(np.abs(backend.true_marker_positions() - before)) < 5e-5  # stuck: no creep over 2 s

    free = rig_backend(IDEAL)
    hold(free, antagonists(0.02), 4.0)
    hold(free, antagonists(0.0), 8.0)
    assert tip_offset_from_rest(free) < 0.05 * bound


def test_stiction_needs_more_moment_to_break_away_than_kinetic_friction():
    # Ramp the pressure slowly from rest: the arm's tip starts to move later when
    # static friction is 1.5 times the kinetic one.
    breakaway = []
    for ratio in (1.0, 1.5):
        backend = rig_backend(replace(IDEAL, transfer_friction=3e-3, stiction_ratio=ratio))
        for step in range(200):
            backend.set_piston_targets(antagonists(0.004 * step / 200))
            backend.advance()
            if abs(backend.true_marker_positions()[-1, 0]) > 2e-4:
                breakaway.append(step)
                break
    assert len(breakaway) == 2 and breakaway[1] > 1.1 * breakaway[0]


# ---------------------------------------------------------------- elastomer
def test_hysteresis_quasi_static_loop_shows_the_configured_band():
    band = 1.0
    backend = rig_backend(replace(IDEAL, hysteresis=band))
    x = 0.025  # linear map: 17.5 1/m
    hold(backend, antagonists(x), 5.0)
    rising = backend.true_curvatures()
    hold(backend, antagonists(0.045), 5.0)
    hold(backend, antagonists(x), 5.0)
    falling = backend.true_curvatures()
    np.testing.assert_allclose(falling - rising, 2 * band, atol=0.05 * band)
    np.testing.assert_allclose(rising, 700 * x - band, atol=0.1)


def test_creep_under_a_held_pressure_has_the_configured_time_constant():
    tau, fraction = 8.0, 0.1
    backend = rig_backend(replace(IDEAL, creep_fraction=fraction, creep_time=tau))
    backend.set_piston_targets(antagonists(0.03))
    times, curv = [], []
    for _ in range(600):  # 30 s at the held pressure
        times.append(backend.advance().time)
        curv.append(backend.true_curvatures().mean())
    times, curv = np.array(times), np.array(curv)
    final = 700 * 0.03
    late = (times > 4.0) & (times < 20.0)  # after the arm's own 2-3 s settling
    slope = np.polyfit(times[late], np.log(final - curv[late]), 1)[0]
    assert -1 / slope == pytest.approx(tau, rel=0.15)
    assert final - curv[times.searchsorted(4.0)] == pytest.approx(fraction * final * math.exp(-4.0 / tau), rel=0.25)


def test_channel_gains_scale_each_channel_group_separately():
    instance = replace(IDEAL, agonist_gain=(1.1,) * 6, antagonist_gain=(0.9,) * 6)
    backend = rig_backend(instance)
    hold(backend, antagonists(0.02), 5.0)
    np.testing.assert_allclose(backend.true_curvatures(), 0.9 * 700 * 0.02, rtol=0.01)
    hold(backend, np.where(np.arange(12) % 2 == 0, 0.02, 0.0), 6.0)
    np.testing.assert_allclose(backend.true_curvatures(), -1.1 * 700 * 0.02, rtol=0.01)


# ---------------------------------------------------------------- markers
def test_marker_offsets_and_frame_misregistration_are_where_the_mocap_sees_the_markers():
    rng = np.random.default_rng(1)
    offsets = tuple(map(tuple, rng.uniform(-1e-3, 1e-3, (7, 2)).tolist()))
    angle, shift = math.radians(0.8), (0.4e-3, -0.3e-3)
    backend = rig_backend(replace(IDEAL, marker_offsets=offsets, mocap_angle=angle, mocap_offset=shift))
    m = hold(backend, antagonists(0.015), 1.0)[-1]
    true = backend.true_marker_positions()
    tangents = math.pi / 2 + np.concatenate([[0.0], np.cumsum(backend.true_curvatures() * L)])
    placed = true + np.stack(
        [
            np.cos(tangents) * np.array(offsets)[:, 0] - np.sin(tangents) * np.array(offsets)[:, 1],
            np.sin(tangents) * np.array(offsets)[:, 0] + np.cos(tangents) * np.array(offsets)[:, 1],
        ],
        1,
    )
    R = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    np.testing.assert_allclose(m.markers, placed @ R.T + shift, atol=1e-12)


@pytest.mark.parametrize("latency", [1, 2])
def test_latency_delays_the_marker_frames_by_whole_periods(latency):
    delayed = rig_backend(replace(IDEAL, latency=latency))
    prompt = rig_backend(IDEAL)
    frames = []
    for backend in (delayed, prompt):
        backend.set_piston_targets(antagonists(0.03))
        frames.append([backend.advance() for _ in range(10)])
    for i in range(10):
        np.testing.assert_array_equal(frames[0][i].piston_positions, frames[1][i].piston_positions)
        expected = frames[1][i - latency].markers if i >= latency else None
        if expected is not None:
            np.testing.assert_array_equal(frames[0][i].markers, expected)


# ---------------------------------------------------------------- instances and envs
def test_ideal_instance_runs_the_ideal_model_bit_for_bit():
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 6)).astype(np.float32)
    runs = []
    for kwargs in ({}, {"rig_instance": IDEAL}, {"randomize": 0.0}):
        env = gym.make("SoftArm-Reach-v0", **kwargs)
        obs, _ = env.reset(seed=4)
        runs.append([obs] + [env.step(a)[0] for a in actions])
    for other in runs[1:]:
        np.testing.assert_array_equal(np.array(runs[0]), np.array(other))


def test_rig_env_draws_an_instance_per_reset_from_its_seed():
    env = gym.make("SoftArm-Reach-Rig-v0")
    env.reset(seed=3)
    first = env.unwrapped.rig_instance
    env.reset()
    assert env.unwrapped.rig_instance != first
    env.reset(seed=3)
    assert env.unwrapped.rig_instance == first
    RealismRanges().check(first)
    nominal = gym.make("SoftArm-Reach-v0", realism="rig", randomize=0.0)
    nominal.reset(seed=0)
    assert nominal.unwrapped.rig_instance == RealismRanges().nominal


def test_randomize_is_a_width_over_the_ranges():
    r = RealismRanges()
    for width in (0.0, 0.3, 1.0):
        for seed in range(20):
            inst = draw_instance(np.random.default_rng(seed), width)
            assert all(abs(s - 1) <= width * 0.15 + 1e-12 for s in inst.stiffness)
            lo, hi = r.bounds("transfer_friction")
            f0 = r.nominal.transfer_friction
            assert f0 - width * (f0 - lo) - 1e-15 <= inst.transfer_friction <= f0 + width * (hi - f0) + 1e-15
    ideal = draw_instance(np.random.default_rng(0), 0.5, rig=False)
    assert ideal.transfer_friction == 0 and ideal.hysteresis == 0 and ideal.latency == 0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"realism": "real"}, "realism must be one of"),
        ({"randomize": 1.5}, "randomize must be a width"),
        ({"randomize": float("nan")}, "randomize must be a width"),
        ({"realism": "rig", "rig_instance": {"transfer_friction": 1.0}}, "outside its physical limits"),
        ({"realism": "rig", "rig_instance": {"hysteresis": float("nan")}}, "must be finite"),
        ({"realism": "rig", "rig_instance": {"warp": 1.0}}, "unknown rig instance field"),
        ({"realism": "rig", "rig_instance": {"stiffness": (1.0, 1.0)}}, "one per segment"),
        ({"rig_instance": {"transfer_friction": 3e-3}}, "needs realism='rig'"),
        ({"segment_control": "fancy"}, "segment_control must be one of"),
    ],
)
def test_bad_realism_arguments_fail_at_make_time(kwargs, message):
    with pytest.raises((ValueError, TypeError), match=message):
        gym.make("SoftArm-Reach-v0", **kwargs)


def test_rig_instance_file_round_trip_and_bad_file(tmp_path):
    inst = draw_instance(np.random.default_rng(7), 1.0)
    path = tmp_path / "rig.json"
    inst.save(path)
    assert RigInstance.load(path) == inst
    env = gym.make("SoftArm-Reach-v0", realism="rig", rig_instance=str(path))
    env.reset(seed=0)
    assert env.unwrapped.rig_instance == inst
    path.write_text("{not json")
    with pytest.raises(ValueError, match=r"rig\.json is not valid JSON"):
        RigInstance.load(path)
    with pytest.raises(FileNotFoundError):
        RigInstance.load(tmp_path / "missing.json")


@pytest.mark.parametrize("env_id", softarm_gym.RIG_ENV_IDS)
def test_rig_ids_pass_both_checkers(env_id):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id)
        gym_check(env.unwrapped, skip_render_check=True)
        sb3_check(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    assert env.unwrapped.realism == "rig"


def test_rig_vector_env_matches_single_envs():
    envs = gym.make_vec("SoftArm-Reach-Rig-v0", num_envs=3)
    obs, _ = envs.reset(seed=10)
    actions = np.random.default_rng(0).uniform(-1, 1, (15, 3, 6)).astype(np.float32)
    batched = [obs] + [envs.step(a)[0] for a in actions]
    for i in range(3):
        env = gym.make("SoftArm-Reach-Rig-v0")
        single = [env.reset(seed=10 + i)[0]] + [env.step(a[i])[0] for a in actions]
        np.testing.assert_array_equal(np.array(batched)[:, i], np.array(single))


def test_an_arm_source_is_the_env_kwargs_it_stands_for():
    """arms=ArmSource(...) and the five realism kwargs give the same episodes, in the env and the vector env."""
    import gymnasium as gym

    from softarm_gym.realism import ArmSource

    def rollout(make, n=1):
        env = make()
        obs = [env.reset(seed=[11, 12][:n] if n > 1 else 11)[0]]
        actions = np.random.default_rng(0).uniform(-1, 1, (10, *env.action_space.shape)).astype(np.float32)
        obs += [env.step(a)[0] for a in actions]
        env.close()
        return np.array(obs)

    for kwargs, arms in (
        ({"realism": "rig", "rig_pool": 2}, ArmSource("rig", pool_size=2)),
        ({"realism": "rig", "randomize": 0.5}, ArmSource("rig", width=0.5)),
        ({"randomize": 0.3}, ArmSource(width=0.3)),
    ):
        np.testing.assert_array_equal(
            rollout(lambda k=kwargs: gym.make("SoftArm-Reach-v0", **k)),
            rollout(lambda a=arms: gym.make("SoftArm-Reach-v0", arms=a)),
        )
    np.testing.assert_array_equal(
        rollout(lambda: gym.make_vec("SoftArm-Reach-v0", num_envs=2, realism="rig", rig_pool=3), 2),
        rollout(lambda: gym.make_vec("SoftArm-Reach-v0", num_envs=2, arms=ArmSource("rig", pool_size=3)), 2),
    )
    with pytest.raises(ValueError, match="not both"):
        gym.make("SoftArm-Reach-v0", arms=ArmSource("rig"), realism="rig")
    with pytest.raises(ValueError, match="needs realism='rig' and no rig_instance"):
        ArmSource("ideal", pool_size=2)
    with pytest.raises(ValueError, match="randomize must be a width"):
        ArmSource(width=2.0)


def test_a_rig_pool_takes_ideal_arms_beside_its_rig_instances():
    from softarm_gym.realism import ArmSource, RigInstance

    env = gym.make("SoftArm-Reach-Rig-v0", rig_pool=3, rig_pool_ideal=2)
    pool = env.unwrapped.rig_pool
    assert len(pool) == 5 and [arm.is_ideal() for arm in pool] == [False, False, False, True, True]
    assert pool[:3] == ArmSource("rig", pool_size=3).pool  # the same rig instances as without them
    seen = set()
    for seed in range(12):
        env.reset(seed=seed)
        seen.add(env.unwrapped.rig_instance == RigInstance.ideal())
    assert seen == {True, False}  # both kinds are met
    with pytest.raises(ValueError, match="needs rig_pool"):
        gym.make("SoftArm-Reach-Rig-v0", rig_pool_ideal=2)
    with pytest.raises(ValueError, match="rig_pool_ideal must be a number"):
        gym.make("SoftArm-Reach-Rig-v0", rig_pool=2, rig_pool_ideal=-1)


def test_clip_holds_every_value_within_the_limits_check_names():
    """``RealismRanges.clip`` against ``check``: after it nothing is refused, it names exactly the values check
    names, and a value within its limit is untouched (a pair keeps its direction, the angle its sign)."""
    import re

    from softarm_gym.realism import LIMITS

    rng = np.random.default_rng(3)
    ranges = RealismRanges()
    for _ in range(50):
        base = ranges.nominal
        wild = replace(
            base,
            stiffness=tuple(rng.uniform(0.3, 1.7, 6)),
            drag=float(rng.uniform(0.3, 1.7)),
            hysteresis=float(rng.uniform(0.0, 4.0)),
            mocap_angle=float(rng.uniform(-0.2, 0.2)),
            marker_offsets=tuple((float(a), float(b)) for a, b in rng.uniform(-6e-3, 6e-3, (7, 2))),
            latency=int(rng.integers(0, 8)),
        )
        held, names = ranges.clip(wild)
        ranges.check(held)
        try:
            ranges.check(wild)
            refused: set[str] = set()
        except ValueError as error:
            refused = set(re.findall(r"([a-z_]+(?:\[\d\])?)=", str(error)))
        assert set(names) == refused
        assert all(held.stiffness[i] == wild.stiffness[i] for i in range(6) if f"stiffness[{i}]" not in names)
        assert math.copysign(1.0, held.mocap_angle) == math.copysign(1.0, wild.mocap_angle)
        for (a, b), (c, d) in zip(wild.marker_offsets, held.marker_offsets, strict=True):
            assert a * d == pytest.approx(b * c, abs=1e-15)  # the same direction
    assert ranges.clip(ranges.nominal) == (ranges.nominal, [])
    assert LIMITS["factor"] == (0.5, 1.5)
