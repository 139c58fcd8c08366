"""Simulation backend: determinism, calibration of pressure to curvature, sign, divergence."""

from dataclasses import replace

import numpy as np
import pytest

from softarm_gym.backend import SimulationDiverged
from softarm_gym.params import ArmParams, SensorParams, SystemParams
from softarm_gym.physics.sim import SimBackend


def run(seed, commands, params=None):
    backend = SimBackend(params)
    out = [backend.reset(np.random.default_rng(seed)).markers]
    for targets in commands:
        backend.set_piston_targets(targets)
        out.append(backend.advance().markers)
    return np.array(out), backend


def test_same_seed_same_commands_bit_identical():
    rng = np.random.default_rng(7)
    commands = rng.uniform(0, 0.05, (20, 12))
    a, _ = run(3, commands)
    b, _ = run(3, commands)
    np.testing.assert_array_equal(a, b)  # NaN dropouts compare equal by position too
    c, _ = run(4, commands)
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(c))


@pytest.mark.parametrize("side, sign", [(0, -1.0), (1, +1.0)])  # cylinder 2i: agonist, 2i + 1: antagonist
def test_full_stroke_gives_calibrated_curvature_with_right_sign(side, sign):
    targets = np.zeros(12)
    targets[side::2] = 0.05
    _, backend = run(0, [targets] * 120)  # 6 s
    np.testing.assert_allclose(backend.true_curvatures(), sign * 35.0, atol=0.5)


def test_measurement_layout_and_privileged_state():
    backend = SimBackend(SystemParams(sensor=SensorParams.noise_free()))
    meas = backend.reset(np.random.default_rng(0))
    assert meas.markers.shape == (7, 2) and meas.piston_positions.shape == (12,)
    np.testing.assert_allclose(meas.markers[:, 1], np.arange(7) * 0.033, atol=1e-12)
    state = backend.privileged_state()
    assert set(state) >= {"curvatures", "channel_pressures", "cylinder_pressures", "piston_positions", "markers"}


def test_truth_is_read_from_the_named_sensors_and_measurements_are_not_views():
    backend = SimBackend(SystemParams(sensor=SensorParams.noise_free()))
    backend.reset(np.random.default_rng(0))
    targets = np.zeros(12)
    targets[1::2] = np.linspace(0.005, 0.03, 6)
    backend.set_piston_targets(targets)
    meas = [backend.advance() for _ in range(10)]
    # After an in-place rollout the data holds the sensors of the period's last physics step.
    data, L = backend.data, backend.segment_length
    markers = np.array([data.sensor(f"marker{m}_pos").data[:2] for m in range(7)])
    bends = np.array([data.sensor(f"seg{i}_bend_angle").data[0] for i in range(6)])
    np.testing.assert_array_equal(backend.true_marker_positions(), markers)
    np.testing.assert_array_equal(backend.true_curvatures(), bends / L)
    np.testing.assert_array_equal(meas[-1].markers, markers)  # noise-free mocap
    # Earlier measurements keep their values (new arrays each period, not views of the state).
    assert not np.array_equal(meas[0].piston_positions, meas[-1].piston_positions)
    np.testing.assert_array_equal(meas[-1].piston_positions, backend.drive.position)


def test_bad_commands_raise():
    backend = SimBackend()
    backend.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match="piston targets"):
        backend.set_piston_targets(np.full(12, np.nan))
    with pytest.raises(ValueError, match="piston targets"):
        backend.set_piston_targets(np.zeros(11))


def test_divergence_is_reported_not_returned_as_nan():
    # A massless, undamped chain with a coarse step is explicitly unstable.
    arm = replace(ArmParams(), segment_mass=1e-7, material_damping=0.0, transfer_drag=0.0)
    backend = SimBackend(SystemParams(arm=arm))
    backend.reset(np.random.default_rng(0))
    backend.set_piston_targets(np.full(12, 0.05) * (np.arange(12) % 2))
    with pytest.raises(SimulationDiverged, match="diverged"):
        for _ in range(100):
            backend.advance()


