"""Top-down rendering of the arm with MuJoCo (headless through EGL: :mod:`softarm_gym._gl`).

Shadows and reflections are switched off: on software rendering they cost
about 15x. For a backend without a MuJoCo model (the rig) the renderer keeps
a model of its own and poses it from the estimated curvatures.
"""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
from numpy.typing import NDArray

__all__ = ["ArmRenderer", "EstimatedArm", "pose_model_from_curvatures"]

_TARGET_RGBA = np.array([0.85, 0.1, 0.7, 0.9], dtype=np.float32)
_PATH_RGBA = np.array([0.2, 0.7, 0.3, 0.8], dtype=np.float32)


def pose_model_from_curvatures(
    model: mujoco.MjModel, data: mujoco.MjData, curvatures: NDArray, segment_length: float
) -> None:
    """Set every hinge to its share of the segment's bend (the PCC shape) and update kinematics."""
    links = model.njnt // len(curvatures)
    data.qpos[:] = np.repeat(np.asarray(curvatures) * segment_length / links, links)
    mujoco.mj_kinematics(model, data)


class EstimatedArm:
    """A model of the ideal arm posed from curvatures: what the env draws for a backend
    with no MuJoCo scene of its own (the rig), from its curvature estimate."""

    def __init__(self, n_segments: int, segment_length: float) -> None:
        from softarm_gym.params import ArmParams, SystemParams
        from softarm_gym.physics.model import build_model

        arm = SystemParams().arm
        if (n_segments, segment_length) != (arm.n_segments, arm.segment_length):
            arm = ArmParams(n_segments=n_segments, segment_length=segment_length)
        self.model = build_model(arm)
        self.data = mujoco.MjData(self.model)
        self.segment_length = segment_length

    def pose(self, curvatures: NDArray) -> tuple[mujoco.MjModel, mujoco.MjData]:
        pose_model_from_curvatures(self.model, self.data, curvatures, self.segment_length)
        return self.model, self.data


_FAILED: list[str] = []
"""Why the first renderer of this process could not be made: MuJoCo's GL state is then broken (a second try
aborts the interpreter), so every later one is refused with the same message."""


def _renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    from softarm_gym._gl import unavailable

    if _FAILED:
        raise RuntimeError(_FAILED[0])
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as error:  # mujoco.FatalError and the GL libraries' own errors
        _FAILED.append(unavailable(error))
        raise RuntimeError(_FAILED[0]) from error


class ArmRenderer:
    """Renders ``rgb_array`` frames from the scene's top camera, with targets and a path overlaid."""

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, width: int = 512, height: int = 256, camera: str = "top"
    ) -> None:
        self.model, self.data, self.camera = model, data, camera
        self._target = int(model.body("target").mocapid[0])
        self._renderer = _renderer(model, width, height)
        self._option = mujoco.MjvOption()
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False

    def render(self, targets: NDArray | None = None, path: NDArray | None = None) -> NDArray[np.uint8]:
        """One frame ``(H, W, 3)``. The first of ``targets`` ((P, 3) poses) moves the scene's
        target marker (a mocap body: visual only), the others get an arrow each;
        ``path`` ((Q, 2) positions) is drawn as a polyline."""
        r = self._renderer
        targets = None if targets is None else np.asarray(targets, dtype=float).reshape(-1, 3)
        if targets is not None and len(targets):
            x, y, theta = targets[0]
            self.data.mocap_pos[self._target] = [x, y, 0.0]
            self.data.mocap_quat[self._target] = [np.cos(theta / 2), 0.0, 0.0, np.sin(theta / 2)]
            mujoco.mj_kinematics(self.model, self.data)  # mocap poses reach xpos here (no effect on physics)
        r.update_scene(self.data, camera=self.camera, scene_option=self._option)
        if path is not None:
            for a, b in itertools.pairwise(path):
                self._add_connector(a, b, 0.0015, _PATH_RGBA)
        if targets is not None:
            for x, y, theta in targets[1:]:
                tip = np.array([x + 0.02 * np.cos(theta), y + 0.02 * np.sin(theta)])
                self._add_connector(np.array([x, y]), tip, 0.002, _TARGET_RGBA)
                self._add_sphere(np.array([x, y]), 0.004, _TARGET_RGBA)
        return r.render()

    def _next_geom(self):
        scene = self._renderer.scene
        if scene.ngeom >= scene.maxgeom:
            return None
        scene.ngeom += 1
        return scene.geoms[scene.ngeom - 1]

    def _add_sphere(self, xy, radius, rgba) -> None:
        g = self._next_geom()
        if g is not None:
            mujoco.mjv_initGeom(
                g,
                mujoco.mjtGeom.mjGEOM_SPHERE,
                np.array([radius, 0, 0]),
                np.array([xy[0], xy[1], 0.012]),
                np.eye(3).ravel(),
                rgba,
            )

    def _add_connector(self, a, b, width, rgba) -> None:
        g = self._next_geom()
        if g is not None:
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
            mujoco.mjv_connector(
                g, mujoco.mjtGeom.mjGEOM_CAPSULE, width, np.array([a[0], a[1], 0.012]), np.array([b[0], b[1], 0.012])
            )

    def close(self) -> None:
        self._renderer.close()
