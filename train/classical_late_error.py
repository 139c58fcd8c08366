"""Is the classical controller's late error predictable? A probe on the classical tuning's training arms.

    python train/classical_late_error.py            # 40 rig-grade tuning cases; about 20 s on one core

A learned policy could only beat the classical controller at the 10th second by knowing where it will settle.
This runs the tuned stack on the 40 rig-grade tuning cases (``headline --splits tuning``: 10 arms x 4 random
targets, one env per arm started by the calibration reset) and takes each case's measured tip error ``(dx, dy)``
averaged over the 10th second. It prints the error's mean (a bias every arm shares), the share of its variance a
linear fit on the target pose explains (a bias that depends on where the target is), and its variance between
the arms' means against within an arm (a bias of each arm). docs/leaderboard.md has the figures.
"""

import gymnasium as gym
import numpy as np

import softarm_gym  # noqa: F401  (registers the ids)
from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.evaluation import headline
from softarm_gym.evaluation.classical_eval import WINDOWS, per_arm


def make(arm):
    env = gym.make("SoftArm-Reach-v0", max_episode_steps=200, control_mode="curvature", realism="rig", rig_instance=arm)
    return env, ClassicalPolicy(env)


def late_errors() -> tuple[np.ndarray, np.ndarray, int]:
    """Each case's target ``(x, y, theta)`` and mean measured error ``(dx, dy)`` (m) over the 10th second."""
    targets, errors = [], []
    cases = headline.cases("tuning")
    for env, agent, (_, seed) in per_arm(cases, make):
        agent.reset()
        obs, _ = env.reset(seed=seed)
        window = np.zeros((200, 2))
        for step in range(200):
            obs, _, _, _, _ = env.step(agent.predict(obs, episode_start=np.array([step == 0]))[0])
            window[step] = obs[env.unwrapped.obs_layout["task"]][4:6]  # (dx, dy): target - measured tip
        targets.append(env.unwrapped.task.target.copy())
        errors.append(window[WINDOWS["10th"]].mean(0))
    per_arm_cases = len(cases) // len({id(arm) for arm, _ in cases})
    return np.array(targets), np.array(errors), per_arm_cases


if __name__ == "__main__":
    targets, errors, k = late_errors()
    features = np.column_stack([np.ones(len(targets)), targets[:, :2], np.cos(targets[:, 2]), np.sin(targets[:, 2])])
    for j, name in enumerate(("dx", "dy")):
        coef, *_ = np.linalg.lstsq(features, errors[:, j], rcond=None)
        explained = 1 - (errors[:, j] - features @ coef).var() / errors[:, j].var()
        fit = f"R^2 of a linear fit on the target pose {explained:.2f} ({len(coef)} terms, {len(errors)} cases)"
        print(f"{name}: mean {1e3 * errors[:, j].mean():+.3f} mm, s.d. {1e3 * errors[:, j].std():.3f} mm, {fit}")
    by_arm = errors.reshape(-1, k, 2)
    between, within = 1e6 * by_arm.mean(1).var(0).sum(), 1e6 * by_arm.var(1, ddof=1).mean(0).sum()
    print(f"mean |error| {100 * np.hypot(*errors.T).mean():.3f} cm")
    print(f"variance of the arms' mean errors {between:.2f} mm^2; within an arm {within:.2f} mm^2 "
          f"(noise alone would give the arms' means {within / k:.2f} mm^2)")  # fmt: skip
