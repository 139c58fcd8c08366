"""A board's policies: every learned cell's final policy, pickle-free, kept next to its table.

``softarm-gym leaderboard`` copies each learned cell's final policy and its run config from
``<work>/<cell>/run/`` to ``<out>/policies/<cell>/`` (about 0.2 MB a cell). ``--from-board`` puts them back
into a fresh work folder with the cell's result, so that another scoring (``--n-rigs``, ``--per-rig``,
``--n-targets``) rescores a committed board's policies in a fresh clone instead of training them again. The
learning curve's policies stay in the run (2 MB a cell): a rescored cell from a board scores its final policy
only, and its curve is then empty.

A board comes from elsewhere: only the files named in :data:`FILES` are read, only regular files in folders that
are no links, only for the cells its ``leaderboard.json`` records, and the policies themselves are safetensors and
JSON (never a pickle).
"""

from __future__ import annotations

import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

__all__ = ["FOLDER", "FILES", "keep", "restore"]

FOLDER = "policies"
"""The board's sub-folder of policies, one folder a cell."""

FILES = ("config.json", "last_policy.json", "last_policy.safetensors", "policy.json", "policy.safetensors")
"""What a run's final pickle-free policy is made of: its config and the policy that the loaders read
(``last_policy.*`` of a training run, ``policy.*`` of a BC run; :func:`softarm_gym.policies.learned.find_model`)."""


def _files(folder: Path) -> list[Path]:
    """The policy files of ``folder`` (regular files only), or [] when they do not make a policy."""
    found = [folder / name for name in FILES if (folder / name).is_file() and not (folder / name).is_symlink()]
    names = {p.name for p in found}
    pair = {"last_policy.json", "last_policy.safetensors"} <= names or {"policy.json", "policy.safetensors"} <= names
    return found if "config.json" in names and pair else []


def keep(results: Iterable[dict[str, Any]], work: Path, out: Path) -> list[str]:
    """Copy the final policy of every result's cell that has one in ``work`` to ``<out>/policies/<cell>/``
    (replacing what was there); returns the cells' names."""
    from softarm_gym.leaderboard.protocol import Cell

    kept = []
    for result in results:
        cell = Cell(**result["cell"])
        files = _files(Path(work) / cell.name / "run")
        if not files:
            continue
        target = Path(out) / FOLDER / cell.name
        shutil.rmtree(target, ignore_errors=True)
        target.mkdir(parents=True)
        for f in files:
            shutil.copyfile(f, target / f.name)
        kept.append(cell.name)
    return kept


def restore(board: Path, names: Iterable[str], work: Path) -> list[str]:
    """Copy the kept policies of the cells ``names`` (names of cells the board records) from ``board`` into
    ``<work>/<cell>/run/`` where that run does not exist yet; returns the cells restored."""
    restored, store = [], Path(board) / FOLDER
    for name in names:
        source, run = store / name, Path(work) / name / "run"
        if store.is_symlink() or source.is_symlink() or run.exists():  # a linked folder may lead out of the board
            continue
        files = _files(source)
        if not files:
            continue
        run.mkdir(parents=True)
        for f in files:
            shutil.copyfile(f, run / f.name)
        restored.append(name)
    return restored
