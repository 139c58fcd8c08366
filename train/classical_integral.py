"""Would an integral make the classical controller better late? A probe on the classical tuning's training arms.

    python train/classical_integral.py                        # gains 0, 0.05, 0.2, 0.5 1/s; about 3 minutes on 2 cores
    python train/classical_integral.py --gains 0 0.1 --band 0.02
    python train/classical_integral.py --resolve 3e-4 6e-4    # a one-shot re-solve once settled instead
    python train/classical_integral.py --dither 0.5 1 2       # or a dither against stiction (1/m)
    python train/classical_integral.py --dither 1 --splits heldout shifted   # a chosen point on the test arms
    python train/classical_integral.py --dither 1 2 --dither-fade 2 5        # a dither that fades out, 2nd to 5th s

The tuned stack in curvature mode holds its IK set-points once the IK has converged: nothing in it sees the tip's
error after that. This probe adds what a control engineer would add first, an integral of the measured position
error on the IK's goal (the target the policy reads is moved by ``gain * period * sum(error)`` while the error is
below ``--band``, within +-2 cm), and prints the true and the measured tip error at the 6th and the 10th second on
the 40 rig-grade and 8 ideal tuning cases (``headline --splits tuning tuning_ideal``). ``--resolve`` tries the other
thing an engineer would try: no integral, but one jump of the goal by the measured error each time the arm has
settled (the tip within the given band, m, of its mean over 0.5 s, every segment within ``--curvature-tol`` of its
set-point, the error above 1 mm, at most once a second). ``--dither`` tries the remedy for stiction: a square wave
of the given amplitude on the curvature set-points, neighbouring segments in opposite phase (so the tip moves
little), flipping every ``--dither-steps`` control steps; ``--dither-fade START END`` (s) holds its amplitude until
START and fades it linearly to 0 at END, as one demagnetizes iron: the arm is shaken loose, then let settle.
``--splits`` runs other splits of ``headline`` instead (the held-out arms, the shifted rigs: where a point chosen on
the tuning arms is tested), one table row per split and variant, each paired with the first variant on the same
cases. docs/leaderboard.md (issue 24 notes) has the figures; the package's controller has none of them: none helps
beyond the noise of these cases.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor

import gymnasium as gym
import numpy as np

import softarm_gym  # noqa: F401  (registers the ids)
from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.evaluation import headline
from softarm_gym.evaluation.classical_eval import WINDOWS, paired_interval

LIMIT_M = 0.02
STILL_STEPS = 10  # 0.5 s at 20 Hz
RESOLVE_GAP = 20  # control steps between two jumps
RESOLVE_ABOVE_M = 1e-3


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


class ResolveWhenSettled(IntegralOnTheGoal):
    """The classical policy reading a target moved by the measured error, once, each time the arm has settled."""

    def __init__(self, env, still: float, curvature_tol: float) -> None:
        super().__init__(env, 0.0, 0.0)
        self.still, self.curvature_tol = still, curvature_tol
        self.curvatures = env.unwrapped.obs_layout["curvatures"]
        self.limit = env.unwrapped.curvature_limit
        self.tips: list[np.ndarray] = []
        self.set_points = np.full(env.unwrapped.geometry.n_segments, np.nan)
        self.since = 0

    def predict(self, obs, episode_start):
        if episode_start[0]:
            self.offset[:], self.tips, self.since = 0.0, [], RESOLVE_GAP
            self.set_points[:] = np.nan
        task = obs[self.task].astype(float)
        error = task[4:6]
        self.tips = [*self.tips, task[:2] - error][-STILL_STEPS:]  # the measured tip
        self.since += 1
        tips = np.array(self.tips)
        settled = (
            len(tips) == STILL_STEPS
            and np.linalg.norm(tips - tips.mean(0), axis=1).max() < self.still
            and np.abs(obs[self.curvatures] - self.set_points).max() < self.curvature_tol  # NaN before the first
        )
        if settled and self.since >= RESOLVE_GAP and np.hypot(*error) > RESOLVE_ABOVE_M:
            self.offset = np.clip(self.offset + error, -LIMIT_M, LIMIT_M)
            self.since = 0
        moved = obs.copy()
        moved[self.task.start : self.task.start + 2] += self.offset
        action, state = self.policy.predict(moved, episode_start=episode_start)
        self.set_points = self.limit * np.asarray(action, float)  # curvature mode: action = set-points / limit
        return action, state


class Dithered:
    """The classical policy with a square wave on its curvature set-points (1/m), alternating along the arm."""

    def __init__(self, env, amplitude: float, half_period: int, fade: tuple[float, float] | None = None) -> None:
        self.policy, self.half_period = ClassicalPolicy(env), int(half_period)
        period = env.unwrapped.backend.control_period
        self.fade = None if fade is None else (fade[0] / period, fade[1] / period)  # in control steps
        n = env.unwrapped.geometry.n_segments
        self.wave = amplitude / env.unwrapped.curvature_limit * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
        self.step = 0

    def predict(self, obs, episode_start):
        self.step = 0 if episode_start[0] else self.step + 1
        action, state = self.policy.predict(obs, episode_start=episode_start)
        sign = 1.0 if (self.step // self.half_period) % 2 == 0 else -1.0
        if self.fade is not None:
            start, end = self.fade
            sign *= float(np.clip((end - self.step) / (end - start), 0.0, 1.0))
        return np.clip(action + sign * self.wave, -1.0, 1.0).astype(np.float32), state


def make_agent(env, point: tuple):
    """``("integral", gain, band)``, ``("resolve", still, curvature_tol)`` or ``("dither", amplitude, steps[,
    fade_start_s, fade_end_s])``."""
    kind, a, b, *fade = point
    if kind == "dither":
        return Dithered(env, a, int(b), (fade[0], fade[1]) if fade else None)
    return IntegralOnTheGoal(env, a, b) if kind == "integral" else ResolveWhenSettled(env, a, b)


def _name(point: tuple) -> str:
    kind, a, b, *fade = point
    if kind == "integral":
        return f"integral, {a:g} 1/s"
    if kind == "resolve":
        return f"re-solve, still {a:g} m"
    return f"dither, {a:g} 1/m every {b:g} steps" + (f", fading {fade[0]:g}-{fade[1]:g} s" if fade else "")


def run(job: tuple[str, tuple]) -> tuple[str, tuple, dict[str, list[float]]]:
    split, point = job
    out: dict[str, list[float]] = {f"{kind} {w}": [] for kind in ("true", "measured") for w in WINDOWS}
    # One env per arm without classical_eval.per_arm's calibration reset: every variant here calibrates, so they
    # are paired among themselves, and the figures in docs/leaderboard.md stay the ones this loop made.
    env, arm_of = None, object()
    for arm, seed in headline.cases(split):
        if env is None or arm is not arm_of:  # one env per arm: the policy calibrates once per arm
            rig = {} if arm is None else {"realism": "rig", "rig_instance": arm}
            env = gym.make("SoftArm-Reach-v0", max_episode_steps=200, control_mode="curvature", **rig)
            agent, arm_of = make_agent(env, point), arm
        obs, _ = env.reset(seed=seed)
        errors = np.zeros((200, 2))
        for step in range(200):
            obs, _, _, _, info = env.step(agent.predict(obs, np.array([step == 0]))[0])
            errors[step] = 100 * info["true_pos_error_m"], 100 * info["pos_error_m"]
        for w, window in WINDOWS.items():
            out[f"true {w}"].append(float(errors[window, 0].mean()))
            out[f"measured {w}"].append(float(errors[window, 1].mean()))
    return split, point, out


def split_table(results: dict, points: list[tuple], splits: list[str]) -> str:
    """One row per split and variant: true error (cm) in both windows, each paired with the first variant."""
    rows = ["| split | probe | cases | 6th s true | 10th s true | 6th s - first [95 %] | 10th s - first [95 %] |",
            "|---|---|---|---|---|---|---|"]  # fmt: skip
    for split in splits:
        for point in points:
            out, first = results[(split, point)], results[(split, points[0])]
            paired = [paired_interval(out[f"true {w}"], first[f"true {w}"], resamples=4000) for w in WINDOWS]
            means = [f"{np.mean(out[f'true {w}']):.3f}" for w in WINDOWS]
            cells = [split, _name(point), str(len(out["true 10th"])), *means]
            cells += [f"{m:+.3f} [{lo:+.3f}, {hi:+.3f}]" for m, lo, hi in paired]
            rows.append(f"| {' | '.join(cells)} |")
    return "\n".join(rows)


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--gains", nargs="+", type=float, default=[0.0, 0.05, 0.2, 0.5], help="1/s")
    p.add_argument("--band", type=float, default=0.01, help="m: the integral runs below this position error")
    p.add_argument("--resolve", nargs="+", type=float, metavar="STILL", help="m: re-solve once settled instead")
    p.add_argument("--curvature-tol", type=float, default=0.3, help="1/m: settled, for --resolve")
    p.add_argument("--dither", nargs="+", type=float, metavar="AMPLITUDE", help="1/m: dither the set-points instead")
    p.add_argument("--dither-steps", type=int, default=2, help="control steps per half period, for --dither")
    p.add_argument("--dither-fade", nargs=2, type=float, metavar=("START", "END"),
                   help="s: the dither fades linearly from START to 0 at END")  # fmt: skip
    p.add_argument("--splits", nargs="+", choices=headline.SPLITS + headline.TUNING_SPLITS,
                   default=list(headline.TUNING_SPLITS), help="the cases (default: the tuning arms)")  # fmt: skip
    args = p.parse_args()
    if (args.resolve and min(args.resolve) <= 0) or (args.dither and min(args.dither) <= 0) or args.dither_steps < 1:
        p.error("--resolve and --dither take values > 0, --dither-steps an int >= 1")
    if args.dither_fade and not 0 <= args.dither_fade[0] < args.dither_fade[1]:
        p.error("--dither-fade takes START < END, both >= 0")
    fade = tuple(args.dither_fade or ())
    other = bool(args.resolve or args.dither)
    points = [("integral", gain, args.band) for gain in ([0.0] if other else args.gains)]
    points += [("resolve", still, args.curvature_tol) for still in args.resolve or []]
    points += [("dither", amplitude, args.dither_steps, *fade) for amplitude in args.dither or []]
    jobs = [(split, point) for point in points for split in args.splits]
    with ProcessPoolExecutor(2) as pool:
        results = {(split, point): out for split, point, out in pool.map(run, jobs)}
    if tuple(args.splits) != headline.TUNING_SPLITS:
        print(split_table(results, points, args.splits))
        raise SystemExit(0)
    print("| probe | rig 6th true | rig 10th true | rig 10th measured | ideal 6th true | ideal 10th true "
          "| rig 10th - the first row, paired [95 %] |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    first = np.array(results[("tuning", points[0])]["true 10th"])
    for point in points:
        rig, ideal = results[("tuning", point)], results[("tuning_ideal", point)]
        mean, low, high = paired_interval(rig["true 10th"], first, resamples=4000)  # bootstrap over cases
        print(f"| {_name(point)} | {np.mean(rig['true 6th']):.3f} | {np.mean(rig['true 10th']):.3f} "
              f"| {np.mean(rig['measured 10th']):.3f} | {np.mean(ideal['true 6th']):.3f} "
              f"| {np.mean(ideal['true 10th']):.3f} | {mean:+.3f} [{low:+.3f}, {high:+.3f}] |")  # fmt: skip
