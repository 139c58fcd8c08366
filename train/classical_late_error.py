"""Is the classical controller's late error predictable? A probe on the classical tuning's training arms.

    python train/classical_late_error.py            # 40 rig-grade tuning cases; about 20 s on one core

A learned policy could only beat the classical controller at the 10th second by knowing where it will settle.
This runs the tuned stack on the 40 rig-grade tuning cases (``headline --splits tuning``: 10 arms x 4 random
targets, one env per arm started by the calibration reset) and takes each case's measured tip error ``(dx, dy)``
averaged over the 10th second. It prints the error's mean (a bias every arm shares), the share of its variance a
linear fit on the target pose explains (a bias that depends on where the target is), its variance between the
arms' means against within an arm (a bias of each arm), and its parts along and across the tip's last motion (from
the 4th to the 9th second: an arm that friction stops short of its target would leave an error along the motion,
of one sign). docs/leaderboard.md has the figures.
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


LAST_MOTION = (80, 180)
"""Control steps between which the tip's last motion is taken: the 4th to the 9th second."""


def late_errors(quick: bool = False) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """Each case's target ``(x, y, theta)``, mean measured error ``(dx, dy)`` (m) over the 10th second, the cases
    per arm, and the measured tip's motion (m) over :data:`LAST_MOTION` (``quick``: 2 arms, for the tests)."""
    targets, errors, motions = [], [], []
    cases = headline.cases("tuning", quick)
    for env, agent, (_, seed) in per_arm(cases, make):
        agent.reset()
        obs, _ = env.reset(seed=seed)
        window = np.zeros((200, 2))
        for step in range(200):
            obs, _, _, _, _ = env.step(agent.predict(obs, episode_start=np.array([step == 0]))[0])
            window[step] = obs[env.unwrapped.obs_layout["task"]][4:6]  # (dx, dy): target - measured tip
        targets.append(env.unwrapped.task.target.copy())
        errors.append(window[WINDOWS["10th"]].mean(0))
        motions.append(window[LAST_MOTION[0]] - window[LAST_MOTION[1]])  # the tip is the target minus the error
    per_arm_cases = len(cases) // len({id(arm) for arm, _ in cases})
    return np.array(targets), np.array(errors), per_arm_cases, np.array(motions)


def along_and_across(errors: np.ndarray, motions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each error's component along its case's motion (positive: the target lies ahead) and across it."""
    u = motions / np.linalg.norm(motions, axis=1, keepdims=True)
    return (errors * u).sum(1), errors[:, 0] * u[:, 1] - errors[:, 1] * u[:, 0]


if __name__ == "__main__":
    targets, errors, k, motions = late_errors()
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
    along, across = along_and_across(errors, motions)
    print(f"the tip's last motion {1e3 * np.linalg.norm(motions, axis=1).mean():.2f} mm (mean length); the error "
          f"along it {1e3 * along.mean():+.3f} mm (s.d. {1e3 * along.std():.3f}, {np.mean(along > 0):.0%} ahead), "
          f"across it {1e3 * across.mean():+.3f} mm (s.d. {1e3 * across.std():.3f})")  # fmt: skip
