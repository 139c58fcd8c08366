"""The interface every arm backend implements: the MuJoCo simulator and the real rig.

Envs, tasks and controllers talk only to this interface, so they never know
which one they drive (the dm_control Physics / Task / Environment split).

Cylinder order, used everywhere: cylinder ``2 i`` is segment i's *agonist*
(pressurizing it bends the segment to negative curvature), ``2 i + 1`` its
*antagonist* (positive curvature). Rest is piston position 0.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Measurement",
    "Backend",
    "BatchedBackend",
    "PeriodBatch",
    "SequentialBatch",
    "BackendFault",
    "SimulationDiverged",
    "UnsupportedCommand",
]

Array = NDArray[np.float64]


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
    """An arm that can be reset, commanded and measured once per control period.

    Everything an env, a vector env, a controller or a calibration uses is declared here;
    the optional parts have defaults that say "not available" (raw voltages, rig instances,
    ground truth, a scene to draw), and batched stepping is the optional capability
    :class:`BatchedBackend`.
    """

    n_segments: int
    segment_length: float
    """m"""
    base_angle: float
    """Tangent angle of the arm at its base, rad."""
    stroke: float
    """Piston stroke, m (targets are in [0, stroke])."""
    control_period: float
    """s"""
    supports_instances: ClassVar[bool] = False
    """Whether :meth:`apply_instance` can set a rig instance (the simulator)."""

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

    def apply_instance(self, instance: Any) -> None:
        """Give the arm the non-idealities of a :class:`~softarm_gym.realism.RigInstance`
        (None: the ideal arm); only where :attr:`supports_instances`."""
        raise UnsupportedCommand(f"{type(self).__name__} is a physical arm: it cannot take a rig instance")

    def scene(self) -> tuple[Any, Any] | None:
        """``(mujoco.MjModel, mujoco.MjData)`` at the current state, to draw; None where there is
        no model behind the backend (the env then draws the arm from its curvature estimate)."""
        return None

    def describe(self) -> dict[str, Any]:
        """What the backend says about itself in a run log: its class by default; the simulator adds
        its true parameters and rig instance, the rig its port and actuator devices."""
        return {"backend": type(self).__name__}

    def safe_stop(self, reason: str) -> None:
        """Put every actuator in its safe state now (hardware: Motor Off), remembering ``reason``;
        the env calls it when it finds a measurement it cannot use. The simulator has nothing to do."""

    def close(self) -> None:
        """Release resources; hardware puts every actuator in its safe state."""


class PeriodBatch(abc.ABC):
    """One control period of many arms, run together: :meth:`begin` for every arm that steps,
    one :meth:`run`, then :meth:`end` for each of them."""

    @abc.abstractmethod
    def begin(self, arm: int) -> None:
        """Run arm ``arm``'s commands up to the shared part of the period."""

    @abc.abstractmethod
    def run(self) -> None:
        """The shared part: every arm's period at once."""

    @abc.abstractmethod
    def end(self, arm: int) -> Measurement:
        """Finish arm ``arm``'s period and measure it (may raise :class:`BackendFault`)."""

    def close(self) -> None:
        """Release the batch's resources (thread pools, buffers)."""


class BatchedBackend(Backend):
    """The optional capability of advancing many arms of one kind together (the simulator:
    one ``mujoco.rollout`` call on a thread pool). The vector env uses it when its arms'
    backends are all of one such class and steps them one by one with :meth:`advance`
    otherwise (:class:`SequentialBatch`). Another physics engine for the simulated arm
    subclasses :class:`softarm_gym.physics.sim.SimBatch` (see its docstring)."""

    @classmethod
    @abc.abstractmethod
    def batch(cls, backends: Sequence[BatchedBackend], num_threads: int) -> PeriodBatch:
        """A :class:`PeriodBatch` over ``backends`` (all of this class, built alike)."""


class SequentialBatch(PeriodBatch):
    """Any backends, one after another: what the vector env does without :class:`BatchedBackend`."""

    def __init__(self, backends: Sequence[Backend]) -> None:
        self.backends = list(backends)

    def begin(self, arm: int) -> None:
        pass

    def run(self) -> None:
        pass

    def end(self, arm: int) -> Measurement:
        return self.backends[arm].advance()


def __getattr__(name: str) -> object:
    from softarm_gym import _compat  # names release 0.1 had here

    return _compat.moved_name(__name__, name)
