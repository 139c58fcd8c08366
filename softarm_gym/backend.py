"""The interface every arm backend implements: the MuJoCo simulator and the real rig.

Envs, tasks and controllers talk only to this interface, so they never know
which one they drive (the dm_control Physics / Task / Environment split).

Cylinder order, used everywhere: cylinder ``2 i`` is segment i's *agonist*
(pressurizing it bends the segment to negative curvature), ``2 i + 1`` its
*antagonist* (positive curvature). Rest is piston position 0.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Measurement", "Backend", "BackendFault", "SimulationDiverged", "UnsupportedCommand", "agonist", "antagonist"]

Array = NDArray[np.float64]


def agonist(segment: int) -> int:
    """Index of the cylinder that bends ``segment`` to negative curvature."""
    return 2 * segment


def antagonist(segment: int) -> int:
    """Index of the cylinder that bends ``segment`` to positive curvature."""
    return 2 * segment + 1


class BackendFault(RuntimeError):
    """The backend cannot continue (diverged simulation, rig fault); actuators are at rest."""


class UnsupportedCommand(ValueError):
    """The backend cannot take this kind of command (e.g. raw voltages on the rig)."""


class SimulationDiverged(BackendFault):
    """The physics produced non-finite state or MuJoCo raised a warning."""


class Measurement(NamedTuple):
    """What the rig can measure at the end of a control period (immutable; a named
    tuple rather than a frozen dataclass because one is made every step)."""

    time: float
    """Time since reset, s."""
    markers: Array
    """Measured marker positions in the arm frame, m, shape (n+1, 2); NaN where a marker is missing."""
    piston_positions: Array
    """Piston position feedback, m, shape (2n,) (cylinder order: agonist, antagonist per segment)."""
    piston_targets: Array
    """Piston targets in force during the period, m, shape (2n,)."""
    extras: Mapping[str, Any] = MappingProxyType({})
    """Backend-specific diagnostics (e.g. the rig's overrun count); not for policies."""


class Backend(abc.ABC):
    """An arm that can be reset, commanded and measured once per control period."""

    n_segments: int
    segment_length: float
    base_angle: float
    stroke: float
    control_period: float

    @property
    def n_cylinders(self) -> int:
        return 2 * self.n_segments

    @abc.abstractmethod
    def reset(self, rng: np.random.Generator) -> Measurement:
        """Bring the arm to the depressurized rest state and measure it."""

    @abc.abstractmethod
    def set_piston_targets(self, targets: ArrayLike) -> Array:
        """Piston position set-points, m, shape (2n,), for the next period; returns what was applied."""

    def set_voltages(self, voltages: ArrayLike) -> Array:
        """Motor voltages held over the next period (bypasses the inner PID); simulation only."""
        raise UnsupportedCommand(f"{type(self).__name__} does not accept raw motor voltages")

    @abc.abstractmethod
    def advance(self) -> Measurement:
        """Run one control period with the commands in force and measure the arm at its end."""

    def privileged_state(self) -> dict[str, Array]:
        """Simulator-only ground truth (true curvatures, pressures); empty on hardware."""
        return {}

    def ground_truth(self) -> tuple[Array, Array] | None:
        """``(true curvatures, true markers)`` where the backend knows them (simulation), else None."""
        return None

    def safe_stop(self, reason: str) -> None:
        """Put every actuator in its safe state now (hardware: Motor Off), remembering ``reason``;
        the env calls it when it finds a measurement it cannot use. The simulator has nothing to do."""

    def close(self) -> None:
        """Release resources; hardware puts every actuator in its safe state."""
