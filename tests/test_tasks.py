"""Task pieces against kinematics: measured poses, pose errors, reach observations."""

import math

import numpy as np

from softarm_gym import kinematics as kin
from softarm_gym.tasks import ArmGeometry, ArmState, ReachTask
from softarm_gym.tasks.base import pose_error

L, THETA0 = 0.033, math.pi / 2
GEOMETRY = ArmGeometry(6, L, THETA0, 35.0)


def state_for(k):
    markers = kin.marker_positions(k, L, THETA0)
    return ArmState(
        time=0.0,
        markers=markers,
        curvatures=k,
        piston_positions=np.zeros(12),
        true_curvatures=-k,
        true_markers=kin.marker_positions(-k, L, THETA0),
    )


def test_segment_end_poses_equal_forward_kinematics():
    rng = np.random.default_rng(0)
    for _ in range(20):
        k = rng.uniform(-30, 30, 6)
        state = state_for(k)
        for segment in range(6):
            fk = kin.point_poses(k, L, [[segment, L]], THETA0)[0]
            np.testing.assert_allclose(state.segment_end_pose(GEOMETRY, segment), fk, atol=1e-12)
            np.testing.assert_allclose(state.point_pose(GEOMETRY, np.array([segment, L])), fk, atol=1e-12)
            truth = kin.point_poses(-k, L, [[segment, L]], THETA0)[0]
            np.testing.assert_allclose(state.segment_end_pose(GEOMETRY, segment, truth=True), truth, atol=1e-12)
        # a point inside a segment goes through the general forward kinematics
        np.testing.assert_allclose(
            state.point_pose(GEOMETRY, np.array([2, 0.01])), kin.point_poses(k, L, [[2, 0.01]], THETA0)[0], atol=1e-12
        )


def test_pose_error_takes_arrays_or_floats_and_wraps_the_angle():
    target, pose = np.array([0.1, 0.2, math.pi - 0.1]), (0.13, 0.16, -math.pi + 0.1)
    for a, b in ((target, pose), (tuple(target), np.array(pose))):
        err, pos, rot = pose_error(a, b)
        np.testing.assert_allclose(err, [-0.03, 0.04, -0.2], atol=1e-12)
        assert math.isclose(pos, 0.05) and math.isclose(rot, 0.2)


def test_reach_observation_and_errors_for_a_known_target():
    k_target = np.linspace(-20, 20, 6)
    task = ReachTask(target=tuple(kin.point_poses(k_target, L, [[5, L]], THETA0)[0]))
    task.configure(GEOMETRY)
    task.reset(np.random.default_rng(0), GEOMETRY)
    obs, terms, info = task.evaluate(state_for(k_target), np.zeros(6))
    np.testing.assert_allclose(obs[4:], 0.0, atol=1e-12)  # on target: zero pose error
    assert info["is_success"] and terms["success"] == 1.0
    _, _, info = task.evaluate(state_for(k_target + 3.0), np.zeros(6))
    fk = kin.point_poses(k_target + 3.0, L, [[5, L]], THETA0)[0]
    assert math.isclose(info["pos_error_m"], math.hypot(*(task.target[:2] - fk[:2])), rel_tol=1e-9)


def test_a_path_at_speed_is_the_same_path_with_its_legs_shortened():
    """``speed``: the random path's draws and knots are the same, the legs take 7 / speed s, the holds 5 s; the L
    path's legs 10 / speed s; speed 1 is the path as before; a bad speed is refused naming the argument."""
    import pytest

    from softarm_gym.tasks.path import PathTask, l_path

    geometry = GEOMETRY
    paths = {}
    for speed in (1.0, 4.0):
        task = PathTask("random", speed=speed)
        task.reset(np.random.default_rng(7), geometry)
        paths[speed] = task.path
    slow, fast = paths[1.0], paths[4.0]
    assert np.array_equal(slow.poses, fast.poses)  # the same draws: the same path
    legs = slow.times[1:-1] - 5.0
    assert np.allclose(fast.times[1:-1] - 5.0, legs / 4.0) and slow.times[-1] - slow.times[-2] == 5.0
    assert fast.times[-1] - fast.times[-2] == pytest.approx(5.0)
    assert np.array_equal(l_path(1.0).times, [0.0, 5.0, 15.0, 25.0, 30.0])
    assert np.allclose(l_path(2.0).times, [0.0, 5.0, 10.0, 15.0, 20.0])
    for bad in (0, -1.0, math.nan, True, 17.0, "2"):
        with pytest.raises(ValueError, match="speed must be a number in"):
            PathTask("random", speed=bad)
    with pytest.raises(ValueError, match="a PosePath carries its own times"):
        PathTask(l_path(), speed=2.0)
