"""The leaderboard's tasks: what a cell trains on and which cases score it, one entry per task.

============  ==============================  ===========================  =========================
task          trains on                       scored on (each split)       error of a case
============  ==============================  ===========================  =========================
reach         ``SoftArm-Reach-<Tier>-v1``     random reachable targets     true, over the sixth second
path          ``SoftArm-PathTrack-<Tier>-v1`` random reachable paths       true, mean after the first 5 s
============  ==============================  ===========================  =========================

(and the ``-Rig-v1`` twins for rig-grade cells). A board holds the cells of one task; a new task is one entry
here, its trial in :mod:`softarm_gym.evaluation.suite`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from softarm_gym.evaluation import suite

__all__ = ["BoardTask", "TASKS", "board_task"]


@dataclass(frozen=True)
class BoardTask:
    """One task of the leaderboard."""

    family: str
    """The tiered env family a cell trains on: ``<family>-<Tier>[-Rig]-v1``."""
    eval_env_id: str
    """The env the cases run on (with :attr:`eval_kwargs`, the policy's own options and the case's model)."""
    trial: Callable[..., tuple[dict, dict]]
    """``trial(env, policy, seed, split, case) -> (row, log)``: one case from rest (a suite trial)."""
    first_seed: int
    """The seed of the ``targets`` split's first case (the suite's seeds of that part)."""
    case: str
    """A case's name stem (``target3``, ``rig2-path1``)."""
    eval_kwargs: dict[str, Any] = field(default_factory=dict)
    """The evaluation env's own options (a path task's ``path="random"``)."""
    datasets: bool = False
    """Whether the tier has Minari datasets for the ``bc`` learner (:mod:`softarm_gym.offline`)."""
    cases: str = "random reachable targets"
    """What a split's cases are (the board's text)."""
    error: str = "the true position error averaged over the sixth second"
    """How a case's error is taken (the board's text)."""


TASKS = {
    "reach": BoardTask(
        "SoftArm-Reach", "SoftArm-Reach-v0", suite._reach_trial, suite.SEEDS["random_reach"], "target",
        datasets=True,
    ),
    "path": BoardTask(
        "SoftArm-PathTrack", "SoftArm-PathTrack-v0", suite._path_trial, suite.SEEDS["random_path"], "path",
        eval_kwargs={"path": "random"}, cases="random reachable paths",
        error=f"the true position error averaged over the path after its first {suite.PATH_AFTER_S:.0f} s",
    ),
}  # fmt: skip


def board_task(name: str) -> BoardTask:
    if name not in TASKS:
        raise ValueError(f"task must be one of {tuple(TASKS)}, got {name!r}")
    return TASKS[name]
