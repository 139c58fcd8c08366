"""Old flat module paths (release 0.1), importable for one more release with a DeprecationWarning.

``import softarm_gym.benchmark`` gives the module ``softarm_gym.evaluation.suite`` itself
(the same object, so ``isinstance`` checks and monkeypatching work). A meta-path finder
rather than 20 stub files keeps the package root showing only its layers.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import math
import sys
import warnings
from types import ModuleType
from typing import Any

MOVED: dict[str, str] = {
    "cylinder": "physics.drive",
    "model": "physics.model",
    "sim": "physics.sim",
    "sensors": "physics.sensors",
    "measure": "evaluation.model_figures",
    "baseline": "control.classical",
    "calibration": "control.calibration",
    "vector": "envs.vector",
    "wrappers": "envs.wrappers",
    "render": "envs.render",
    "recording": "envs.recording",
    "benchmark": "evaluation.suite",
    "report": "evaluation.report",
    "plots": "evaluation.plots",
    "reproduction": "evaluation.reproduction",
    "fit_rig": "evaluation.fit_rig",
    "trajectories": "evaluation.trajectories",
    "bench": "evaluation.speed",
    "sb3": "training.sb3",
    "policy_io": "policies.format",
    "training.policy_io": "policies.format",
    "hardware.emulator": "emulation.emulator",
    "hardware.latency": "emulation.latency",
    "sysid.logs": "envs.runlog",
    "physics.realism": "realism",
}
"""Old module name (under ``softarm_gym.``) -> its new path. ``envs``, ``control`` and ``training``
became packages that re-export what the old modules held."""

MOVED_NAMES: dict[str, str] = {
    **{
        f"training.{name}": f"training.runs:{name}"
        for name in ("train_parser", "prepare_run", "run_name", "make_vec_env", "AtomicCheckpoint", "TaskMetrics")
    },
    **{
        f"training.{name}": f"policies.learned:{name}"
        for name in ("SHIPPED_POLICY", "LearnedPolicy", "check_model_matches", "ModelMismatch")
    },
    "training.learned_spec": "evaluation.suite:learned_spec",
    "hardware.make_rig_env": "envs.rig:make_rig_env",
    "hardware.rig.make_rig_env": "envs.rig:make_rig_env",
    "hardware.calibrate": "hardware.calibration:calibrate_rig",
    "hardware.calibration.calibrate": "hardware.calibration:calibrate_rig",
    "backend.agonist": "_compat:_agonist",
    "backend.antagonist": "_compat:_antagonist",
    "kinematics.wrap_scalar": "_compat:_wrap_scalar",
    "physics.sensors.mocap_frame": "physics.sensors:measure_markers",
    **{f"envs.vector.{task}VectorEnv": f"envs.vector:_{task}VectorEnv" for task in ("Curvature", "Reach", "PathTrack")},
}
"""Names release 0.1 exported that moved or went: ``<module>.<name>`` (under ``softarm_gym.``) ->
``<module>:<name>`` of what replaces it. The module's ``__getattr__`` calls :func:`moved_name`; the
target is imported by name at first use, so a deprecated path adds no import arrow between layers."""


_HINTS = {
    "backend.agonist": "the agonist of segment i is cylinder 2 i",
    "backend.antagonist": "the antagonist of segment i is cylinder 2 i + 1",
    "kinematics.wrap_scalar": "use softarm_gym.kinematics.wrap_angle",
    **{
        f"envs.vector.{task}VectorEnv": f"use gym.make_vec(id, num_envs) or SoftArmVectorEnv(num_envs, {task}Env)"
        for task in ("Curvature", "Reach", "PathTrack")
    },
}
"""What to use instead, where the replacement is not one name."""


def moved_name(module: str, name: str) -> object:
    """The replacement of ``module.name`` with a DeprecationWarning; AttributeError if it never existed."""
    short = module.removeprefix("softarm_gym.")
    target = MOVED_NAMES.get(f"{short}.{name}")
    if target is None:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    path, _, attr = target.partition(":")
    instead = _HINTS.get(f"{short}.{name}") or f"use softarm_gym.{path}.{attr}"
    warnings.warn(
        f"{module}.{name} is deprecated and goes in the next release; {instead}", DeprecationWarning, stacklevel=3
    )
    return getattr(importlib.import_module(f"softarm_gym.{path}"), attr)


def private_method(name: str) -> Any:
    """A public method of release 0.1 that became private (``name`` without its underscore): calls
    it with a DeprecationWarning."""

    def method(self: Any, *args: Any, **kwargs: Any) -> Any:
        warnings.warn(
            f"{type(self).__name__}.{name.lstrip('_')} is private from 0.2 on ({name}) and goes in the next release",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(self, name)(*args, **kwargs)

    method.__name__ = name.lstrip("_")
    return method


def _agonist(segment: int) -> int:
    """Index of the cylinder that bends ``segment`` to negative curvature (0.1: ``backend.agonist``)."""
    return 2 * segment


def _antagonist(segment: int) -> int:
    """Index of the cylinder that bends ``segment`` to positive curvature (0.1: ``backend.antagonist``)."""
    return 2 * segment + 1


def _wrap_scalar(angle: float) -> float:
    """One angle wrapped to (-pi, pi] (0.1: ``kinematics.wrap_scalar``; use ``kinematics.wrap_angle``)."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, target: str) -> None:
        self.target = target

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(
            f"{spec.name} moved to {self.target}; the old path goes in the next release",
            DeprecationWarning,
            stacklevel=4,
        )
        return importlib.import_module(self.target)

    def exec_module(self, module: ModuleType) -> None:
        pass  # already executed under its new name


class _MovedModuleFinder(importlib.abc.MetaPathFinder):
    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        package, _, name = fullname.partition(".")
        if package != "softarm_gym" or name not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(f"softarm_gym.{MOVED[name]}"))


def install() -> None:
    if not any(isinstance(finder, _MovedModuleFinder) for finder in sys.meta_path):
        sys.meta_path.append(_MovedModuleFinder())
