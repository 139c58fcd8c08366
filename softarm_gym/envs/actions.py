"""Control modes as objects: each maps the policy's action in [-1, 1] onto the backend, as a dm_control
task owns its action mapping. The env picks one by its ``control_mode`` name; a mode is one class here.

==============  =========  ================================================================
mode            size       what the action is
==============  =========  ================================================================
``curvature``   n          curvature set-points, x ``curvature_limit`` 1/m, through the env's
                           control stack (the paper's outer PI on the estimate; SPEC 4)
``piston``      2n         piston targets over the stroke, ``(a + 1) / 2 * stroke`` m, straight
                           to the jrks' inner PIDs (the stack is bypassed)
``voltage``     2n         motor voltages, ``12 a`` V (simulator only: no PID at all)
==============  =========  ================================================================
"""

from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np

from softarm_gym.backend import Backend
from softarm_gym.control.stack import ControlStack

__all__ = ["ActionMapping", "CurvatureSetpoints", "PistonTargets", "MotorVoltages", "MAPPINGS", "mapping_for"]

MAX_VOLTAGE = 12.0
"""V: the motors' supply (SPEC 1.2); an action of 1 is full voltage."""


class ActionMapping(abc.ABC):
    """What an action means: its size for an arm of ``n`` segments and how it commands the backend."""

    name: ClassVar[str]

    @abc.abstractmethod
    def size(self, n_segments: int) -> int:
        """The action's length."""

    @abc.abstractmethod
    def apply(self, action: np.ndarray, backend: Backend, stack: ControlStack) -> None:
        """Command ``backend`` for the next period from a checked ``action`` in [-1, 1]."""


class CurvatureSetpoints(ActionMapping):
    name = "curvature"

    def __init__(self, curvature_limit: float) -> None:
        self.curvature_limit = curvature_limit

    def size(self, n_segments: int) -> int:
        return n_segments

    def apply(self, action: np.ndarray, backend: Backend, stack: ControlStack) -> None:
        backend.set_piston_targets(stack.command(action * self.curvature_limit))


class PistonTargets(ActionMapping):
    name = "piston"

    def size(self, n_segments: int) -> int:
        return 2 * n_segments

    def apply(self, action: np.ndarray, backend: Backend, stack: ControlStack) -> None:
        backend.set_piston_targets((action + 1.0) / 2.0 * backend.stroke)


class MotorVoltages(ActionMapping):
    name = "voltage"

    def size(self, n_segments: int) -> int:
        return 2 * n_segments

    def apply(self, action: np.ndarray, backend: Backend, stack: ControlStack) -> None:
        backend.set_voltages(action * MAX_VOLTAGE)


MAPPINGS: dict[str, type[ActionMapping]] = {m.name: m for m in (CurvatureSetpoints, PistonTargets, MotorVoltages)}


def mapping_for(control_mode: str, curvature_limit: float) -> ActionMapping:
    """The mapping of a (checked) control mode name."""
    if control_mode == CurvatureSetpoints.name:
        return CurvatureSetpoints(curvature_limit)
    return MAPPINGS[control_mode]()
