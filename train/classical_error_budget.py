"""What sets the classical controller's late error? One non-ideality of the rig-grade arm removed at a time.

    python train/classical_error_budget.py            # 40 rig-grade tuning cases per row; about 6 minutes on 2 cores

The tuned stack on the 40 rig-grade tuning cases (``headline --splits tuning``: 10 arms x 4 random targets, one
env per arm started by the calibration reset), once on the arms as drawn and once per row of :data:`ABLATIONS` on
the same arms with one effect removed (``dataclasses.replace`` of the rig instance; ``sensor`` makes the mocap
noise-free instead). The controller calibrates on the arm it drives, as on the rig. Prints the true and the
measured tip error (cm) at the 6th and the 10th second, and the paired difference to the arms as drawn at the 10th
second, bootstrapped over arms. A row that takes the late error to the registration floor (0 where the markers
and the frame are removed) names what the 10th second is made of. docs/leaderboard.md (issue 24) has the figures.
"""

from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import gymnasium as gym
import numpy as np

import softarm_gym  # noqa: F401  (registers the ids)
from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.evaluation import headline
from softarm_gym.evaluation.classical_eval import WINDOWS, paired_interval, per_arm

ABLATIONS = {
    "as drawn": {},
    "no ball-transfer friction": {"transfer_friction": 0.0},
    "no stiction (static = kinetic)": {"stiction_ratio": 1.0},
    "no elastomer hysteresis": {"hysteresis": 0.0},
    "no creep": {"creep_fraction": 0.0},
    "exact markers and frame": {"marker_offsets": ((0.0, 0.0),) * 7, "mocap_angle": 0.0, "mocap_offset": (0.0, 0.0)},
    "exact frame (markers as drawn)": {"mocap_angle": 0.0, "mocap_offset": (0.0, 0.0)},
    "exact markers (frame as drawn)": {"marker_offsets": ((0.0, 0.0),) * 7},
    "no latency": {"latency": 0},
    "noise-free mocap": {"sensor": True},
    "no friction, hysteresis or creep": {"transfer_friction": 0.0, "hysteresis": 0.0, "creep_fraction": 0.0},
}  # fmt: skip


def run(name: str, quick: bool = False) -> tuple[str, dict[str, list[float]]]:
    """The classical controller's true and measured error (cm) in each window on every tuning case, one effect
    removed (``quick``: 2 arms; for the tests)."""
    changes = dict(ABLATIONS[name])
    noise = "noise_free" if changes.pop("sensor", False) else "default"

    def make(arm):
        env = gym.make("SoftArm-Reach-v0", max_episode_steps=200, control_mode="curvature", realism="rig",
                       rig_instance=replace(arm, **changes), noise=noise)  # fmt: skip
        return env, ClassicalPolicy(env)

    out: dict[str, list[float]] = {f"{kind} {w}": [] for kind in ("true", "measured") for w in WINDOWS}
    for env, agent, (_, seed) in per_arm(headline.cases("tuning", quick), make):
        agent.reset()
        obs, _ = env.reset(seed=seed)
        errors = np.zeros((200, 2))
        for step in range(200):
            obs, _, _, _, info = env.step(agent.predict(obs, episode_start=np.array([step == 0]))[0])
            errors[step] = 100 * info["true_pos_error_m"], 100 * info["pos_error_m"]
        for w, window in WINDOWS.items():
            out[f"true {w}"].append(float(errors[window, 0].mean()))
            out[f"measured {w}"].append(float(errors[window, 1].mean()))
    return name, out


if __name__ == "__main__":
    with ProcessPoolExecutor(2) as pool:
        results = dict(pool.map(run, ABLATIONS))
    arms = headline.case_arms("tuning")
    first = results["as drawn"]["true 10th"]
    print("| the rig-grade arms, with | 6th s true | 10th s true | 10th s measured | 10th s - as drawn [95 %] |")
    print("|---|---|---|---|---|")
    for name, out in results.items():
        mean, low, high = paired_interval(out["true 10th"], first, resamples=4000, groups=arms)
        print(f"| {name} | {np.mean(out['true 6th']):.3f} | {np.mean(out['true 10th']):.3f} "
              f"| {np.mean(out['measured 10th']):.3f} | {mean:+.3f} [{low:+.3f}, {high:+.3f}] |")  # fmt: skip
