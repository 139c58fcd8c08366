"""One table from several leaderboards run in parts (each its own ``--work`` and ``--out``, e.g. one learner at
one budget): every learned row of every board, and each (tier, model)'s classical, paper and random rows once.

    python -m softarm_gym.leaderboard.summary docs/boards/*/ --out docs/boards/summary.md
    python -m softarm_gym.leaderboard.summary docs/boards/*/ --into docs/leaderboard.md
    python -m softarm_gym.leaderboard.summary docs/boards/*/ --task path --into docs/leaderboard_path.md

``--into`` replaces the table between the file's :data:`BEGIN` and :data:`END` lines (the page's prose stays).
A table holds one task (``--task``, reach by default): the boards of other tasks are left out, and named.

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
from softarm_gym.leaderboard.tasks import TASKS
from softarm_gym.tasks.tiers import TIERS

__all__ = ["BEGIN", "END", "merge", "table", "write_into", "main"]

BEGIN = "<!-- summary table: begin (python -m softarm_gym.leaderboard.summary ... --into) -->"
END = "<!-- summary table: end -->"


def merge(boards: list[Path], task: str | None = None, left_out: list[Path] | None = None) -> list[dict[str, Any]]:
    """Every board's rows with its name under ``board``: the learned rows of all, each baseline row once. With a
    ``task``, only that task's boards (the others are appended to ``left_out``, when given); without, boards of
    several tasks are refused."""
    rows: list[dict[str, Any]] = []
    scoring: tuple[str, dict[str, Any]] | None = None
    seen: set[tuple[str, str, str, int]] = set()
    for board in boards:
        data = _board(board)
        cases = (data.get("task", "reach"), data["scoring"])  # a board from before tasks is a reach board
        if task is not None and cases[0] != task:
            if left_out is not None:
                left_out.append(board)
            continue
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


def _board(board: Path) -> dict[str, Any]:
    path = board / "leaderboard.json"
    if not path.is_file():
        raise FileNotFoundError(f"{board}: no leaderboard.json (run softarm-gym leaderboard --out {board})")
    return read_json_object(path, "leaderboard")


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as one markdown table (the leaderboard's columns, and the board each row came from)."""
    lines = [TABLE_HEADER + " board |", "|" + "---|" * 13]
    lines += [f"{table_row(s)} `{s['board']}` |" for s in rows]
    return "\n".join(lines) + "\n"


def write_into(page: Path, text: str) -> None:
    """Replace what lies between ``page``'s :data:`BEGIN` and :data:`END` lines with ``text``."""
    lines = page.read_text().splitlines(keepends=True)
    marks = [i for i, line in enumerate(lines) if line.strip() in (BEGIN, END)]
    if len(marks) != 2 or lines[marks[0]].strip() != BEGIN:
        raise ValueError(f"{page} needs one line {BEGIN!r} and, after it, one line {END!r}")
    page.write_text("".join(lines[: marks[0] + 1]) + text + "".join(lines[marks[1] :]))


def main(argv: list[str] | None = None) -> int:
    p = command_parser("python -m softarm_gym.leaderboard.summary", __doc__)
    p.add_argument("boards", nargs="+", type=Path, help="leaderboard output folders (each with leaderboard.json)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--out", type=Path, default=None, help="write the table here (default: print it)")
    where.add_argument("--into", type=Path, default=None, help="replace the table between the page's markers")
    p.add_argument("--task", default="reach", choices=list(TASKS), help="the task whose boards the table holds")
    args = p.parse_args(argv)
    left_out: list[Path] = []
    rows = merge(args.boards, args.task, left_out)
    if not rows:
        raise SystemExit(f"no {args.task} board among {', '.join(map(str, args.boards))}")
    if left_out:
        print(f"left out (not {args.task} boards): {', '.join(b.name for b in left_out)}", file=sys.stderr)
    text = table(rows)
    if args.into is not None:
        write_into(args.into, text)
        print(f"wrote the table into {args.into}")
    elif args.out is not None:
        args.out.write_text(text)
        print(f"wrote {args.out}")
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
