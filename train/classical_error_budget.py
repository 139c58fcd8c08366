"""What sets the classical controller's late error? One non-ideality of the rig-grade arm removed at a time.

    python train/classical_error_budget.py            # 40 rig-grade tuning cases per row; about 3 minutes on 2 cores
    python train/classical_error_budget.py --splits heldout shifted ideal --rows estimate   # a row on the test arms

The tuned stack on the 40 rig-grade tuning cases (``headline --splits tuning``: 10 arms x 4 random targets, one
env per arm started by the calibration reset), once on the arms as drawn and once per row of :data:`ABLATIONS` on
the same arms with one effect removed (``dataclasses.replace`` of the rig instance; ``sensor`` makes the mocap
noise-free instead). The controller calibrates on the arm it drives, as on the rig. Prints the true and the
measured tip error (cm) at the 6th and the 10th second, and the paired difference to the arms as drawn at the 10th
second, bootstrapped over arms. A row that takes the late error to the registration floor (0 where the markers
and the frame are removed) names what the 10th second is made of. docs/leaderboard.md (issue 24) has the figures.

The last two rows are not arms but controllers on the arms as drawn. The first is an oracle: what the frame's
rotation ``a`` does to the controller, taken out. Alg. 1 chains each segment's tangent from the base angle, so a
rotated frame reads every curvature off by ``+-2 sin(a) / L``, alternating along the arm (:func:`frame_bias`), and
the loops hold the arm there; the row adds that bias, computed from the arm's true ``a`` (which no controller
knows), to the set-points. It says how much a controller that registered its frame as well as that could win. The
second is what a controller could do: it estimates ``a`` through the backend (:func:`estimated_rotation`: after the
calibration, each channel group of the calibration's zig-zag program is stepped up and back to rest, and the
curvatures Alg. 1 reads at rest, averaged over the two groups so that their hysteresis cancels, hold the alternating
pattern of :func:`frame_bias`). ``--splits`` runs the arms as drawn and the ``--rows`` named (by a word of their
names) on other splits of ``headline``, each paired with the arms as drawn in both windows.
"""

import argparse
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import gymnasium as gym
import numpy as np

import softarm_gym  # noqa: F401  (registers the ids)
from softarm_gym import kinematics as kin
from softarm_gym.control.calibration import CalibrationSettings, _groups, _hold, _steady_curvatures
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
    "the frame's curvature bias taken out by the true angle (an oracle)": {"compensate": "oracle"},
    "the frame's curvature bias taken out by an estimate through the backend": {"compensate": "estimate"},
}  # fmt: skip


def frame_bias(angle: float, segment_length: float, n_segments: int) -> np.ndarray:
    """What Alg. 1 reads, 1/m, on a straight arm seen in a frame rotated by ``angle``: each chord turns by
    ``angle``, and each segment's start tangent is the last one's end, so the bias alternates along the arm."""
    return 2.0 * np.sin(angle) / segment_length * np.where(np.arange(n_segments) % 2 == 0, 1.0, -1.0)


def estimated_rotation(env) -> float:
    """The frame rotation ``a`` (rad) that :func:`frame_bias` best explains in the curvatures Alg. 1 reads at rest
    after each channel group of the calibration's program (``CalibrationSettings``: up to both levels and back),
    the two groups averaged (their zig-zags are opposite, so is their hysteresis), each segment weighted by the
    inverse variance of its per-frame reading. Runs through the backend; the env must be reset afterwards."""
    backend = env.unwrapped.backend
    s, period, n = CalibrationSettings(), backend.control_period, backend.n_segments
    settle, average = round(s.settle / period), round(s.average / period)
    rests, spreads = [], []
    for group in _groups(n):
        for level in (*s.levels, s.levels[0], 0.0):
            markers, _ = _hold(backend, np.where(group, level * backend.stroke, 0.0), settle + average)
        rests.append(_steady_curvatures(markers[settle:], backend.base_angle))
        frames = kin.curvatures_from_markers(markers[settle:], backend.base_angle)[0]  # every frame at once
        spreads.append(np.nanstd(frames, axis=0))
    backend.set_piston_targets(np.zeros(2 * n))
    pattern = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)  # frame_bias's signs
    weight = 1.0 / np.mean(spreads, axis=0) ** 2
    bias = float(np.sum(weight * pattern * np.mean(rests, axis=0)) / np.sum(weight))  # 2 sin(a) / L
    return math.asin(float(np.clip(bias * backend.segment_length / 2.0, -1.0, 1.0)))


