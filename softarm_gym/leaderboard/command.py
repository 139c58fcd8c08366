"""``softarm-gym leaderboard``: train algorithms x seeds x tiers x {ideal, rig-grade}, score every final
policy, aggregate with rliable and write the leaderboard.

    softarm-gym leaderboard                                  # the whole protocol (docs/boards/full)
    softarm-gym leaderboard --algos ppo bc --tiers medium --seeds 2 --budget ppo=2000 --out /tmp/lb
    softarm-gym leaderboard --task path --algos ppo residual_memory_ppo --tiers medium --medium-seeds 3 ...
    softarm-gym leaderboard --address auto ...               # on a Ray cluster

Cells run as Ray tasks (as many CPUs each as their training keeps busy: the config's ``workers``;
the same Ray machinery as ``softarm-gym sweep``), each in its own process; ``--num-cpus 1`` runs
them one at a time. A cell's result is kept in
``<work>/<cell>/cell.json`` and reused by a later call with the same budget and scoring, so an
interrupted leaderboard resumes, and a new algorithm or seed costs only its own cells; a call with
another scoring (``--n-rigs``, ``--per-rig``, ``--n-targets``) rescores the finished runs without
training them again (and replaces their results: give it its own ``--work`` copy to keep both).
``--aggregate-only`` rewrites the tables from the kept cells. ``--from-board docs/boards/NAME`` keeps the
cells a committed board records (its ``leaderboard.json`` holds every cell's result), so that a fresh clone
adds seeds to it without training the others again, and with the final policies a board keeps, rescores it
under another scoring (boards written before policies were kept hold none: their cells keep their
scoring). ``--task path`` runs the same protocol
on path tracking (``SoftArm-PathTrack-<Tier>-v1``, scored on random paths:
:mod:`softarm_gym.leaderboard.tasks`); a board holds one task, and a work folder may hold both (a path
cell's name says its task). Outputs: ``<out>/leaderboard.md``,
``<out>/leaderboard.json``, ``<out>/img/leaderboard_<tier>.png`` (performance profiles) and
``<out>/policies/<cell>/`` (every learned cell's final policy, pickle-free: ``--from-board`` puts them back,
so that another scoring rescores a committed board without training it again). Without
``--out`` the whole protocol writes ``docs/boards/full/`` and a part of it (other algorithms, tiers, seeds,
budgets or scoring) ``<work>/board/``: a partial run never replaces a committed board unless asked to.
``docs/leaderboard.md``'s table is the summary of the committed boards (:mod:`softarm_gym.leaderboard.summary`).
Needs the ``bench`` extra (``pip install "softarm-gym[bench]"``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from softarm_gym._cli import command_parser
from softarm_gym._extras import require
from softarm_gym._files import read_json_object
from softarm_gym.leaderboard.policies import keep as keep_policies
from softarm_gym.leaderboard.policies import restore as restore_policies
from softarm_gym.leaderboard.protocol import BASELINES, Cell, cell_processes, default_budgets, learners
from softarm_gym.leaderboard.scoring import Scoring
from softarm_gym.leaderboard.tasks import TASKS, board_task

__all__ = ["FULL_BOARD", "plan", "adopt", "main"]

FULL_BOARD = "docs/boards/full"
"""Where the whole protocol's board goes without ``--out`` (one of the boards ``docs/leaderboard.md`` summarizes)."""


def plan(
    algos: list[str],
    tiers: list[str],
    realisms: list[str],
    seeds: int,
    medium_seeds: int,
    budgets: dict[str, int],
    task: str = "reach",
) -> list[Cell]:
    """Every cell of the protocol: learners x tiers x models x seeds, then the baselines once per model."""
    cells = [
        Cell(a, t, r, s, budgets[a], task)
        for a in algos
        if a not in BASELINES
        for t in tiers
        for r in realisms
        for s in range(medium_seeds if t == "medium" else seeds)
    ]
    cells += [Cell(a, tiers[0], r, 0, task=task) for a in BASELINES for r in realisms]
    return cells


def default_algos(task: str) -> list[str]:
    """Every learner that can run ``task`` (``bc`` needs the task's datasets)."""
    return [a for a in learners() if a != "bc" or board_task(task).datasets]


