"""Registering a task as Gymnasium ids: the one call a new task needs besides its own file.

    import softarm_gym
    from softarm_gym.tasks import Task

    class HoldTask(Task): ...              # one file: targets, observation part, rewards

    softarm_gym.register_task("MyLab/SoftArm-Hold-v0", HoldTask)
    env = gym.make("MyLab/SoftArm-Hold-v0", control_mode="curvature", hold_time=2.0)
    envs = gym.make_vec("MyLab/SoftArm-Hold-v0", num_envs=8)

The task's constructor arguments become ``gym.make`` kwargs, the rest go to
:class:`~softarm_gym.envs.core.SoftArmEnv`; the episode length is the task's
``max_episode_steps``; the native vector env and a ``-Rig-v0`` twin (``realism="rig"``)
come with it.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from typing import Any

from gymnasium.envs.registration import WrapperSpec, register, registry
from gymnasium.vector import VectorEnv

from softarm_gym.tasks.base import Task

__all__ = ["register_task", "TaskEnvFactory", "rig_twin_id", "EnvId"]


def _load(entry: str | type) -> Any:
    if not isinstance(entry, str):
        return entry
    module, _, name = entry.partition(":")
    return getattr(importlib.import_module(module), name)


class TaskEnvFactory:
    """``factory(**kwargs)``: a :class:`SoftArmEnv` on a new ``task`` made from the kwargs the
    task's constructor takes. Picklable (the vector env sends it to its worker processes)."""

    def __init__(self, task: type[Task] | str) -> None:
        self.task = task

    def __call__(self, **kwargs: Any) -> Any:
        from softarm_gym.envs.core import SoftArmEnv

        task_class = _load(self.task)
        names = set(inspect.signature(task_class).parameters)
        task_kwargs = {k: kwargs.pop(k) for k in list(kwargs) if k in names}
        return SoftArmEnv(task_class(**task_kwargs), **kwargs)

    def __repr__(self) -> str:
        return f"TaskEnvFactory({self.task!r})"


class VectorFactory:
    """``factory(num_envs=N, **kwargs)``: the native vector env of ``env_factory`` arms (imported on use)."""

    def __init__(self, env_factory: Any) -> None:
        self.env_factory = env_factory

    def __call__(self, **kwargs: Any) -> VectorEnv:
        from softarm_gym.envs.vector import SoftArmVectorEnv

        return SoftArmVectorEnv(kwargs.pop("num_envs"), _load(self.env_factory), **kwargs)


_VECTOR_FACTORIES: dict[str, VectorFactory] = {}
"""The native vector env of each registered id, by attribute name: the specs name them as
``"softarm_gym.envs.registration:<name>"`` strings, so a spec stays JSON-serializable
(``EnvSpec.to_json``: Minari stores it with every dataset)."""


def __getattr__(name: str) -> Any:
    if name in _VECTOR_FACTORIES:
        return _VECTOR_FACTORIES[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _vector_entry_point(env_id: str, factory: Any) -> str:
    name = "native_vector_" + "".join(c if c.isalnum() else "_" for c in env_id)
    _VECTOR_FACTORIES[name] = VectorFactory(factory)
    return f"{__name__}:{name}"


TIER_SUFFIXES = ("-Easy", "-Medium", "-Hard")


@dataclass(frozen=True)
class EnvId:
    """The parts of a softarm id, the one place that knows how ids are spelled:
    ``[NS/]<task>[-<Tier>][-Rig]-v<version>`` (``SoftArm-Reach-Medium-Rig-v1``)."""

    task: str
    """The task with its namespace, ``"SoftArm-Reach"`` (its family: any tier, model or version)."""
    tier: str | None
    rig: bool
    version: int

    @classmethod
    def parse(cls, env_id: str) -> EnvId:
        name, dash, version = env_id.rpartition("-v")
        if not dash or not version.isdigit():
            raise ValueError(f"env id {env_id!r} must end in -v<version>")
        rig = name.endswith("-Rig")
        name = name.removesuffix("-Rig")
        tier = next((t for t in TIER_SUFFIXES if name.endswith(t)), None)
        return cls(name.removesuffix(tier or ""), None if tier is None else tier[1:].lower(), rig, int(version))

    def format(self, tier: str | None = None, rig: bool | None = None) -> str:
        """This id, or its sibling with another tier (``""``: none) or model."""
        tier = self.tier if tier is None else (tier or None)
        rig = self.rig if rig is None else rig
        return f"{self.task}{'-' + tier.title() if tier else ''}{'-Rig' if rig else ''}-v{self.version}"


def rig_twin_id(env_id: str) -> str:
    """``"NS/Name-v3"`` -> ``"NS/Name-Rig-v3"``."""
    return EnvId.parse(env_id).format(rig=True)


def register_task(
    env_id: str,
    task: type[Task] | str,
    *,
    env_class: type | str | None = None,
    max_episode_steps: int | None = None,
    rig_twin: bool = True,
    vector: bool = True,
    wrappers: tuple[str, ...] = (),
    **kwargs: Any,
) -> list[str]:
    """Register ``task`` (a :class:`~softarm_gym.tasks.Task` subclass, or ``"module:Class"``) as
    ``env_id`` for ``gym.make`` and ``gym.make_vec``; returns the ids registered.

    ``env_class``: a :class:`SoftArmEnv` subclass that builds the task itself (the shipped
    envs, whose docstrings are their manuals); by default the task's constructor kwargs
    are split off ``gym.make``'s. ``max_episode_steps``: default the task's own.
    ``rig_twin``: also register ``<name>-Rig-v<k>`` with ``realism="rig"``. ``vector``: the
    native vector env for ``gym.make_vec`` (False: Gymnasium's own, e.g. for a Dict
    observation). ``wrappers``: ``"module:Class"`` wrappers (without arguments) that ``gym.make`` puts outermost,
    after its TimeLimit. ``kwargs``: default env kwargs of the id.
    """
    task_class = _load(task)
    if not (isinstance(task_class, type) and issubclass(task_class, Task)):
        raise TypeError(f"task must be a softarm_gym Task subclass, got {task_class!r}")
    steps = task_class.max_episode_steps if max_episode_steps is None else max_episode_steps
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"max_episode_steps must be a positive int (the task's, or given), got {steps!r}")
    factory: Any = env_class if env_class is not None else TaskEnvFactory(task)
    twin = rig_twin_id(env_id)
    ids = [env_id] + ([twin] if rig_twin and twin != env_id else [])
    for variant, extra in zip(ids, ({}, {"realism": "rig"}), strict=False):  # the twin only if asked
        if variant in registry:
            raise ValueError(f"{variant} is already registered")
        register(
            id=variant,
            entry_point=factory,
            max_episode_steps=steps,
            vector_entry_point=_vector_entry_point(variant, factory) if vector else None,
            kwargs={**kwargs, **extra},
            additional_wrappers=tuple(WrapperSpec(w.rpartition(":")[2], w, {}) for w in wrappers),
        )
    return ids
