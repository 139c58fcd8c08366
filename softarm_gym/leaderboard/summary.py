"""One table from several leaderboards run in parts (each its own ``--work`` and ``--out``, e.g. one learner at
one budget): every learned row of every board, and each (tier, model)'s classical, paper and random rows once.

    python -m softarm_gym.leaderboard.summary docs/leaderboard_issue24/*/ --out docs/leaderboard_issue24/summary.md

Each board's rows are its own ``leaderboard.json`` figures, unchanged (the same cases and scoring in every board:
checked); the table says which board each row came from, so its command and learning curves are one click away.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from softarm_gym._cli import command_parser
from softarm_gym._files import read_json_object
from softarm_gym.leaderboard.protocol import BASELINES
from softarm_gym.leaderboard.report import TABLE_HEADER, _rank, table_row
from softarm_gym.tasks.tiers import TIERS

__all__ = ["merge", "table", "main"]


def merge(boards: list[Path]) -> list[dict[str, Any]]:
    """Every board's rows with its name under ``board``: the learned rows of all, each baseline row once."""
    rows: list[dict[str, Any]] = []
    scoring: tuple[str, dict[str, Any]] | None = None
    seen: set[tuple[str, str, str, int]] = set()
    for board in boards:
        path = board / "leaderboard.json"
        if not path.is_file():
            raise FileNotFoundError(f"{board}: no leaderboard.json (run softarm-gym leaderboard --out {board})")
        data = read_json_object(path, "leaderboard")
        cases = (data.get("task", "reach"), data["scoring"])  # a board from before tasks is a reach board
        if scoring is not None and cases != scoring:
            raise ValueError(f"{board} was scored on other cases ({cases}) than the boards before ({scoring})")
        scoring = cases
        for row in data["rows"]:
            key = (row["algo"], row["tier"], row["realism"], row["budget"])
            if key in seen and row["algo"] in BASELINES:
                continue
            if key in seen:
                raise ValueError(f"{board}: {row['algo']} ({row['tier']}, {row['realism']}) at {row['budget']} twice")
            seen.add(key)
            rows.append({**row, "board": board.name, "command": data["command"]})
    rows.sort(key=lambda r: (list(TIERS).index(r["tier"]), r["realism"], _rank(r["algo"]), r["budget"]))
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as one markdown table (the leaderboard's columns, and the board each row came from)."""
    lines = [TABLE_HEADER + " board |", "|" + "---|" * 13]
    lines += [f"{table_row(s)} `{s['board']}` |" for s in rows]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = command_parser("python -m softarm_gym.leaderboard.summary", __doc__)
    p.add_argument("boards", nargs="+", type=Path, help="leaderboard output folders (each with leaderboard.json)")
    p.add_argument("--out", type=Path, default=None, help="write the table here (default: print it)")
    args = p.parse_args(argv)
    text = table(merge(args.boards))
    if args.out is None:
        print(text, end="")
    else:
        args.out.write_text(text)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