def test_rollout_period_equals_a_plain_mj_step_loop_with_the_drive_moments():
    """The rollout path against an independent reference: the same drive units, the moment
    formula of SPEC 1.3 written out, and one mj_step per physics step."""
    import mujoco

    from softarm_gym.physics.drive import DriveBank

    params = SystemParams()
    backend = SimBackend(params)
    backend.reset(np.random.default_rng(0))
    model, data = backend.model, mujoco.MjData(backend.model)
    drive = DriveBank(params.cylinder, params.pid, 12)
    targets = np.random.default_rng(1).uniform(0, 0.05, 12)
    ticks = params.ticks_per_physics_step
    for _ in range(10):
        backend.set_piston_targets(targets)
        measurement = backend.advance()
        p1 = drive.run_pid(targets, ticks * backend.physics_steps).reshape(backend.physics_steps, ticks, 12).mean(1)
        moments = params.arm.moment_per_pascal * (p1[:, 1::2] - p1[:, 0::2])
        for m in moments:
            data.ctrl[:6] = m
            mujoco.mj_step(model, data)
    np.testing.assert_allclose(backend.data.qpos, data.qpos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(backend.data.qvel, data.qvel, rtol=0, atol=1e-9)
    # the measurement is the sensors' reading in the last physics step, as site_xpos after mj_step
    np.testing.assert_allclose(
        backend.true_marker_positions(),
        data.site_xpos[[model.site(f"marker{i}").id for i in range(7)], :2],
        rtol=0,
        atol=1e-12,
    )
    tendons = [model.tendon(f"seg{i}_bend").id for i in range(6)]
    np.testing.assert_allclose(
        backend.true_curvatures(), data.ten_length[tendons] / params.arm.segment_length, rtol=0, atol=1e-9
    )
    assert measurement.time == pytest.approx(0.5)


def test_non_finite_drive_state_is_caught_as_divergence():
    backend = SimBackend(SystemParams())
    backend.reset(np.random.default_rng(0))
    backend.advance()
    backend.drive.state[2, 3] = np.nan  # a channel pressure: the moment of segment 1 becomes NaN
    with pytest.raises(SimulationDiverged, match="diverged"):
        backend.advance()


def test_mocap_model_noise_dropouts_and_outliers():
    from softarm_gym.physics.sensors import measure_markers

    truth = np.random.default_rng(0).uniform(-0.1, 0.1, (7, 2))
    rng = np.random.default_rng(1)
    frames = np.array([measure_markers(truth, SensorParams(), rng) for _ in range(4000)])
    dropped = np.isnan(frames[..., 0])
    assert dropped.mean() == pytest.approx(0.01, abs=0.003)
    assert np.nanstd(frames - truth) == pytest.approx(2e-4, rel=0.03)
    jumps = measure_markers(truth, SensorParams(noise_std=0.0, outlier_prob=1.0), rng) - truth
    np.testing.assert_allclose(np.hypot(*jumps.T), 0.02, rtol=1e-12)  # every marker, 2 cm, random directions
    assert np.isnan(measure_markers(truth, SensorParams(dropout_prob=1.0), rng)).all()
    # the stream: normals first, then dropout, outlier and direction draws per marker
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    out = measure_markers(truth, SensorParams(outlier_prob=0.5), a)
    noise = b.standard_normal((7, 2)) * 2e-4
    drop, jump, direction = b.random(7) < 0.01, b.random(7) < 0.5, b.uniform(-np.pi, np.pi, 7)
    expected = truth + noise + jump[:, None] * 0.02 * np.stack([np.cos(direction), np.sin(direction)], -1)
    expected[drop] = np.nan
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-15)


def test_saturating_pressure_map_follows_its_tanh_law_and_bends_less():
    params = SystemParams(arm=replace(ArmParams(), pressure_saturation=8e3))
    c_m = params.arm.moment_per_pascal
    curvature = {}
    for name, p in (("linear", SystemParams()), ("saturating", params)):
        backend = SimBackend(p)
        backend.reset(np.random.default_rng(0))
        backend.set_piston_targets(np.tile([0.0, 0.05], 6))
        for _ in range(80):  # 4 s: settled
            backend.advance()
        curvature[name] = backend.true_curvatures()
    dp = backend.drive.channel_pressure[1::2] - backend.drive.channel_pressure[0::2]
    np.testing.assert_allclose(backend.segment_moments(), c_m * 8e3 * np.tanh(dp / 8e3), rtol=1e-12)
    assert np.all(curvature["saturating"] < 0.9 * curvature["linear"])
