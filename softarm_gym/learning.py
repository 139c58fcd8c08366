"""The learner registry: every learning method the leaderboard, its model cards and ``softarm-gym train``
know, by name.

A method is one file: a :class:`Learner` subclass (how it trains, where its policy goes, how that policy
loads, what it is called in a model card, its budget unit and default budget; its hyperparameters live in
the training TOML under its ``config_table``), registered by an entry-point string, as Gymnasium registers
envs, so that this module (the bottom layer) imports no learner until one is used::

    from softarm_gym.learning import register_learner
    register_learner("mylab_es", "mylab.es:EvolutionStrategy")   # or the class itself
    # Cell("mylab_es", "medium", "ideal", 0, 5000); for ``softarm-gym leaderboard --algos mylab_es``
    # (cells in their own processes) declare it in your package's metadata instead:
    # [project.entry-points."softarm_gym.learners"]  mylab_es = "mylab.es:EvolutionStrategy"

The package's own: ``ppo``, ``sac``, ``sac_jax``, ``residual_ppo``, ``residual_memory_ppo``,
``residual_memory_ppo_20s`` (``softarm_gym/training/learners/``) and ``bc``
(``softarm_gym/offline/learner.py``).
"""

from __future__ import annotations

import abc
import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

__all__ = ["Learner", "TrainRequest", "register_learner", "learner", "learner_names"]


@dataclass(frozen=True)
class TrainRequest:
    """One training run: the env, the budget (in the learner's :attr:`Learner.budget_unit`), the seed and
    the folder the run goes to (it holds ``config.json`` and the policy when :meth:`Learner.train` returns)."""

    env_id: str
    budget: int
    seed: int
    run_dir: Path
    tier: str = "medium"
    realism: str = "ideal"
    options: dict[str, Any] = field(default_factory=dict)
    """Learner-specific settings of this run (for example ``progress``); unknown keys are the learner's to refuse."""


class Learner(abc.ABC):
    """A learning method. Subclasses set the class attributes and implement :meth:`train` and :meth:`policy`."""

    name: ClassVar[str]
    summary: ClassVar[str]
    """One sentence for a model card: what the method learns and from what."""
    budget_unit: ClassVar[str] = "env steps"
    default_budget: ClassVar[int]
    """What a leaderboard cell trains for by default (docs/leaderboard.md states each one's wall time)."""
    config_table: ClassVar[str | None] = None
    """The table of ``softarm_gym/training/configs/<env>.toml`` with its hyperparameters (None: none there)."""
    calibrates: ClassVar[bool] = False
    """Whether the method's policy calibrates each arm through the env (``calibration="auto"``, as the classical
    controller inside a residual does). The leaderboard pairs a calibrating row with a non-calibrating one only
    on the cases both meet alike (:mod:`softarm_gym.leaderboard.pairing`), and checks this at every scoring."""

    @abc.abstractmethod
    def train(self, request: TrainRequest) -> Path:
        """Train from scratch into ``request.run_dir`` (pickle-free policy files and ``config.json``);
        returns the run folder."""

    @abc.abstractmethod
    def policy(self, env: Any, run_dir: Path, name: str) -> Any:
        """The trained policy of ``run_dir`` for ``env`` (``predict(obs, state, episode_start, deterministic)``)."""

    def processes(self, request: TrainRequest) -> int:
        """How many processes the run keeps busy: the CPUs a scheduler gives it (the leaderboard's cells)."""
        return 1

    def command(self, request: TrainRequest) -> str | None:
        """The shell command that trains the same run alone (for a model card); None if there is none."""
        return None


_REGISTRY: dict[str, str | type[Learner]] = {
    "ppo": "softarm_gym.training.learners.ppo:PPOLearner",
    "sac": "softarm_gym.training.learners.sac:SACLearner",
    "sac_jax": "softarm_gym.training.learners.sac_jax:SACJaxLearner",
    "residual_ppo": "softarm_gym.training.learners.residual_ppo:ResidualPPOLearner",
    "residual_memory_ppo": "softarm_gym.training.learners.residual_memory_ppo:ResidualMemoryPPOLearner",
    "residual_memory_ppo_20s": "softarm_gym.training.learners.residual_memory_ppo_20s:ResidualMemoryPPO20sLearner",
    "recurrent_ppo": "softarm_gym.training.learners.recurrent_ppo:RecurrentPPOLearner",
    "residual_lstm_ppo": "softarm_gym.training.learners.residual_lstm_ppo:ResidualLSTMPPOLearner",
    "bc": "softarm_gym.offline.learner:BCLearner",
}
_RESERVED = ("classical", "random")


def register_learner(name: str, entry_point: str | type[Learner]) -> None:
    """Make ``name`` a learning method: ``entry_point`` is a :class:`Learner` subclass or ``"module:Class"``."""
    if not isinstance(name, str) or not name.isidentifier() or name in _RESERVED:
        raise ValueError(f"a learner name is an identifier other than {_RESERVED}, got {name!r}")
    if name in _REGISTRY:
        raise ValueError(f"learner {name!r} is already registered")
    if isinstance(entry_point, str) and ":" not in entry_point:
        raise ValueError(f"entry_point must be 'module:Class', got {entry_point!r}")
    if not isinstance(entry_point, str) and not (isinstance(entry_point, type) and issubclass(entry_point, Learner)):
        raise TypeError(f"entry_point must be a Learner subclass or 'module:Class', got {entry_point!r}")
    _REGISTRY[name] = entry_point


def _plugins() -> None:
    """Learners other packages declare under the ``softarm_gym.learners`` entry-point group
    (``mylab_es = "mylab.es:EvolutionStrategy"``), so that a leaderboard's cell processes know them too."""
    from importlib.metadata import entry_points

    for entry in entry_points(group="softarm_gym.learners"):
        _REGISTRY.setdefault(entry.name, entry.value)


def learner_names() -> tuple[str, ...]:
    """The registered learning methods, the package's first."""
    _plugins()
    return tuple(_REGISTRY)


def learner(name: str) -> Learner:
    """A new instance of the learner registered as ``name``."""
    if name not in _REGISTRY:
        _plugins()
    if name not in _REGISTRY:
        raise ValueError(f"unknown learner {name!r}; registered: {', '.join(_REGISTRY)}")
    entry = _REGISTRY[name]
    if isinstance(entry, str):
        module, _, attr = entry.partition(":")
        entry = getattr(importlib.import_module(module), attr)
    if not (isinstance(entry, type) and issubclass(entry, Learner)) or entry.name != name:
        raise TypeError(f"learner {name!r} must be a Learner subclass whose name is {name!r}, got {entry!r}")
    return entry()
