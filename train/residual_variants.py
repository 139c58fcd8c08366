"""How `residual_memory_ppo` was chosen: residual variants on SoftArm-Reach-Medium-Rig-v1 (seed 0, 300k env
steps each), scored on the classical tuning's training arms only (``headline --splits tuning tuning_ideal``:
never the shifted rigs or the held-out arms of the headline).

    python train/residual_variants.py --runs runs/residual_variants           # about 7 minutes a variant on 2 cores
    python train/residual_variants.py --runs runs/residual_variants --only leak gate10
    python train/residual_variants.py --runs runs/residual_variants --table   # score the finished runs only
    python train/residual_variants.py --runs runs/residual_variants --handback softarm_gym/policies/reach_residual_rig
    python train/residual_variants.py --runs runs/handback8 --handback softarm_gym/policies/reach_residual_rig \
        --rules handback_1s_8mm handback_1s_8mm_after_2s handback_2s_8mm

Each variant up to ``gate10`` adds one choice to the one before it (``gate10`` is the learner's configuration);
each one after it changes one thing of ``gate10`` (a held correction, a slower one, a pool of 32 rigs, a 2 cm
gate, 20 s training episodes so that the second half of every episode is an arm that has had 10 s to settle; the
next two have both of the two before them, the second with 30 s episodes). The ``piston`` variants move the
correction inside the classical outer PI: the env takes piston set-points (``control_mode="piston"``), the
classical half runs the same outer PI itself (its trajectories equal the curvature mode's to float32), and the
correction is added to its piston set-points, ungated: the PI's integral rejects a constant correction (on the
ideal arm a constant 0.05 of the action range costs 3.07 cm at the 6th second added to curvature set-points, and
0.003 cm added to piston set-points, nothing by the 10th), so the correction can act at every error without
holding the arm off the target; scale 0.2 and 0.05. Prints the mean
true tip error (cm) at the 6th and the 10th second on the 40 rig-grade and 8 ideal tuning cases, and the paired
difference against the classical controller; docs/leaderboard.md (issue 24 note) has the figures.

``--handback RUN``: no training; RUN's policy (the shipped one above) with the residual rule's hand-back
(``stall``: the arm goes back to the classical controller once its error has made no new low for ``stall`` steps
while above ``stall_above``, after ``stall_after`` steps), one variant each of :data:`HANDBACK` (``--rules``: some
of them; the ``gate`` ones widen the gate instead).
"""

import argparse
import json
import os
import shutil
from pathlib import Path

import numpy as np

from softarm_gym.evaluation import headline
from softarm_gym.training.train import train

ENV = "SoftArm-Reach-Medium-Rig-v1"
BASE = 'control_mode = "curvature", segment_control = "tuned", error_integral = true, max_episode_steps = 200'
POOL = "rig_pool = 8, rig_pool_ideal = 4"
PRECISE = f"env_kwargs={{{BASE}, error_integral_leak = 0.5, reward_precision_weight = 1.0, {POOL}}}"
EPISODE20S = PRECISE.replace("max_episode_steps = 200", "max_episode_steps = 400")
EPISODE30S = PRECISE.replace("max_episode_steps = 200", "max_episode_steps = 600")
PISTON20S = EPISODE20S.replace('control_mode = "curvature"', 'control_mode = "piston"')
VARIANTS = {
    "integral": [f"env_kwargs={{{BASE}, {POOL}}}"],
    "leak": [f"env_kwargs={{{BASE}, error_integral_leak = 0.5, {POOL}}}"],
    "leak_scale005": [f"env_kwargs={{{BASE}, error_integral_leak = 0.5, {POOL}}}"],
    "precision1": [PRECISE],
    "precision3": [f"env_kwargs={{{BASE}, error_integral_leak = 0.5, reward_precision_weight = 3.0, {POOL}}}"],
    "gate5": ["residual_gate=0.005", PRECISE],
    "gate10": ["residual_gate=0.01", PRECISE],
    "gate20": ["residual_gate=0.02", PRECISE],
    "hold": ["residual_gate=0.01", "residual_hold=0.01", PRECISE],
    "hold_slow": ["residual_gate=0.01", "residual_hold=0.002", PRECISE],
    "pool32": ["residual_gate=0.01", PRECISE.replace(POOL, "rig_pool = 32, rig_pool_ideal = 16")],
    "episode20s": ["residual_gate=0.01", EPISODE20S],
    "episode20s_gate20": ["residual_gate=0.02", EPISODE20S],
    "episode30s_gate20": ["residual_gate=0.02", EPISODE30S],
    "piston20s": [PISTON20S],
    "piston20s_scale005": [PISTON20S],
}  # fmt: skip
SCALES = {"leak_scale005": 0.05, "piston20s_scale005": 0.05}
HANDBACK = {
    "handback_1s": {"stall": 20, "stall_above": 0.005},
    "handback_1s_3mm": {"stall": 20, "stall_above": 0.003},
    "handback_2s": {"stall": 40, "stall_above": 0.005},
    "handback_1s_after_4s": {"stall": 20, "stall_above": 0.005, "stall_after": 80},
    "handback_1s_after_5_5s": {"stall": 20, "stall_above": 0.005, "stall_after": 110},
    "handback_1s_8mm": {"stall": 20, "stall_above": 0.008},
    "handback_1s_8mm_after_2s": {"stall": 20, "stall_above": 0.008, "stall_after": 40},
    "handback_2s_8mm": {"stall": 40, "stall_above": 0.008},
    "gate15mm": {"gate": 0.015},  # not a hand-back: the gate, wider than trained with, fades the correction sooner
    "gate20mm": {"gate": 0.02},
}  # fmt: skip


