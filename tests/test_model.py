"""MuJoCo arm: fidelity to PCC (SPEC 1.4), discretization convergence, damping, naming, assets."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from softarm_gym import kinematics as kin
from softarm_gym.evaluation.model_figures import (
    first_mode,
    release_settling_time,
    static_marker_error,
    step_response_tip,
)
from softarm_gym.params import ArmParams, ModelParams, SystemParams
from softarm_gym.physics import model as M

REPO = Path(__file__).resolve().parent.parent
ARM = ArmParams()
K_DEFAULT = ModelParams().links_per_segment


def test_markers_on_pcc_arc_within_spec():
    assert static_marker_error(20.0, K_DEFAULT) < 0.5e-3
    assert static_marker_error(35.0, K_DEFAULT) < 1.0e-3


def test_fewer_links_would_fail_so_default_k_is_smallest():
    assert static_marker_error(35.0, K_DEFAULT - 1) > 1.0e-3


def test_uniform_moment_equilibrium_is_the_pcc_shape():
    """Dynamic check: the simulated arm under moments EI k settles onto the PCC arm."""
    m = M.build_model()
    d = mujoco.MjData(m)
    k = np.array([35.0, -20.0, 10.0, 0.0, -35.0, 25.0])
    d.ctrl[[m.actuator(f"seg{i}_moment").id for i in range(6)]] = ARM.bending_stiffness * k
    mujoco.mj_step(m, d, 8000)
    sites = [m.site(f"marker{i}").id for i in range(7)]
    err = d.site_xpos[sites, :2] - kin.marker_positions(k, ARM.segment_length)
    assert np.max(np.hypot(*err.T)) < 1e-3
    bend = d.ten_length[[m.tendon(f"seg{i}_bend").id for i in range(6)]]
    np.testing.assert_allclose(bend / ARM.segment_length, k, atol=1e-3)


def test_step_response_converges_in_discretization():
    reference = step_response_tip(12)
    ours = step_response_tip(K_DEFAULT)
    assert np.max(np.linalg.norm(ours - reference, axis=1)) < 1e-3


def test_release_from_bend_settles_in_two_to_three_seconds():
    settle = release_settling_time()
    assert 2.0 <= settle <= 3.0
    f, zeta = first_mode()
    assert f == pytest.approx(0.7, abs=0.1)
    assert zeta == pytest.approx(0.4, abs=0.05)


def test_no_warnings_under_random_piston_commands():
    from softarm_gym.physics.sim import SimBackend

    backend = SimBackend(SystemParams())
    rng = np.random.default_rng(0)
    backend.reset(rng)
    for i in range(200):  # 10 s
        if i % 4 == 0:
            backend.set_piston_targets(rng.uniform(0, backend.stroke, 12))
        backend.advance()  # raises SimulationDiverged on any MuJoCo warning
    assert all(w.number == 0 for w in backend.data.warning)


def test_every_element_is_named():
    m = M.build_model()
    groups = {
        mujoco.mjtObj.mjOBJ_BODY: m.nbody,
        mujoco.mjtObj.mjOBJ_JOINT: m.njnt,
        mujoco.mjtObj.mjOBJ_GEOM: m.ngeom,
        mujoco.mjtObj.mjOBJ_SITE: m.nsite,
        mujoco.mjtObj.mjOBJ_TENDON: m.ntendon,
        mujoco.mjtObj.mjOBJ_ACTUATOR: m.nu,
        mujoco.mjtObj.mjOBJ_SENSOR: m.nsensor,
        mujoco.mjtObj.mjOBJ_CAMERA: m.ncam,
        mujoco.mjtObj.mjOBJ_LIGHT: m.nlight,
    }
    for obj, count in groups.items():
        first = 1 if obj == mujoco.mjtObj.mjOBJ_BODY else 0  # body 0 is the world
        for i in range(first, count):
            assert mujoco.mj_id2name(m, obj, i), f"unnamed {obj.name} {i}"
    assert m.nu == 6 + 2 * 6 and m.ntendon == 6 and m.nsensor == 7 + 6 and m.njnt == 6 * K_DEFAULT


def test_committed_assets_equal_generator_output():
    assert (REPO / "assets" / M.ROBOT_FILE).read_text() == M.robot_xml()
    assert (REPO / "assets" / M.SCENE_FILE).read_text() == M.scene_xml()


def test_scene_file_opens_and_matches_generated_model():
    from_file = mujoco.MjModel.from_xml_path(str(REPO / "assets" / M.SCENE_FILE))
    generated = M.build_model()
    for attr in ("nq", "nv", "nu", "nbody", "ntendon", "nsite", "nsensor", "ncam"):
        assert getattr(from_file, attr) == getattr(generated, attr), attr
    np.testing.assert_array_equal(from_file.jnt_stiffness, generated.jnt_stiffness)
    np.testing.assert_array_equal(from_file.body_mass, generated.body_mass)
