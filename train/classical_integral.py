"""Would an integral make the classical controller better late? A probe on the classical tuning's training arms.

    python train/classical_integral.py                        # gains 0, 0.05, 0.2, 0.5 1/s; about 3 minutes on 2 cores
    python train/classical_integral.py --gains 0 0.1 --band 0.02

The tuned stack in curvature mode holds its IK set-points once the IK has converged: nothing in it sees the tip's
error after that. This probe adds what a control engineer would add first, an integral of the measured position
error on the IK's goal (the target the policy reads is moved by ``gain * period * sum(error)`` while the error is
below ``--band``, within +-2 cm), and prints the true and the measured tip error at the 6th and the 10th second
on the 40 rig-grade and 8 ideal tuning cases (``headline --splits tuning tuning_ideal``). docs/leaderboard.md
(issue 24 note) has the figures; the package's controller does not have this integral, because it does not help.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor

import gymnasium as gym
import numpy as np

import softarm_gym  # noqa: F401  (registers the ids)
from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.evaluation import headline
from softarm_gym.evaluation.classical_eval import WINDOWS

LIMIT_M = 0.02


class IntegralOnTheGoal:
    """The classical policy reading a target moved by the integral of the measured position error."""

    def __init__(self, env, gain: float, band: float) -> None:
        self.policy, self.gain, self.band = ClassicalPolicy(env), gain, band
        self.task = env.unwrapped.obs_layout["task"]
        self.period = env.unwrapped.backend.control_period
        self.offset = np.zeros(2)

    def predict(self, obs, episode_start):
        if episode_start[0]:
            self.offset[:] = 0.0
        error = obs[self.task][4:6].astype(float)  # (dx, dy): target - measured
        if np.hypot(*error) < self.band:
            self.offset = np.clip(self.offset + self.gain * self.period * error, -LIMIT_M, LIMIT_M)
        moved = obs.copy()
        moved[self.task.start : self.task.start + 2] += self.offset  # the target's (x, y)
        return self.policy.predict(moved, episode_start=episode_start)


def run(job: tuple[str, float, float]) -> tuple[str, float, dict[str, list[float]]]:
    split, gain, band = job
    out: dict[str, list[float]] = {f"{kind} {w}": [] for kind in ("true", "measured") for w in WINDOWS}
    env, arm_of = None, object()
    for arm, seed in headline.cases(split):
        if env is None or arm is not arm_of:  # one env per arm: the policy calibrates once per arm
            rig = {} if arm is None else {"realism": "rig", "rig_instance": arm}
            env = gym.make("SoftArm-Reach-v0", max_episode_steps=200, control_mode="curvature", **rig)
            agent, arm_of = IntegralOnTheGoal(env, gain, band), arm
        obs, _ = env.reset(seed=seed)
        errors = np.zeros((200, 2))
        for step in range(200):
            obs, _, _, _, info = env.step(agent.predict(obs, np.array([step == 0]))[0])
            errors[step] = 100 * info["true_pos_error_m"], 100 * info["pos_error_m"]
        for w, window in WINDOWS.items():
            out[f"true {w}"].append(float(errors[window, 0].mean()))
            out[f"measured {w}"].append(float(errors[window, 1].mean()))
    return split, gain, out


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--gains", nargs="+", type=float, default=[0.0, 0.05, 0.2, 0.5], help="1/s")
    p.add_argument("--band", type=float, default=0.01, help="m: the integral runs below this position error")
    args = p.parse_args()
    jobs = [(split, gain, args.band) for gain in args.gains for split in headline.TUNING_SPLITS]
    with ProcessPoolExecutor(2) as pool:
        results = {(split, gain): out for split, gain, out in pool.map(run, jobs)}
    print("| gain (1/s) | rig 6th true | rig 10th true | rig 10th measured | ideal 6th true | ideal 10th true |")
    print("|---|---|---|---|---|---|")
    for gain in args.gains:
        rig, ideal = results[("tuning", gain)], results[("tuning_ideal", gain)]
        print(f"| {gain:g} | {np.mean(rig['true 6th']):.3f} | {np.mean(rig['true 10th']):.3f} "
              f"| {np.mean(rig['measured 10th']):.3f} | {np.mean(ideal['true 6th']):.3f} "
              f"| {np.mean(ideal['true 10th']):.3f} |")  # fmt: skip
