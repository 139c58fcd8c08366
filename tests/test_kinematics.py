"""PCC math against independent references: quadrature, finite differences, closed forms."""

import warnings

import numpy as np
import pytest
from scipy.integrate import quad

from softarm_gym import kinematics as kin

L = 0.033
THETA0 = np.pi / 2


def random_arcs(rng, n):
    k = rng.uniform(-40, 40, n)
    k[:5] = [1e-7, -3e-7, 0.0, 40.0, -40.0]
    length = rng.uniform(0.01, 0.05, n)
    theta = rng.uniform(-np.pi, np.pi, n)
    start = rng.uniform(-0.1, 0.1, (n, 2))
    return k, length, theta, start


def test_curvature_algorithm_recovers_random_arcs():
    rng = np.random.default_rng(0)
    k, length, theta, start = random_arcs(rng, 2000)
    dx, dy = kin._arc_offset(theta, k, length)
    end = start + np.stack([dx, dy], axis=-1)
    k_hat, length_hat, theta_end = kin.curvature_from_arc(start, end, theta)
    np.testing.assert_allclose(k_hat, k, rtol=0, atol=1e-9)
    np.testing.assert_allclose(length_hat, length, rtol=0, atol=1e-9)
    np.testing.assert_allclose(kin.wrap_angle(theta_end - (theta + k * length)), 0, atol=1e-9)


