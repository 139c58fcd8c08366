"""Outer-loop pieces on their own: integrity check, curvature estimator, four-state PI."""

import numpy as np
import pytest

from softarm_gym import kinematics as kin
from softarm_gym.control.loops import (
    CurvatureEstimator,
    EstimatorParams,
    IntegrityParams,
    MarkerIntegrity,
    OuterPIGains,
    SegmentController,
    StaticMap,
)

L = 0.033
NOMINAL = StaticMap((700.0,) * 6, (700.0,) * 6, 0.15)


def test_controllers_without_a_map_say_so():
    with pytest.raises(RuntimeError, match="static map"):
        CurvatureEstimator(6, np.pi / 2, 0.05).reset(kin.marker_positions(np.zeros(6), L), np.zeros(12))
    with pytest.raises(RuntimeError, match="static map"):
        SegmentController(6, 0.05, 0.05).update(np.zeros(6), np.zeros(6))
    SegmentController(6, 0.05, 0.05, OuterPIGains(feedforward=False)).update(np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="positive"):
        StaticMap((700.0, -1.0), (700.0, 700.0), 0.1)


def test_integrity_rejects_dropouts_and_jumps_and_holds():
    check = MarkerIntegrity(6, L)
    k = np.full(6, 10.0)
    markers = kin.marker_positions(k, L)
    check.reset(markers)
    clean, rejected = check.update(markers)
    assert not rejected.any()
    bad = markers.copy()
    bad[3] = np.nan
    bad[5] += [0.02, 0.0]  # a 2 cm outlier
    clean, rejected = check.update(bad)
    assert rejected[3] and rejected[5] and rejected.sum() == 2
    np.testing.assert_allclose(clean[3], markers[3])
    np.testing.assert_allclose(clean[5], markers[5])


def test_integrity_follows_real_fast_motion():
    check = MarkerIntegrity(6, L)
    check.reset(kin.marker_positions(np.zeros(6), L))
    rejections = 0
    t = np.linspace(0, 1, 40)
    for k in 30 * (3 * t**2 - 2 * t**3):  # 0 -> 30 1/m in 2 s from rest: as fast as the pistons allow
        _, rejected = check.update(kin.marker_positions(np.full(6, k), L))
        rejections += rejected.sum()
    assert rejections == 0


def test_integrity_disabled_passes_outliers():
    check = MarkerIntegrity(6, L, IntegrityParams(enabled=False))
    markers = kin.marker_positions(np.zeros(6), L)
    check.reset(markers)
    bad = markers.copy()
    bad[4] += [0.02, 0.0]
    clean, rejected = check.update(bad)
    assert not rejected.any() and np.allclose(clean[4], bad[4])


def test_mocap_estimator_is_exact_on_clean_arcs():
    est = CurvatureEstimator(6, np.pi / 2, 0.05, EstimatorParams(mode="mocap", time_constant=0.0))
    k = np.array([-20.0, 5.0, 0.0, 12.0, 30.0, -8.0])
    est.reset(kin.marker_positions(np.zeros(6), L))
    np.testing.assert_allclose(est.update(kin.marker_positions(k, L)), k, atol=1e-9)


def test_fused_estimator_learns_a_model_bias():
    est = CurvatureEstimator(6, np.pi / 2, 0.05, EstimatorParams(bias_time_constant=1.0), NOMINAL)
    k = np.full(6, 14.0)
    pistons = np.tile([0.0, 0.02], 6)  # the static map says 700 * 0.02 = 14 ... but the arm is at 16
    est.reset(kin.marker_positions(np.zeros(6), L), np.zeros(12))
    for _ in range(200):
        out = est.update(kin.marker_positions(k + 2.0, L), pistons)
    np.testing.assert_allclose(out, k + 2.0, atol=0.05)


def test_four_drive_states_and_smooth_handover():
    ctl = SegmentController(1, 0.05, 0.05, OuterPIGains(kp=1e-3, ki=0.0, feedforward=False))
    # positive command -> antagonist moves, agonist rests; negative -> the reverse
    assert np.allclose(ctl.update([10.0], [0.0]), [0.0, 0.01])
    assert np.allclose(ctl.update([-10.0], [0.0]), [0.01, 0.0])
    # sweep the error through zero: targets are continuous and never both non-zero
    ctl = SegmentController(1, 0.05, 0.05, OuterPIGains(kp=1e-3, ki=0.0, feedforward=False))
    prev = None
    for e in np.linspace(-5, 5, 101):
        t = ctl.update([e], [0.0])
        assert min(t) == 0.0
        if prev is not None:
            assert np.max(np.abs(t - prev)) <= 1e-4 + 1e-12
        prev = t


def test_outer_pi_anti_windup():
    ctl = SegmentController(1, 0.05, 0.05, OuterPIGains(kp=0.0, ki=1e-2, feedforward=False))
    for _ in range(1000):
        ctl.update([100.0], [0.0])  # unreachable: command saturates at full stroke
    assert ctl.command[0] == pytest.approx(0.05)
    assert ctl.integral[0] * 1e-2 <= 0.05 + 1e-9  # integrator stopped at the clamp
    # once the error reverses the command leaves saturation at once
    ctl.update([0.0], [40.0])
    assert ctl.command[0] < 0.05


