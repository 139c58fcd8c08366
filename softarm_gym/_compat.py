"""Old flat module paths (release 0.1), importable for one more release with a DeprecationWarning.

``import softarm_gym.benchmark`` gives the module ``softarm_gym.evaluation.suite`` itself
(the same object, so ``isinstance`` checks and monkeypatching work). A meta-path finder
rather than 20 stub files keeps the package root showing only its layers.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

MOVED: dict[str, str] = {
    "cylinder": "physics.drive",
    "model": "physics.model",
    "sim": "physics.sim",
    "sensors": "physics.sensors",
    "realism": "physics.realism",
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
    "policy_io": "training.policy_io",
}
"""Old module name (under ``softarm_gym.``) -> its new path. ``envs``, ``control`` and ``training``
became packages that re-export what the old modules held."""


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