class FrameCompensated:
    """The classical controller with the :func:`frame_bias` of a frame rotation (the arm's true one, or an
    estimate) added to its set-points."""

    def __init__(self, env, angle: float) -> None:
        self.policy = ClassicalPolicy(env)
        self.set_angle(env, angle)

    def set_angle(self, env, angle: float) -> None:
        base, self.angle = env.unwrapped, angle
        self.bias = frame_bias(angle, base.geometry.segment_length, base.geometry.n_segments) / base.curvature_limit

    def predict(self, obs, episode_start):
        action, state = self.policy.predict(obs, episode_start=episode_start)
        return np.clip(action + self.bias, -1.0, 1.0).astype(np.float32), state

    def reset(self) -> None:
        self.policy.reset()


def run(name: str, quick: bool = False, split: str = "tuning") -> tuple[str, dict[str, list[float]]]:
    """The classical controller's true and measured error (cm) in each window on every case of ``split`` (the
    ideal arm has no effect to remove: only the controller rows apply there), one effect removed (``quick``: 2
    arms; for the tests)."""
    changes = dict(ABLATIONS[name])
    noise = "noise_free" if changes.pop("sensor", False) else "default"
    compensate = changes.pop("compensate", None)

    def make(arm):
        if arm is not None:
            rig = {"realism": "rig", "rig_instance": replace(arm, **changes)}
        elif changes:
            raise ValueError(f"{name!r} changes a rig-grade arm; the ideal arm has none of it")
        env = gym.make("SoftArm-Reach-v0", max_episode_steps=200, control_mode="curvature", noise=noise,
                       **({} if arm is None else rig))  # fmt: skip
        if not compensate:
            return env, ClassicalPolicy(env)
        angle = 0.0 if arm is None or compensate == "estimate" else arm.mocap_angle  # "estimate": set below
        return env, FrameCompensated(env, angle)

    out: dict[str, list[float]] = {f"{kind} {w}": [] for kind in ("true", "measured") for w in WINDOWS}
    out["angle error"] = []
    env_of: object = None
    for env, agent, (arm, seed) in per_arm(headline.cases(split, quick), make):
        if compensate == "estimate" and env is not env_of:  # once an env (an arm), after per_arm's calibration
            agent.set_angle(env, estimated_rotation(env))
            out["angle error"].append(agent.angle - (0.0 if arm is None else arm.mocap_angle))
        env_of = env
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


def split_table(results: dict[tuple[str, str], dict[str, list[float]]], rows: list[str], splits: list[str]) -> str:
    """Each row on each split, true error (cm) in both windows, paired with the arms as drawn (over arms)."""
    lines = ["| split | row | cases | 6th s | 10th s | 6th s - as drawn [95 %] | 10th s - as drawn [95 %] |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for split in splits:
        first, arms = results[(split, "as drawn")], headline.case_arms(split)
        for row in rows:
            out = results[(split, row)]
            paired = [paired_interval(out[f"true {w}"], first[f"true {w}"], 0, 4000, arms) for w in WINDOWS]
            cells = [split, row, str(len(out["true 10th"])), *(f"{np.mean(out[f'true {w}']):.3f}" for w in WINDOWS)]
            cells += [f"{m:+.3f} [{lo:+.3f}, {hi:+.3f}]" for m, lo, hi in paired]
            lines.append(f"| {' | '.join(cells)} |")
    return "\n".join(lines)


def _job(job: tuple[str, str]) -> tuple[tuple[str, str], dict[str, list[float]]]:
    split, name = job
    return (split, name), run(name, split=split)[1]


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--splits", nargs="+", choices=(*headline.SPLITS, "tuning"), default=["tuning"])
    p.add_argument("--rows", nargs="+", default=[], help="with --splits: rows whose name holds one of these words")
    args = p.parse_args()
    if args.splits != ["tuning"]:
        rows = ["as drawn", *(n for n in ABLATIONS if n != "as drawn" and any(w in n for w in args.rows))]
        with ProcessPoolExecutor(2) as pool:
            results = dict(pool.map(_job, [(split, row) for split in args.splits for row in rows]))
        print(split_table(results, rows, args.splits))
        for split in args.splits:
            for row in rows:
                if errors := results[(split, row)]["angle error"]:
                    e = np.degrees(np.abs(errors))
                    print(f"{split}, {row}: the estimate's error {e.mean():.3f} deg mean, {e.max():.3f} deg at most")
        raise SystemExit(0)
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
    errors = np.degrees(results[list(ABLATIONS)[-1]]["angle error"])
    print(f"the estimate's error: {np.abs(errors).mean():.3f} deg mean, {np.abs(errors).max():.3f} deg at most")
