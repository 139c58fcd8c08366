"""How fast ``softarm-gym --help`` and every subcommand's ``--help`` answer: a benchmark, not a test.

    python -m softarm_gym.evaluation.help_speed            # 5 runs of each, after one warm-up
    python -m softarm_gym.evaluation.help_speed --runs 3 --out help_speed.json

Each is a fresh ``python -m softarm_gym ... --help`` process (what a user waits for), timed by the wall
clock; the first run of each is a warm-up (byte-code and disk caches). The figure is the median.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from softarm_gym._cli import command_parser

__all__ = ["COMMANDS", "time_help", "main"]

COMMANDS = (
    "",
    "compare",
    "benchmark",
    "reproduce",
    "train",
    "sweep",
    "leaderboard",
    "datasets",
    "bc",
    "calibrate",
    "demo",
    "speed",
    "fit-rig",
    "excite",
    "sysid",
    "rig-emulator",
    "mocap-bridge",
)


def time_help(command: str, runs: int) -> list[float]:
    """Wall seconds of ``runs`` fresh ``softarm-gym <command> --help`` processes, after one warm-up."""
    argv = [sys.executable, "-m", "softarm_gym", *([command] if command else []), "--help"]
    times = []
    for i in range(runs + 1):
        start = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True)
        if i:
            times.append(time.perf_counter() - start)
    return times


def main(argv: list[str] | None = None) -> None:
    p = command_parser("python -m softarm_gym.evaluation.help_speed", __doc__)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--out", default=None, help="also write the figures to this JSON file")
    args = p.parse_args(argv)
    rows = {}
    for command in COMMANDS:
        times = time_help(command, args.runs)
        rows[command or "(none)"] = {"median_s": statistics.median(times), "max_s": max(times)}
        print(f"softarm-gym {command + ' ' if command else ''}--help  {statistics.median(times):.2f} s", flush=True)
    worst = max(rows.items(), key=lambda kv: kv[1]["median_s"])
    print(f"slowest: {worst[0]} ({worst[1]['median_s']:.2f} s median over {args.runs} runs)")
    if args.out:
        Path(args.out).write_text(json.dumps({"runs": args.runs, "commands": rows}, indent=1))


if __name__ == "__main__":
    main()
