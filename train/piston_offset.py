"""Why a correction on the piston set-points needs no gate: the classical stack at the piston level, and a
constant offset added to its curvature or its piston set-points (docs/leaderboard.md, "A correction inside the
outer PI").

    python train/piston_offset.py              # about 70 s on 2 cores

On the classical tuning's cases (40 rig-grade, 8 ideal: ``headline --splits tuning tuning_ideal``) it runs
``ClassicalPolicy`` with the env in curvature mode (the env's outer PI) and in piston mode (the policy's own
outer PI, the same controller), then on the ideal cases both with a constant offset added to every action. It
prints the mean true tip error (cm) at the 6th and the 10th second, and the largest difference between the two
modes.
"""

import argparse

import gymnasium as gym
import numpy as np

import softarm_gym  # noqa: F401  (registers the ids)
from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.evaluation import headline
from softarm_gym.evaluation.classical_eval import WINDOWS, episode, per_arm


class Offset:
    """A policy's actions plus a constant, clipped to the action range."""

    def __init__(self, base: ClassicalPolicy, offset: float) -> None:
        self.base, self.offset = base, offset

    def reset(self) -> None:
        self.base.reset()

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        action, state = self.base.predict(obs, state, episode_start, deterministic)
        return np.clip(action + self.offset, -1, 1).astype(np.float32), state


def errors(split: str, mode: str, offset: float = 0.0) -> dict[str, np.ndarray]:
    """Per window, every case's true tip error (cm) of the classical stack driving ``mode``."""

    def make(arm):
        rig = {} if arm is None else {"realism": "rig", "rig_instance": arm}
        env = gym.make("SoftArm-Reach-v0", max_episode_steps=200, control_mode=mode, segment_control="tuned", **rig)
        policy = ClassicalPolicy(env)
        return env, Offset(policy, offset) if offset else policy

    out: dict[str, list[float]] = {w: [] for w in WINDOWS}
    for env, agent, (_, seed) in per_arm(headline.cases(split), make):
        agent.reset()
        pos, _ = episode(env, agent, seed)
        for w, window in WINDOWS.items():
            out[w].append(float(np.nan_to_num(pos[window], nan=100.0).mean()))
    return {w: np.array(v) for w, v in out.items()}


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--offsets", nargs="+", type=float, default=[0.05, 0.1], help="in action units ([-1, 1])")
    args = p.parse_args()
    print("| cases | offset | mode | 6th s | 10th s | most |curvature - piston| |\n|---|---|---|---|---|---|")
    runs = [(split, 0.0) for split in ("tuning_ideal", "tuning")] + [("tuning_ideal", o) for o in args.offsets]
    for split, offset in runs:
        by_mode = {mode: errors(split, mode, offset) for mode in ("curvature", "piston")}
        most = max(float(np.abs(by_mode["curvature"][w] - by_mode["piston"][w]).max()) for w in WINDOWS)
        for mode, e in by_mode.items():
            print(f"| {split} | {offset:g} | {mode} | {e['6th'].mean():.4f} | {e['10th'].mean():.4f} | {most:.1e} |")