def test_curvature_algorithm_is_the_papers_construction():
    """Alg. 1: centre O = intersection of the normal at A with the bisector of AB; k = 1/|AO|."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        theta = rng.uniform(-np.pi, np.pi)
        a, b = rng.uniform(-0.05, 0.05, 2), rng.uniform(-0.05, 0.05, 2)
        normal = np.array([-np.sin(theta), np.cos(theta)])
        mid, chord = (a + b) / 2, b - a
        # a + t n lies on the bisector: (a + t n - mid) . chord = 0
        t = (mid - a) @ chord / (normal @ chord)
        k_hat, _, _ = kin.curvature_from_arc(a, b, theta)
        assert k_hat == pytest.approx(1.0 / t, rel=1e-9)


def test_chain_recovers_whole_arm_from_seven_markers():
    rng = np.random.default_rng(2)
    for _ in range(100):
        k = rng.uniform(-35, 35, 6)
        markers = kin.marker_positions(k, L, THETA0)
        k_hat, lengths, tangents = kin.curvatures_from_markers(markers, THETA0)
        np.testing.assert_allclose(k_hat, k, atol=1e-9)
        np.testing.assert_allclose(lengths, L, atol=1e-12)
        np.testing.assert_allclose(tangents, THETA0 + np.concatenate([[0], np.cumsum(k * L)]), atol=1e-9)


def test_forward_kinematics_matches_quadrature_of_eqs_7_8():
    rng = np.random.default_rng(3)
    for _ in range(20):
        k = rng.uniform(-35, 35, 6)
        k[rng.integers(6)] = 1e-8
        seg, s = int(rng.integers(6)), float(rng.uniform(0, L))

        def theta(sigma, k=k):
            i = min(int(sigma // L), 5)
            return THETA0 + np.sum(k[:i] * L) + k[i] * (sigma - i * L)

        sigma_end = seg * L + s
        breaks = [i * L for i in range(1, seg + 1)]
        x = quad(
            lambda t: np.cos(theta(t)), 0, sigma_end, points=breaks or None, epsabs=1e-14, epsrel=1e-13, limit=200
        )[0]
        y = quad(
            lambda t: np.sin(theta(t)), 0, sigma_end, points=breaks or None, epsabs=1e-14, epsrel=1e-13, limit=200
        )[0]
        pose = kin.point_poses(k, L, [[seg, s]], THETA0)[0]
        assert np.hypot(pose[0] - x, pose[1] - y) < 1e-9
        assert pose[2] == pytest.approx(theta(sigma_end - 1e-15), abs=1e-9)


def test_forward_kinematics_is_batched():
    rng = np.random.default_rng(4)
    k = rng.uniform(-30, 30, (3, 5, 6))
    pts = [[0, 0.01], [5, L]]
    batched = kin.point_poses(k, L, pts)
    assert batched.shape == (3, 5, 2, 3)
    np.testing.assert_allclose(batched[2, 4], kin.point_poses(k[2, 4], L, pts), atol=0)


def test_straight_limit_is_smooth_and_warning_free():
    pts = [[5, L]]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        poses = [kin.point_poses(np.full(6, kk), L, pts)[0] for kk in (-1e-9, 0.0, 1e-9)]
        J = kin.jacobian(np.zeros(6), L, pts)
    np.testing.assert_allclose(poses[0], poses[1], atol=1e-10)
    np.testing.assert_allclose(poses[2], poses[1], atol=1e-10)
    np.testing.assert_allclose(poses[1], [0, 6 * L, THETA0], atol=1e-15)
    assert np.all(np.isfinite(J))
    # Just below the switch the series agree with the closed forms (which still have digits there).
    u = kin._SERIES_BELOW * (1 - 1e-9)
    closed = (
        np.sin(u) / u,
        (1 - np.cos(u)) / u,
        (np.cos(u) + u * np.sin(u) - 1) / u**2,
        (np.sin(u) - u * np.cos(u)) / u**2,
    )
    for series, exact in zip(kin.arc_functions(u), closed, strict=False):
        assert abs(series - exact) < 1e-11


@pytest.mark.parametrize("scale", [30.0, 1e-7])
def test_jacobian_matches_central_differences(scale):
    rng = np.random.default_rng(5)
    pts = np.array([[i, f * L] for i in range(6) for f in (0.25, 1.0)])
    for _ in range(10):
        k = rng.uniform(-scale, scale, 6)
        J = kin.jacobian(k, L, pts)
        h = 1e-5
        fd = np.stack(
            [(kin.point_poses(k + h * e, L, pts) - kin.point_poses(k - h * e, L, pts)) / (2 * h) for e in np.eye(6)],
            axis=-1,
        )
        assert np.max(np.abs(J - fd)) <= 1e-6 * np.max(np.abs(J))


def test_ik_dls_reaches_random_reachable_targets():
    from softarm_gym.evaluation.model_figures import ik_success

    frac, results = ik_success(
        n=100, seed=0, method="dls", position_tolerance=5e-5, rotation_tolerance=np.deg2rad(0.05)
    )
    assert frac >= 0.95
    ok = [r for r in results if r.converged]
    assert all(r.position_error < 1e-4 and np.rad2deg(r.rotation_error) < 0.1 for r in ok)
    assert all(np.all(np.abs(r.curvatures) <= 35.0) for r in results)


def test_ik_transpose_residual_decreases_with_iterations():
    from softarm_gym.evaluation.model_figures import ik_transpose_residuals

    table = ik_transpose_residuals(n=20, seed=1, checkpoints=(1, 10, 100))
    medians = [table[c]["median_m"] for c in (1, 10, 100)]
    assert medians[0] > medians[1] > medians[2]
    assert medians[2] < 2e-3


def test_ik_several_points_and_free_orientation():
    rng = np.random.default_rng(6)
    k_true = rng.uniform(-20, 20, 6)
    pts = [[2, L], [5, L]]
    target = kin.point_poses(k_true, L, pts)
    target[0, 2] = np.nan  # the mid point's orientation is free
    r = kin.solve_ik(target, L, pts, np.zeros(6), method="dls", max_iterations=200)
    assert r.converged, r


def test_ik_respects_limits_and_reports_unreachable():
    target = np.array([[0.5, 0.5, 0.0]])  # far outside the 0.198 m workspace
    r = kin.solve_ik(target, L, kin.end_effector(6, L), np.zeros(6), method="dls", k_limit=35.0, max_iterations=50)
    assert not r.converged and r.iterations == 50
    assert np.all(np.abs(r.curvatures) <= 35.0) and np.all(np.isfinite(r.curvatures))


def test_bad_inputs_raise_clearly():
    with pytest.raises(ValueError, match="segment"):
        kin.point_poses(np.zeros(6), L, [[6, 0.0]])
    with pytest.raises(ValueError, match="lengths"):
        kin.point_poses(np.zeros(6), -L, [[0, 0.0]])
    with pytest.raises(ValueError, match="target"):
        kin.solve_ik([[np.nan, 0, 0]], L, [[5, L]], np.zeros(6))
    with pytest.raises(ValueError, match="markers"):
        kin.curvatures_from_markers(np.zeros((7, 3)))


def test_wrap_scalar_equals_wrap_angle():
    angles = np.concatenate([np.linspace(-20, 20, 2001), [np.pi, -np.pi, 3 * np.pi, 0.0]])
    assert [kin._wrap_scalar(float(a)) for a in angles] == kin.wrap_angle(angles).tolist()
