"""Reference limits: policies that know what no controller may know, to show how fast the actuators allow.

:class:`OracleStep` reads the reach task's hidden target curvatures (the curvature vector whose tip pose the
target is) and steps the pistons at once to the values the arm's calibrated static map gives for them, then
holds them: an open-loop step, as fast as the drive cylinders move. On the ideal arm it is the plant's own
speed; on a rig-grade arm friction, hysteresis and the map's bias leave it off the target. It is labelled an
oracle everywhere (its spec's name starts with ``oracle``) and never competes: it is a row to read the others
against, as a fraction of the limit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softarm_gym.control.classical import single_env
from softarm_gym.control.loops import SegmentController

__all__ = ["OracleStep"]


class OracleStep:
    """The open-loop piston step to the calibrated map's values for the target's own curvatures (an oracle).

    Needs an env in ``control_mode="piston"`` whose task draws its target from curvatures (the reach task's
    random targets); the env calibrates its static map through the backend (``calibration="auto"``), as the
    classical controller's does, so the map is what a lab would measure and the curvatures are the oracle's only
    hidden knowledge."""

    def __init__(self, env: Any) -> None:
        self.env = single_env(env, "OracleStep")
        if self.env.control_mode != "piston":
            raise ValueError(
                f"OracleStep commands the pistons: make its env with control_mode='piston', not "
                f"{self.env.control_mode!r}"
            )
        if not hasattr(self.env.task, "target_curvatures"):
            raise ValueError(
                f"OracleStep needs a task that draws its target from curvatures, not {type(self.env.task).__name__}"
            )
        self.env.set_calibration("auto")
        self.name = "oracle-step"

    def reset(self) -> None:
        pass

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        curvatures = self.env.task.target_curvatures
        if curvatures is None:
            raise ValueError("OracleStep: the target was given, not drawn from curvatures, so there are none to know")
        positive, negative = self.env.calibration.static_map.feedforward()
        stroke = self.env.backend.stroke
        k = np.asarray(curvatures, dtype=float)
        command = np.clip(np.where(k >= 0.0, positive, negative) * k, -stroke, stroke)
        targets = SegmentController.piston_targets(command)
        return (2.0 * targets / stroke - 1.0).astype(np.float32), state
