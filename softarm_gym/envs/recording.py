"""rerun-sdk logging of episodes: arm backbone, markers, target, curvatures, pistons,
pressures and reward terms against simulated time, to a ``.rrd`` file or a live viewer.

    env = RerunRecorder(gym.make("SoftArm-Reach-v0"), path="episode.rrd")

Entities (all positions in m, in the arm frame):

=============================  =================================================
``arm/backbone``               PCC backbone from the estimated curvatures
``arm/markers``                markers after the integrity check
``arm/true_markers``           ground-truth markers (simulation)
``arm/target``                 target pose(s) (point and heading arrow)
``curvature/seg{i}/estimate``  estimated curvature, 1/m (also ``setpoint``,
                               ``reference``, ``true`` where they exist)
``piston/cyl{j}/position``     piston feedback, mm (and ``target``)
``pressure/cyl{j}``            channel pressure, kPa (simulation)
``reward/{term}``, ``reward/total``, ``error/position_mm``, ``error/rotation_deg``
=============================  =================================================

Timelines: ``sim_time`` (seconds since reset) and ``episode`` (a counter).
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import numpy as np

from softarm_gym import kinematics as kin

__all__ = ["RerunRecorder"]


class RerunRecorder(gym.Wrapper):
    """Log every step of the wrapped softarm env with rerun.

    ``path``: write a ``.rrd`` file; ``spawn=True``: stream to a live viewer
    (needs the rerun viewer binary and a display). One of the two is required.
    """

    def __init__(
        self, env: gym.Env, path: str | None = None, spawn: bool = False, application_id: str = "softarm_gym"
    ) -> None:
        super().__init__(env)
        from softarm_gym._extras import require

        require("rerun", "viz")
        import rerun as rr

        if (path is None) == (not spawn):
            raise ValueError("give exactly one of path='file.rrd' or spawn=True")
        self._rr = rr
        self.rec = rr.RecordingStream(application_id)
        if path is not None:
            self.rec.save(path)
        else:
            self.rec.spawn()
        self.path = path
        self._episode = -1

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._episode += 1
        self._log(info, reward=None)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._log(info, float(reward))
        return obs, reward, terminated, truncated, info

    def _log(self, info: dict, reward: float | None) -> None:
        rr, rec, env = self._rr, self.rec, cast(Any, self.env.unwrapped)  # a SoftArmEnv
        state = env.arm_state
        rec.set_time("episode", sequence=self._episode)
        rec.set_time("sim_time", duration=float(state.time))
        g = env.geometry
        backbone = kin.backbone(state.curvatures, g.segment_length, g.base_angle)
        rec.log("arm/backbone", rr.LineStrips2D([backbone], colors=[[240, 150, 50]]))
        rec.log("arm/markers", rr.Points2D(state.markers, radii=0.002, colors=[[40, 90, 240]]))
        if state.true_markers is not None:
            rec.log("arm/true_markers", rr.Points2D(state.true_markers, radii=0.0015, colors=[[30, 30, 30]]))
        targets = env.task.target_poses(state.time)
        if targets is not None:
            rec.log("arm/target", rr.Points2D(targets[:, :2], radii=0.003, colors=[[220, 30, 180]]))
            heading = 0.02 * np.stack([np.cos(targets[:, 2]), np.sin(targets[:, 2])], axis=-1)
            rec.log("arm/target_heading", rr.Arrows2D(origins=targets[:, :2], vectors=heading))
        reference = env.task.reference_curvatures(state.time)
        for i in range(g.n_segments):
            rec.log(f"curvature/seg{i}/estimate", rr.Scalars(float(state.curvatures[i])))
            if state.true_curvatures is not None:
                rec.log(f"curvature/seg{i}/true", rr.Scalars(float(state.true_curvatures[i])))
            if reference is not None:
                rec.log(f"curvature/seg{i}/reference", rr.Scalars(float(reference[i])))
            if env.control_mode == "curvature":
                rec.log(f"curvature/seg{i}/setpoint", rr.Scalars(float(env.curvature_setpoints[i])))
        targets_mm = info.get("piston_targets")
        truth = env.backend.privileged_state()
        for j, x in enumerate(state.piston_positions):
            rec.log(f"piston/cyl{j}/position", rr.Scalars(1e3 * float(x)))
            if targets_mm is not None:
                rec.log(f"piston/cyl{j}/target", rr.Scalars(1e3 * float(targets_mm[j])))
            if "channel_pressures" in truth:
                rec.log(f"pressure/cyl{j}", rr.Scalars(1e-3 * float(truth["channel_pressures"][j])))
        for term, value in info.get("reward_terms", {}).items():
            rec.log(f"reward/{term}", rr.Scalars(float(value)))
        if reward is not None:
            rec.log("reward/total", rr.Scalars(float(reward)))
        if "pos_error_m" in info:
            rec.log("error/position_mm", rr.Scalars(1e3 * float(info["pos_error_m"])))
            rec.log("error/rotation_deg", rr.Scalars(float(np.rad2deg(info["rot_error_rad"]))))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()  # finalizes the .rrd (footer and manifest)
        super().close()
