"""The leaderboard's cells: one algorithm, tier, model and seed, trained at a stated budget and scored.

The algorithms are the registered learners (:mod:`softarm_gym.learning`; each is one file that trains,
saves and loads its policy) and two baselines that do not learn. The package's:

============  =================================================================  ==============
algo          what one cell does                                                 budget unit
============  =================================================================  ==============
ppo           PPO from scratch on the tier's env (``softarm-gym train``)         env steps
sac           SAC from scratch on the tier's env                                 env steps
residual_ppo  PPO learning a correction (scale 0.2) to the classical baseline    env steps
bc            behaviour cloning of the noisy-expert Minari dataset of the tier   dataset episodes
classical     the tuned classical stack, self-calibrated (no training; one run)  -
paper         the paper's stack as published: Alg. 1 and a pure PI (one run)    -
random        uniform random actions (one run)                                   -
============  =================================================================  ==============

The env of a cell is ``SoftArm-Reach-<Tier>-v1`` (``ideal``) or its ``-Rig-v1`` twin (``rig``:
a new rig instance every reset; residual runs draw from a pool of 8 instances,
``rig_pool=8``, so that the baseline inside calibrates each arm once, as a lab with 8
arms would). Hyperparameters are the tier config's (``softarm_gym/training/configs``);
the final policy of every run is scored (no evaluation-based model selection). A cell of the ``path``
task (:mod:`softarm_gym.leaderboard.tasks`) trains on ``SoftArm-PathTrack-<Tier>-v1`` (or its twin)
instead and is scored on random paths; a board holds the cells of one task.
A finished cell (its ``cell.json``) is rescored from its pickle-free policy; an unfinished one
is trained again from the start, never resumed from its pickled checkpoint.

Learning curves: a learner that trains through ``softarm-gym train`` saves its policy at the scoring's
``curve_points`` evenly spaced points of the budget (``--curve-points``, 10 by default), and each is scored on
the fixed cases of :meth:`Scoring.curve` (a subset of the cells' cases: the same seeds), kept in ``cell.json``
under ``curve``. The final policy and the curve's points are scored over the processes the cell trained with.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from softarm_gym._files import read_json_object
from softarm_gym.envs.registration import EnvId
from softarm_gym.leaderboard.scoring import Scoring, score
from softarm_gym.leaderboard.tasks import board_task
from softarm_gym.learning import TrainRequest, learner, learner_names
from softarm_gym.tasks.tiers import tier as check_tier

__all__ = [
    "BASELINES",
    "learners",
    "calibrates",
    "default_budgets",
    "Cell",
    "run_cell",
    "score_policy",
    "cell_processes",
    "env_id",
]

BASELINES = ("classical", "paper", "random")
"""Rows that do not learn: the tuned classical stack (the strongest classical controller), the paper's stack
as published, and uniform random actions."""
CALIBRATING_BASELINES = ("classical",)
"""The baselines that calibrate each arm through the env (the paper's stack assumes the default map)."""


def learners() -> tuple[str, ...]:
    """The learning methods a cell may run: every registered learner (:mod:`softarm_gym.learning`)."""
    return learner_names()


def calibrates(algo: str) -> bool:
    """Whether ``algo``'s policy calibrates each arm through the env (:attr:`Learner.calibrates`; checked at every
    scoring, :func:`softarm_gym.leaderboard.scoring.score`)."""
    if algo in BASELINES:
        return algo in CALIBRATING_BASELINES
    return learner(algo).calibrates


def default_budgets() -> dict[str, int]:
    return {name: learner(name).default_budget for name in learner_names()}


def env_id(tier: str, realism: str, task: str = "reach") -> str:
    return EnvId(board_task(task).family, tier, realism == "rig", 1).format()


@dataclass(frozen=True)
class Cell:
    """One run of the leaderboard."""

    algo: str
    tier: str
    realism: str
    seed: int
    budget: int = 0
    task: str = "reach"

    def __post_init__(self) -> None:
        if self.algo not in learners() + BASELINES:
            raise ValueError(f"algo must be one of {learners() + BASELINES}, got {self.algo!r}")
        if not board_task(self.task).datasets and self.algo == "bc":
            raise ValueError(f"bc learns from a tier's dataset, and the {self.task} task has none")
        check_tier(self.tier)
        if self.realism not in ("ideal", "rig"):
            raise ValueError(f"realism must be 'ideal' or 'rig', got {self.realism!r}")
        if self.algo not in BASELINES and self.budget < 1:
            raise ValueError(f"{self.algo} needs a positive budget, got {self.budget!r}")

    @property
    def name(self) -> str:
        tier = self.tier if self.task == "reach" else f"{self.task}-{self.tier}"
        return f"{self.algo}__{tier}__{self.realism}__{self.seed}"

    @property
    def env_id(self) -> str:
        return env_id(self.tier, self.realism, self.task)

    def to_dict(self) -> dict[str, Any]:
        """The cell as ``cell.json`` records it (a reach cell without its task: as before tasks existed, so that
        earlier results are kept)."""
        out = asdict(self)
        if self.task == "reach":
            del out["task"]
        return out


def run_cell(cell: Cell, work: Path, scoring: Scoring) -> dict[str, Any]:
    """Train (if the algorithm learns) and score one cell; writes and returns ``<work>/<cell>/cell.json``."""
    folder = Path(work) / cell.name
    folder.mkdir(parents=True, exist_ok=True)
    trained_before = _trained(cell, folder)
    start = time.perf_counter()
    spec = _policy(cell, folder) if trained_before is not None else _train(cell, folder, scoring.curve_points)
    trained = time.perf_counter()
    scores, curve = _scores(cell, folder, scoring, spec)
    result = {
        "cell": cell.to_dict(),
        "env_id": cell.env_id,
        "scoring": scoring.to_dict(),
        "train_wall_s": trained_before if trained_before is not None else round(trained - start, 1),
        "score_wall_s": round(time.perf_counter() - trained, 1),
        "scores": scores,
        "curve": curve,
    }
    (folder / "cell.json").write_text(json.dumps(result, indent=1))
    return result


def _scores(cell: Cell, folder: Path, scoring: Scoring, spec: Any) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The final policy's scores and the run's learning curve: each saved point's scores on the cases of
    ``scoring.curve()`` (kept from an earlier result of the same cell and scoring; [] for a baseline or a learner
    that saves none). The points are scored over the processes the cell trained with: each is scored alone on
    fixed seeds, so the figures are those of one process (test)."""
    from softarm_gym.training.runs import curve_points

    kept = _kept_curve(cell, folder, scoring)
    points = [] if kept is not None or cell.algo in BASELINES else curve_points(folder / "run")
    workers = min(cell_processes(cell, folder), 1 + len(points))
    if workers <= 1:
        final = score(spec, cell.realism, scoring, cell.task, calibrates(cell.algo))
        curve = [{"steps": n, "scores": score_policy(cell, folder, f, scoring.curve())} for n, f in points]
        return final, kept if kept is not None else curve
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("spawn")  # no forked MuJoCo, torch or Ray state
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        later = pool.submit(_score_elsewhere, cell.to_dict(), str(folder), None, scoring.to_dict())
        parts = [(n, pool.submit(_score_elsewhere, cell.to_dict(), str(folder), str(f), scoring.curve().to_dict()))
                 for n, f in points]  # fmt: skip
        return later.result(), [{"steps": n, "scores": part.result()} for n, part in parts]


def _kept_curve(cell: Cell, folder: Path, scoring: Scoring) -> list[dict[str, Any]] | None:
    """The curve of an earlier result of the same cell and scoring, if it has one."""
    path = folder / "cell.json"
    if not path.is_file():
        return None
    try:
        earlier = read_json_object(path, "cell result", allow_nan=True)
    except ValueError:
        return None
    same = earlier.get("cell") == cell.to_dict() and earlier.get("scoring") == scoring.to_dict()
    return list(earlier["curve"]) if same and earlier.get("curve") else None


def score_policy(cell: Cell, folder: Path, policy_file: Path | None, scoring: Scoring) -> dict[str, Any]:
    """The scores of the cell's final policy (``policy_file`` None) or of one of its curve points."""
    return score(_policy(cell, folder, policy_file), cell.realism, scoring, cell.task, calibrates(cell.algo))


def _score_elsewhere(cell: dict[str, Any], folder: str, policy_file: str | None, scoring: dict[str, int]) -> Any:
    """:func:`score_policy` in a worker process (the policy is rebuilt there: its factory does not pickle)."""
    import os

    import torch

    os.environ.setdefault("MUJOCO_GL", "egl")
    torch.set_num_threads(1)  # as after training in the cell's own process: one core a worker
    point = None if policy_file is None else Path(policy_file)
    return score_policy(Cell(**cell), Path(folder), point, Scoring(**scoring))


def cell_processes(cell: Cell, folder: Path) -> int:
    """The CPUs a cell keeps busy (its training's worker processes; a baseline's evaluation: one)."""
    if cell.algo not in learners():
        return 1
    return learner(cell.algo).processes(request(cell, folder))


def _trained(cell: Cell, folder: Path) -> float | None:
    """The training wall time of this cell's finished run, if an earlier result (of any scoring) says it finished:
    a new scoring then rescores the same final policy instead of training again."""
    path = folder / "cell.json"
    if cell.algo in BASELINES or not path.is_file() or not (folder / "run" / "config.json").is_file():
        return None
    try:
        earlier = read_json_object(path, "cell result")
    except ValueError:
        return None
    return float(earlier["train_wall_s"]) if earlier.get("cell") == cell.to_dict() else None


def _train(cell: Cell, folder: Path, curve_points: int = 0) -> Any:
    from softarm_gym.evaluation.suite import classical_spec, random_spec

    if cell.algo == "classical":
        return classical_spec()
    if cell.algo == "paper":
        return classical_spec(segment_control="paper")
    if cell.algo == "random":
        return random_spec(seed=cell.seed)
    learner(cell.algo).train(request(cell, folder, curve_points))
    return _policy(cell, folder)


def request(cell: Cell, folder: Path, curve_points: int = 0) -> TrainRequest:
    """What a cell asks its learner for: its env, budget and seed, into ``<folder>/run``, with its learning
    curve's points."""
    run, options = Path(folder) / "run", {"curve_points": curve_points}
    return TrainRequest(cell.env_id, cell.budget, cell.seed, run, cell.tier, cell.realism, options)


def _policy(cell: Cell, folder: Path, policy_file: Path | None = None) -> Any:
    """The cell's final policy (or the curve point ``policy_file``) as a suite policy, with its env options."""
    from softarm_gym.evaluation.suite import PolicySpec
    from softarm_gym.policies.learned import policy_env_kwargs

    method, run = learner(cell.algo), Path(folder) / "run"
    config = read_json_object(run / "config.json", "run config") if (run / "config.json").is_file() else {}
    source = run if policy_file is None else policy_file
    return PolicySpec(
        cell.algo, "curvature", lambda env: method.policy(env, source, cell.algo), env_kwargs=policy_env_kwargs(config)
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m softarm_gym.leaderboard.protocol CELL_JSON WORK SCORING_JSON``: one cell (a Ray task runs this)."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    cell = Cell(**json.loads(args[0]))
    run_cell(cell, Path(args[1]), Scoring(**json.loads(args[2])))
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