def _parse_budgets(items: list[str]) -> dict[str, int]:
    budgets = default_budgets()
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in budgets or not value.isdigit() or int(value) < 1:
            raise SystemExit(f"--budget expects ALGO=N with ALGO in {tuple(budgets)}, got {item!r}")
        budgets[key] = int(value)
    return budgets


def _kept(cell: Cell, work: Path, scoring: Scoring) -> dict[str, Any] | None:
    path = work / cell.name / "cell.json"
    if not path.is_file():
        return None
    try:
        result = read_json_object(path, "cell result", allow_nan=True)
    except ValueError:
        return None  # a cell killed while writing its result: run it again
    same = result.get("cell") == cell.to_dict() and result.get("scoring") == scoring.to_dict()
    if same:
        check_result(result, path)
    return result if same else None


def adopt(boards: list[Path], work: Path) -> tuple[list[str], list[str]]:
    """Write the cells a committed board records (``<board>/leaderboard.json``) into ``work`` as kept results,
    so that a fresh clone adds seeds to a board without training its other cells again, with the final policies
    the board keeps (:mod:`softarm_gym.leaderboard.policies`: another scoring then rescores them). Every cell is
    checked as a kept result before any is written; a cell ``work`` already holds is left alone, and an
    unfinished run of an adopted cell is set aside (:func:`_set_aside`). Returns the names adopted and those
    whose policies were restored."""
    recorded: dict[str, dict[str, Any]] = {}
    origin: dict[str, Path] = {}
    for board in boards:
        path = Path(board) / "leaderboard.json" if Path(board).is_dir() else Path(board)
        records = read_json_object(path, "leaderboard", allow_nan=True).get("cells")
        if not isinstance(records, list):
            raise ValueError(f"{path}: 'cells' must be a list of cell results")
        for i, record in enumerate(records):
            cell = _recorded_cell(record, f"{path}: cells[{i}]")
            check_result(record, path)
            recorded.setdefault(cell.name, record)
            origin.setdefault(cell.name, path.parent)
    names, restored = [], []
    for name, record in recorded.items():
        target = work / name / "cell.json"
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            _set_aside(target.parent / "run")
            target.write_text(json.dumps(record, indent=1))
            restored += restore_policies(origin[name], [name], work)
            names.append(name)
    return names, restored


def _set_aside(run: Path) -> None:
    """Move the run of a cell without a result (training stopped before it ended) to ``run.unfinished``, replacing
    an older one: the adopted result is the board's, so a later rescoring must score the board's policy, never
    this run's (the learners would discard it before training again anyway)."""
    if not (run.exists() or run.is_symlink()):
        return
    aside = run.with_name("run.unfinished")
    if aside.is_symlink() or aside.is_file():
        aside.unlink()
    elif aside.exists():
        shutil.rmtree(aside)
    run.rename(aside)
    print(f"{run.parent.name}: unfinished run set aside as {aside.name}; the board's result is adopted", flush=True)


def _recorded_cell(record: Any, where: str) -> Cell:
    if not (isinstance(record, dict) and isinstance(record.get("cell"), dict)):
        raise ValueError(f"{where} must be a cell result with its 'cell'")
    if not isinstance(record.get("scoring"), dict):
        raise ValueError(f"{where} must name its scoring")
    try:
        cell = Cell(**record["cell"])
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: {err}") from None
    if cell.to_dict() != record["cell"]:
        raise ValueError(f"{where}: 'cell' must be written as the leaderboard writes it, {cell.to_dict()}")
    return cell


def check_result(result: dict[str, Any], path: Path) -> None:
    """A kept result is data from a folder: its scores must be what scoring writes (per split, one
    case name, a non-negative or NaN error and a fault flag per case) before a table is built on them."""
    _check_scores(result.get("scores"), path, "scores")
    curve = result.get("curve", [])
    if not isinstance(curve, list):
        raise ValueError(f"{path}: curve must be a list of points")
    for i, point in enumerate(curve):
        if not (isinstance(point, dict) and type(point.get("steps")) is int and point["steps"] > 0):
            raise ValueError(f"{path}: curve[{i}] must hold a positive number of env steps")
        _check_scores(point.get("scores"), path, f"curve[{i}].scores")
    wall = result.get("train_wall_s")
    if not _error_value(wall) or wall != wall:  # NaN is no time
        raise ValueError(f"{path}: train_wall_s must be a time >= 0, got {wall!r}")


