"""What an env draws, and where: the backend's MuJoCo scene (or, without one, the arm posed from the
estimated curvatures), with the task's targets and path, as ``rgb_array`` frames or in the passive viewer.
MuJoCo's renderer is imported on the first frame."""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym

__all__ = ["EnvView"]


class EnvView:
    """The env's rendering: one per env, made at construction, drawing nothing until asked."""

    def __init__(self, mode: str | None, width: int, height: int) -> None:
        self.mode, self.width, self.height = mode, width, height
        self._renderer: Any = None
        self._viewer: Any = None
        self._estimated_arm: Any = None
        self._warned_headless = False

    def render(self, env: Any) -> Any:
        """A frame of ``env`` (a SoftArmEnv) for ``rgb_array``; None for ``human`` (the viewer is synced)."""
        return self._human(env) if self.mode == "human" else self._frame(env)

    def _model(self, env: Any) -> tuple[Any, Any]:
        scene = env.backend.scene()
        if scene is not None:
            return scene
        # No MuJoCo model behind the backend (the rig): draw the estimated arm.
        from softarm_gym.envs.render import EstimatedArm

        if self._estimated_arm is None:
            self._estimated_arm = EstimatedArm(env.n, env.backend.segment_length)
        return self._estimated_arm.pose(env.control.estimate)

    def _frame(self, env: Any) -> Any:
        from softarm_gym.envs.render import ArmRenderer

        model, data = self._model(env)
        if self._renderer is None:
            self._renderer = ArmRenderer(model, data, self.width, self.height)
        state = env.arm_state
        t = 0.0 if state is None else state.time
        return self._renderer.render(env.task.target_poses(t), env.task.render_path())

    def _human(self, env: Any) -> None:
        # The MuJoCo viewer needs a display; without one GLFW aborts the process,
        # so check first and degrade to a no-op with a warning (headless CI).
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            if not self._warned_headless:
                gym.logger.warn("render_mode='human' needs a display; nothing is drawn (use 'rgb_array')")
                self._warned_headless = True
            return None
        import mujoco.viewer

        model, data = self._model(env)
        if self._viewer is None:
            self._viewer = mujoco.viewer.launch_passive(model, data)
        self._viewer.sync()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
