"""Run many training trials (seeds x hyperparameter grid) with Ray and gather one results table.

    softarm-gym sweep --env SoftArm-Reach-v0 --seeds 0 1 2 --timesteps 200000
    softarm-gym sweep --grid learning_rate=3e-4,1e-3 --grid n_steps=256,512 --seeds 0 1
    softarm-gym sweep --address auto ...          # on a running Ray cluster (ray start --head)
    softarm-gym sweep --address ray://head:10001 ...

Every trial is one run of ``softarm-gym train`` (the same command a user runs, in
its own process, with ``--hp`` overrides and ``--workers`` processes for its
vector env) scheduled as a Ray task that reserves ``--cpus-per-trial`` CPUs;
Ray runs as many at once as the machine (or cluster) has CPUs for. Without
``--address`` Ray starts locally on this machine. On a cluster every node needs
the package installed, and ``--runs`` should be a shared filesystem so the run
directories end up in one place.

Each trial's row: its seed and overrides, the last and best mean evaluation
reward (the fixed-seed evaluation episodes of the run, ``eval/evaluations.npz``),
the success rate at the last evaluation when the task reports one, steps,
wall time, exit status and run directory. The table is written as
``results.csv``, ``results.md`` and ``results.json`` in the sweep folder
(``--out``, default ``runs/sweep-<time>``). A failed trial is a row with its
error, not a failed sweep. Needs the ``sweep`` extra (``pip install "softarm-gym[sweep]"``).
``train/sweep.py`` runs the same.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from softarm_gym._cli import command_parser

__all__ = ["parse_grid", "trial_command", "run_trial", "write_table", "main"]


def parse_grid(items: list[str]) -> list[dict]:
    """``["lr=1e-3,3e-4", "n_steps=256"]`` -> the product ``[{"lr": "1e-3", "n_steps": "256"}, ...]``
    (values stay text: the training script reads them as TOML)."""
    axes = []
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or not key or not values:
            raise SystemExit(f"--grid expects KEY=V1,V2,..., got {item!r}")
        axes.append([(key, v) for v in values.split(",")])
    return [dict(combo) for combo in itertools.product(*axes)] or [{}]


def trial_command(args: argparse.Namespace, index: int, seed: int, overrides: dict, runs: Path) -> list[str]:
    """The training command of one trial."""
    cmd = [
        sys.executable,
        "-m",
        "softarm_gym.training.train",
        "--algo",
        args.algo,
        "--env",
        args.env,
        "--seed",
        str(seed),
        "--runs",
        str(runs),
        "--run-name",
        f"trial{index:03d}__seed{seed}",
        "--no-progress",
        "--workers",
        str(args.cpus_per_trial),
    ]
    for flag in ("timesteps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq"):
        value = getattr(args, flag)
        if value is not None:
            cmd += [f"--{flag.replace('_', '-')}", str(value)]
    if args.residual is not None:
        cmd += ["--residual", str(args.residual)]
    for key, value in overrides.items():
        cmd += ["--hp", f"{key}={value}"]
    return cmd


def run_trial(cmd: list[str], run_dir: str) -> dict:
    """Run one training process and summarize its evaluations (executed as a Ray task)."""
    start = time.time()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    row = {"wall_s": round(time.time() - start, 1), "exit": proc.returncode, "run_dir": run_dir}
    evals = Path(run_dir) / "eval" / "evaluations.npz"
    if proc.returncode != 0 or not evals.is_file():
        row["error"] = (proc.stderr.strip().splitlines() or ["no evaluations written"])[-1][:300]
        return row
    data = np.load(evals)
    means = data["results"].mean(axis=1)
    row.update(
        steps=int(data["timesteps"][-1]),
        last_eval_reward=round(float(means[-1]), 3),
        best_eval_reward=round(float(means.max()), 3),
    )
    if "successes" in data.files and data["successes"].size:
        row["last_success_rate"] = round(float(data["successes"][-1].mean()), 3)
    return row


COLUMNS = [
    "trial",
    "seed",
    "overrides",
    "steps",
    "last_eval_reward",
    "best_eval_reward",
    "last_success_rate",
    "wall_s",
    "exit",
    "error",
    "run_dir",
]


def write_table(rows: list[dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(rows, indent=2))
    with open(out / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    lines = ["| " + " | ".join(COLUMNS[:-1]) + " |", "|" + "---|" * (len(COLUMNS) - 1)]
    for r in rows:
        lines.append("| " + " | ".join(str(r.get(c, "")) for c in COLUMNS[:-1]) + " |")
    (out / "results.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = command_parser("softarm-gym sweep", __doc__)
    from softarm_gym.training.learners.sb3 import sb3_learners

    p.add_argument("--algo", choices=sorted(sb3_learners()), default="ppo", help="a registered SB3 learner")
    p.add_argument("--env", default="SoftArm-Reach-v0")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2", help="a hyperparameter axis")
    p.add_argument("--timesteps", type=int, default=None)
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--residual", type=float, default=None)
    p.add_argument("--eval-freq", type=int, default=None)
    p.add_argument("--eval-episodes", type=int, default=None)
    p.add_argument("--checkpoint-freq", type=int, default=None)
    p.add_argument("--cpus-per-trial", type=int, default=1, help="CPUs reserved per trial (= its vector env workers)")
    p.add_argument("--address", default=None, help="Ray cluster address ('auto', 'ray://host:10001'); default: local")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--out", default=None, help="sweep folder (default: runs/sweep-<time>)")
    args = p.parse_args(argv)

    try:
        import ray
    except ImportError:
        raise SystemExit(
            "softarm-gym sweep needs Ray, which is in the 'sweep' extra: pip install 'softarm-gym[sweep]'"
        ) from None

    out = Path(args.out or f"runs/sweep-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    runs = out / "runs"
    trials = [
        (i, seed, overrides) for i, (overrides, seed) in enumerate(itertools.product(parse_grid(args.grid), args.seeds))
    ]
    if args.address:
        ray.init(address=args.address, log_to_driver=False)
    else:
        ray.init(num_cpus=args.num_cpus, include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=args.cpus_per_trial)(run_trial)
    print(f"{len(trials)} trials on {ray.cluster_resources().get('CPU', 0):.0f} CPUs; results in {out}")
    pending = {
        task.remote(trial_command(args, i, seed, o, runs), str(runs / f"trial{i:03d}__seed{seed}")): (i, seed, o)
        for i, seed, o in trials
    }
    rows = []
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        i, seed, overrides = pending.pop(done[0])
        row = {
            "trial": i,
            "seed": seed,
            "overrides": " ".join(f"{k}={v}" for k, v in overrides.items()),
            **ray.get(done[0]),
        }
        rows.append(row)
        status = row.get("error") or f"best eval reward {row['best_eval_reward']}"
        print(f"trial {i} (seed {seed} {row['overrides']}): {status} [{row['wall_s']} s]", flush=True)
    ray.shutdown()
    rows.sort(key=lambda r: r["trial"])
    write_table(rows, out)
    print((out / "results.md").read_text())
    return 0 if all(r["exit"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