def _check_scores(scores: Any, path: Path, where: str) -> None:
    if not isinstance(scores, dict) or set(scores) != {"targets", "shifted"}:
        raise ValueError(f"{path}: {where} must hold the splits 'targets' and 'shifted' (delete the folder to rerun)")
    for split, data in scores.items():
        if not isinstance(data, dict):
            raise ValueError(f"{path}: {where}.{split} must be a mapping")
        cases = data.get("cases")
        if not (isinstance(cases, list) and cases and all(isinstance(c, str) for c in cases)):
            raise ValueError(f"{path}: {where}.{split}.cases must be a non-empty list of names")
        for key in ("pos_error_cm", "rot_error_deg"):
            values = data.get(key)
            if not (isinstance(values, list) and len(values) == len(cases) and all(map(_error_value, values))):
                raise ValueError(f"{path}: {where}.{split}.{key} must be {len(cases)} errors >= 0 (or NaN)")
        faulted = data.get("faulted")
        if not (isinstance(faulted, list) and len(faulted) == len(cases) and all(type(f) is bool for f in faulted)):
            raise ValueError(f"{path}: {where}.{split}.faulted must be {len(cases)} true/false flags")


def _error_value(value: Any) -> bool:
    """A number >= 0 and finite, or NaN (a case without a measurement)."""
    return type(value) in (int, float) and (math.isnan(value) or 0 <= value < math.inf)


def _run_cell(cell: dict, work: str, scoring: dict) -> dict:
    """One cell in its own process (executed as a Ray task): its result, or its error."""
    cmd = [sys.executable, "-m", "softarm_gym.leaderboard.protocol", json.dumps(cell), work, json.dumps(scoring)]
    start = time.time()
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "SOFTARM_GYM_PROGRESS": "0"})
    out: dict[str, Any] = {"exit": proc.returncode, "wall_s": round(time.time() - start, 1)}
    if proc.returncode != 0:
        out["error"] = (proc.stderr.strip().splitlines() or ["no output"])[-1][:400]
    return out


def _prepare_datasets(cells: list[Cell]) -> None:
    """BC cells share their dataset: make each one once, before the cells run in parallel."""
    from softarm_gym.offline.learner import bc_dataset

    for tier, realism, episodes in sorted({(c.tier, c.realism, c.budget) for c in cells if c.algo == "bc"}):
        data = bc_dataset(tier, realism, episodes)
        print(f"dataset {data.spec.dataset_id}: {episodes} episodes", flush=True)


def _schedule(todo: list[Cell], work: Path, scoring: Scoring, address: str | None, num_cpus: int | None) -> None:
    require("ray", "sweep")
    import ray

    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    task = ray.remote(_run_cell)
    cpus = max(int(ray.cluster_resources().get("CPU", 1)), 1)
    pending = {
        task.options(num_cpus=min(cell_processes(c, work / c.name), cpus)).remote(
            c.to_dict(), str(work), scoring.to_dict()
        ): c
        for c in todo
    }
    print(f"{len(todo)} cells on {ray.cluster_resources().get('CPU', 0):.0f} CPUs", flush=True)
    failed = []
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        cell = pending.pop(done[0])
        result = ray.get(done[0])
        status = result.get("error") or "ok"
        print(f"{cell.name}: {status} [{result['wall_s']} s]", flush=True)
        if result["exit"] != 0:
            failed.append(cell.name)
    ray.shutdown()
    if failed:
        raise SystemExit(f"{len(failed)} cell(s) failed: {', '.join(failed)} (rerun to retry them)")


def _whole_protocol(args: argparse.Namespace, parser: argparse.ArgumentParser) -> bool:
    """Whether every option that decides the cells or their scoring is at its default (the committed board)."""
    keys = (
        "task",
        "algos",
        "tiers",
        "realism",
        "seeds",
        "medium_seeds",
        "budget",
        "n_targets",
        "n_rigs",
        "per_rig",
        "curve_points",
    )
    return all(getattr(args, k) == parser.get_default(k) for k in keys)


def default_out(argv: list[str]) -> str:
    """Where ``argv``'s board is written when it names no ``--out``."""
    p = parser()
    args = p.parse_args(argv)
    return args.out if args.out is not None else _default_out(args, p)