# ---------------------------------------------------------------- compiled kernels vs numpy references
def _reference_integrity(state: dict, m: np.ndarray, p: IntegrityParams, min_chord: float, max_chord: float):
    """The integrity check written with numpy arrays (the form the compiled kernel replaced)."""
    predicted = state["accepted"] + state["velocity"]
    rejected = ~np.all(np.isfinite(m), axis=-1)
    residual = np.hypot(*np.where(rejected[:, None], 0.0, m - predicted).T)
    rejected |= residual > p.max_jump
    clean = np.where(rejected[:, None], predicted, m)
    clean[0] = 0.0
    rejected[0] = False
    for i in range(1, len(m)):
        chord = float(np.hypot(*(clean[i] - clean[i - 1])))
        if not rejected[i] and not (min_chord <= chord <= max_chord):
            rejected[i] = True
            clean[i] = predicted[i]
    stale = rejected & (state["rejections"] >= p.reacquire_after) & np.all(np.isfinite(m), axis=-1)
    clean[stale] = m[stale]
    rejected &= ~stale
    state["rejections"] = np.where(rejected, state["rejections"] + 1, 0)
    state["velocity"] = np.where(rejected[:, None], 0.5 * state["velocity"], clean - state["accepted"])
    state["velocity"][stale] = 0.0
    state["accepted"] = clean.copy()
    return clean, rejected


def test_integrity_kernel_equals_the_numpy_reference_on_noisy_sequences():
    rng = np.random.default_rng(3)
    check = MarkerIntegrity(6, L)
    p = check.params
    truth = [kin.marker_positions(10 * np.sin(0.3 * t + np.arange(6)) + 5, L) for t in range(200)]
    check.reset(truth[0])
    state = {"accepted": check.accepted.copy(), "velocity": check.velocity.copy(), "rejections": np.zeros(7, int)}
    rejected_total = 0
    for markers in truth[1:]:
        m = markers + rng.normal(0, 2e-4, markers.shape)
        m[rng.random(7) < 0.05] = np.nan  # dropouts
        jumps = rng.random(7) < 0.05
        m[jumps] += 0.02 * rng.standard_normal((jumps.sum(), 2))  # outliers
        clean, rejected = check.update(m)
        ref_clean, ref_rejected = _reference_integrity(state, m, p, check._min_chord, check._max_chord)
        np.testing.assert_array_equal(rejected, ref_rejected)
        assert check.rejected_count == ref_rejected.sum()
        np.testing.assert_allclose(clean, ref_clean, rtol=0, atol=1e-15)
        np.testing.assert_allclose(check.velocity, state["velocity"], rtol=0, atol=1e-15)
        rejected_total += rejected.sum()
    assert rejected_total > 20  # the sequence exercised the rejection paths


def test_chained_curvature_kernel_equals_kinematics():
    from softarm_gym.control.loops import _chained_curvatures

    rng = np.random.default_rng(0)
    for _ in range(200):
        k = rng.uniform(-45, 45, 6)
        markers = kin.marker_positions(k, L) + rng.normal(0, 5e-4, (7, 2))
        out = np.empty(6)
        _chained_curvatures(markers, np.pi / 2, out)
        np.testing.assert_allclose(out, kin.curvatures_from_markers(markers)[0], rtol=1e-12, atol=1e-9)


def test_estimator_and_outer_pi_kernels_equal_their_equations():
    rng = np.random.default_rng(1)
    period = 0.05
    rng_map = np.random.default_rng(2)
    static = StaticMap(tuple(rng_map.uniform(600, 800, 6)), tuple(rng_map.uniform(600, 800, 6)), 0.15)
    est = CurvatureEstimator(6, np.pi / 2, period, static_map=static)
    pi = SegmentController(6, 0.05, period, static_map=static)
    p, g = est.params, pi.gains
    g_ago, g_ant = np.array(static.gain_agonist), np.array(static.gain_antagonist)
    a_lag, a_bias = 1 - np.exp(-period / static.lag), 1 - np.exp(-period / p.bias_time_constant)
    model, bias, integral = np.zeros(6), np.zeros(6), np.zeros(6)
    markers0 = kin.marker_positions(np.zeros(6), L)
    est.reset(markers0, np.zeros(12))
    for _ in range(100):
        k_true = rng.uniform(-30, 30, 6)
        markers = kin.marker_positions(k_true, L)
        x = rng.uniform(0, 0.05, 12)
        estimate = est.update(markers, x)
        target = g_ant * x[1::2] - g_ago * x[0::2]
        model = model + a_lag * (target - model)
        raw = kin.curvatures_from_markers(markers)[0]
        settled = np.abs(target - model) < p.settled_band
        bias = np.where(settled, bias + a_bias * (raw - model - bias), bias)
        np.testing.assert_allclose(estimate, model + bias, rtol=1e-12, atol=1e-9)

        k_ref = rng.uniform(-35, 35, 6)
        targets = pi.update(k_ref, estimate)
        error = k_ref - estimate
        trial = integral + error * period
        feedforward = np.where(k_ref >= 0, 1 / g_ant, 1 / g_ago) * k_ref  # the reference's piston on the static map
        q = feedforward + g.kp * error + g.ki * trial
        integral = np.where((np.abs(q) > 0.05) & (np.sign(q) == np.sign(error)), integral, trial)
        q = np.clip(feedforward + g.kp * error + g.ki * integral, -0.05, 0.05)
        np.testing.assert_allclose(targets, SegmentController.piston_targets(q), rtol=1e-12, atol=1e-15)