def run_variant(name: str, runs: str, timesteps: int) -> None:
    hp = [a for item in VARIANTS[name] for a in ("--hp", item)]
    train("ppo", ["--env", ENV, "--seed", "0", "--timesteps", str(timesteps), "--residual", str(SCALES.get(name, 0.2)),
                  "--runs", runs, "--run-name", name, "--no-progress", "--eval-freq", str(10**12),
                  "--checkpoint-freq", str(10**12), *hp])  # fmt: skip


def handback_variants(run: Path, runs: str, rules: list[str]) -> list[str]:
    """RUN's policy once as it is and once per rule of :data:`HANDBACK` named in ``rules``, each a folder of its
    own under ``runs``."""
    config = json.loads((run / "config.json").read_text())
    policy = "last_policy" if (run / "last_policy.json").is_file() else "policy"
    folders = []
    for name, extra in {"handback_none": {}, **{r: HANDBACK[r] for r in rules}}.items():
        folder = Path(runs) / name
        folder.mkdir(parents=True, exist_ok=True)
        for suffix in (".json", ".safetensors"):
            shutil.copyfile(run / f"{policy}{suffix}", folder / f"policy{suffix}")
        (folder / "config.json").write_text(json.dumps({**config, "residual": {**config["residual"], **extra}}))
        folders.append(str(folder))
    return folders


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", default="runs/residual_variants")
    p.add_argument("--only", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    p.add_argument("--timesteps", type=int, default=300_000)
    p.add_argument("--table", action="store_true", help="only score the runs already there")
    p.add_argument("--handback", type=Path, default=None, help="score this run's policy with each hand-back rule")
    p.add_argument("--rules", nargs="+", choices=list(HANDBACK), default=list(HANDBACK), help="with --handback")
    args = p.parse_args()
    if args.handback is not None:
        done = handback_variants(args.handback, args.runs, args.rules)
    else:
        for name in args.only:
            if not args.table and not (Path(args.runs) / name / "last_policy.json").is_file():
                run_variant(name, args.runs, args.timesteps)
        done = [str(Path(args.runs) / n) for n in args.only if (Path(args.runs) / n / "last_policy.json").is_file()]
    result = headline.evaluate(["classical", "paper", *done], splits=headline.TUNING_SPLITS)
    print("| variant | rig 6th | rig 10th | rig 10th - classical [95 %] | cases 0.3 cm worse | the rest - classical "
          "| ideal 6th | ideal 10th |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    raw = result["raw"]
    classical = np.asarray(raw["classical"]["tuning"]["10th"])
    for policy in result["policies"]:
        rig, ideal = raw[policy]["tuning"], raw[policy]["tuning_ideal"]
        late = np.asarray(rig["10th"]) - classical  # per case, at the 10th second
        paired = headline.paired_interval(np.asarray(rig["10th"]), classical, groups=headline.case_arms("tuning"))
        cells = [np.mean(rig["6th"]), np.mean(rig["10th"])]
        diff = "-" if policy == "classical" else f"{paired[0]:+.3f} [{paired[1]:+.3f}, {paired[2]:+.3f}]"
        worse = late > 0.3  # held off the target: the late window's losses come from a few such cases
        rest = late[~worse].mean()
        print(f"| {Path(policy).name} | {cells[0]:.3f} | {cells[1]:.3f} | {diff} | {worse.sum()} of {len(late)} "
              f"| {rest:+.3f} | {np.mean(ideal['6th']):.3f} | {np.mean(ideal['10th']):.3f} |")  # fmt: skip
    floor = np.mean(raw["classical"]["tuning"]["floor"])
    print(f"registration floor of the rig-grade cases (no feedback on the mocap goes below it): {floor:.3f} cm")
