"""The fast off-policy learner's learning check: ``softarm-gym train --algo sac_jax`` on the easy reach
tier (ideal), 3 seeds at 100k env steps, evaluated every 10k steps on the same 20 seeded episodes.

    python train/sac_jax_curve.py --runs runs/sac_jax_curve          # about 2 minutes a seed on 2 cores
    python train/sac_jax_curve.py --runs runs/sac_jax_curve --table  # the curve of finished runs only

Prints the success rate (episode-end ``is_success``) of every seed at every evaluation, the number of
seeds that reach 50 %, and each run's wall time; the figures in docs/performance.md come from it.
"""

import argparse
import os
import time
from pathlib import Path

import numpy as np

from softarm_gym.training.train import train

ENV = "SoftArm-Reach-Easy-v1"

if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", default="runs/sac_jax_curve")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--timesteps", type=int, default=100_000)
    p.add_argument("--table", action="store_true", help="only print the curve of the runs already there")
    args = p.parse_args()
    walls = {}
    for seed in args.seeds:
        run = Path(args.runs) / f"seed{seed}"
        if not args.table and not (run / "eval" / "evaluations.npz").is_file():
            start = time.perf_counter()
            train("sac_jax", ["--env", ENV, "--seed", str(seed), "--timesteps", str(args.timesteps),
                              "--runs", args.runs, "--run-name", run.name, "--no-progress",
                              "--eval-freq", "10000", "--eval-episodes", "20"])  # fmt: skip
            walls[seed] = time.perf_counter() - start
    curves = {s: np.load(Path(args.runs) / f"seed{s}" / "eval" / "evaluations.npz") for s in args.seeds}
    steps = curves[args.seeds[0]]["timesteps"]
    print("| env steps | " + " | ".join(f"seed {s}" for s in args.seeds) + " |")
    print("|---|" + "---|" * len(args.seeds))
    for i, step in enumerate(steps):
        row = " | ".join(f"{100 * curves[s]['successes'][i].mean():.0f} %" for s in args.seeds)
        print(f"| {step} | {row} |")
    reached = sum(bool((curves[s]["successes"].mean(axis=1) >= 0.5).any()) for s in args.seeds)
    print(f"seeds reaching 50 % success within {steps[-1]} steps: {reached} of {len(args.seeds)}")
    for seed, wall in walls.items():
        rate = args.timesteps / wall
        print(f"seed {seed}: {wall:.0f} s wall for {args.timesteps} steps ({rate:.0f} steps/s, evaluations included)")