def _default_out(args: argparse.Namespace, p: argparse.ArgumentParser) -> str:
    return FULL_BOARD if _whole_protocol(args, p) else str(Path(args.work) / "board")


def parser() -> argparse.ArgumentParser:
    p = command_parser("softarm-gym leaderboard", __doc__)
    p.add_argument("--task", default="reach", choices=list(TASKS), help="what the cells learn (one task a board)")
    p.add_argument("--algos", nargs="+", default=None, choices=learners(), help="default: every learner of the task")
    p.add_argument("--tiers", nargs="+", default=["easy", "medium", "hard"], choices=["easy", "medium", "hard"])
    p.add_argument("--realism", nargs="+", default=["ideal", "rig"], choices=["ideal", "rig"])
    p.add_argument("--seeds", type=int, default=3, help="seeds per cell (tiers other than medium)")
    p.add_argument("--medium-seeds", type=int, default=5, help="seeds per cell on the medium tier")
    p.add_argument("--budget", action="append", default=[], metavar="ALGO=N", help="override a default budget")
    p.add_argument("--n-targets", type=int, default=Scoring.n_targets, help="random targets per policy")
    p.add_argument("--n-rigs", type=int, default=Scoring.n_rigs, help="shifted rigs per policy")
    p.add_argument("--per-rig", type=int, default=Scoring.per_rig, help="random targets per shifted rig")
    p.add_argument("--curve-points", type=int, default=Scoring.curve_points, help="learning-curve points of every run")
    p.add_argument("--work", default="runs/leaderboard", help="folder of the cells' runs and results")
    p.add_argument(
        "--out",
        default=None,
        help="folder of leaderboard.md, leaderboard.json and img/ (default: docs/boards/full for the whole protocol, "
        "<work>/board for a part of it, so that a partial run cannot replace the committed board)",
    )
    p.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    p.add_argument("--aggregate-only", action="store_true", help="only rewrite the tables from kept cells")
    p.add_argument(
        "--from-board",
        nargs="+",
        default=[],
        metavar="BOARD",
        help="keep the cells these committed boards record (their folder or leaderboard.json) as results in --work",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if args.out is None:
        args.out = _default_out(args, p)
    require("rliable", "bench")
    require("minari", "offline")

    scoring = Scoring(args.n_targets, args.n_rigs, args.per_rig, args.curve_points)
    algos = default_algos(args.task) if args.algos is None else args.algos
    try:
        budgets = _parse_budgets(args.budget)
        cells = plan(algos, args.tiers, args.realism, args.seeds, args.medium_seeds, budgets, args.task)
    except ValueError as err:
        raise SystemExit(f"softarm-gym leaderboard: {err}") from None
    work = Path(args.work).resolve()
    os.environ.setdefault("MINARI_DATASETS_PATH", str(work / "datasets"))  # the BC cells' datasets, inherited
    try:
        adopted, restored = adopt([Path(b) for b in args.from_board], work)
    except (OSError, ValueError) as err:
        raise SystemExit(f"softarm-gym leaderboard: --from-board: {err}") from None
    if adopted:
        boards = " ".join(args.from_board)
        print(f"kept {len(adopted)} cell(s) from {boards}, {len(restored)} with policies", flush=True)
    todo = [c for c in cells if _kept(c, work, scoring) is None]
    if todo and args.aggregate_only:
        raise SystemExit(f"--aggregate-only: {len(todo)} cell(s) have no result yet, e.g. {todo[0].name}")
    start = time.perf_counter()
    if todo:
        _prepare_datasets(todo)
        _schedule(todo, work, scoring, args.address, args.num_cpus)
    results = [r for c in cells if (r := _kept(c, work, scoring)) is not None]
    from softarm_gym.leaderboard.report import write_report

    given = argv if argv is not None else sys.argv[1:]
    # the command that reproduces the results (an --aggregate-only call only rewrites them)
    command = "softarm-gym leaderboard " + " ".join(a for a in given if a != "--aggregate-only")
    write_report(results, args.tiers, Path(args.out), command.strip(), time.perf_counter() - start, args.task)
    keep_policies(results, work, Path(args.out))
    print(f"wrote {Path(args.out) / 'leaderboard.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
