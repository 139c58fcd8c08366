"""The goal env's training path, measured: SAC with hindsight experience replay through rl-baselines3-zoo on
SoftArm-ReachGoal-Easy-v1 (ideal), 3 seeds at 30k env steps, each evaluated every 3k steps on 20 episodes.

    python train/her_curve.py --runs runs/her_curve              # about 5 minutes a seed on 2 cores
    python train/her_curve.py --runs runs/her_curve --table      # the curve of finished runs only

Each run is the documented command (``python -m rl_zoo3.train --algo sac --env SoftArm-ReachGoal-Easy-v1
--gym-packages softarm_gym --conf-file softarm_gym.training.zoo.sac``) with a seed, a budget and an
evaluation schedule. Prints the success rate (``is_success`` at each evaluation episode's end) of every seed at
every evaluation, with the mean over seeds and its 95 % bootstrap interval (rliable), and writes the figure
docs/img/her_easy_curve.png and the figures to docs/her_easy_curve.json.
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ENV = "SoftArm-ReachGoal-Easy-v1"


def run(seed: int, runs: Path, steps: int, every: int) -> float:
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", ENV, "--gym-packages", "softarm_gym",
         "--conf-file", "softarm_gym.training.zoo.sac", "-n", str(steps), "--eval-freq", str(every),
         "--eval-episodes", "20", "--seed", str(seed), "-f", str(runs / f"seed{seed}"), "--verbose", "0"],
        check=True,
    )  # fmt: skip
    return time.perf_counter() - start


def successes(runs: Path, seed: int) -> tuple[np.ndarray, np.ndarray]:
    (path,) = (runs / f"seed{seed}" / "sac").glob(f"{ENV}_*/evaluations.npz")
    data = np.load(path)
    return data["timesteps"], data["successes"].mean(axis=1)


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", default="runs/her_curve")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--timesteps", type=int, default=30_000)
    p.add_argument("--every", type=int, default=3_000)
    p.add_argument("--table", action="store_true", help="only print the curve of the runs already there")
    p.add_argument("--out", default="docs")
    args = p.parse_args()
    runs, walls = Path(args.runs), {}
    for seed in args.seeds:
        if not args.table and not list((runs / f"seed{seed}").glob("sac/*/evaluations.npz")):
            walls[seed] = run(seed, runs, args.timesteps, args.every)
    from rliable import library as rly

    curves = {s: successes(runs, s) for s in args.seeds}
    steps = curves[args.seeds[0]][0]
    matrix = np.stack([curves[s][1] for s in args.seeds])  # (seeds, points)
    point, ci = rly.get_interval_estimates({"her": matrix[:, None, :]}, lambda m: m.mean(axis=0).ravel(), reps=2000)
    print("| env steps | " + " | ".join(f"seed {s}" for s in args.seeds) + " | mean [95 % CI] |")
    print("|---|" + "---|" * (len(args.seeds) + 1))
    for i, step in enumerate(steps):
        row = " | ".join(f"{100 * matrix[k, i]:.0f} %" for k in range(len(args.seeds)))
        lo, hi = ci["her"][0][i], ci["her"][1][i]
        print(f"| {step} | {row} | {100 * point['her'][i]:.0f} [{100 * lo:.0f}, {100 * hi:.0f}] % |")
    for seed, wall in walls.items():
        print(f"seed {seed}: {wall:.0f} s wall for {args.timesteps} steps (evaluations included)")
    out = Path(args.out)
    (out / "her_easy_curve.json").write_text(json.dumps({
        "env": ENV, "seeds": args.seeds, "steps": steps.tolist(), "success": matrix.tolist(),
        "mean": point["her"].tolist(), "ci": [ci["her"][0].tolist(), ci["her"][1].tolist()],
        "wall_s": walls, "command": " ".join(sys.argv),
    }, indent=1))  # fmt: skip
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.4), layout="constrained")
    ax = fig.subplots()
    for k, seed in enumerate(args.seeds):
        ax.plot(steps, 100 * matrix[k], lw=0.8, alpha=0.5, label=f"seed {seed}")
    ax.plot(steps, 100 * point["her"], color="k", lw=1.6, label="mean")
    ax.fill_between(steps, 100 * ci["her"][0], 100 * ci["her"][1], color="k", alpha=0.15, label="95 % CI")
    ax.set_xlabel("env steps")
    ax.set_ylabel("success (%)")
    ax.set_ylim(-2, 102)
    ax.set_title(f"SAC + HER (rl-zoo3) on {ENV}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(out / "img" / "her_easy_curve.png", dpi=120)
    print(f"wrote {out / 'her_easy_curve.json'} and {out / 'img' / 'her_easy_curve.png'}")
