"""The classical stacks side by side, on arms and targets nobody tuned on: which one is the strongest.

    python -m softarm_gym.evaluation.classical_eval --out results/classical      # about 10 minutes
    python -m softarm_gym.evaluation.classical_eval --quick --out /tmp/classical

Stacks (all self-calibrated through the backend, :class:`~softarm_gym.control.classical.ClassicalPolicy`):
``classical`` (the tuned stack, ``segment_control="tuned"``: what ``ClassicalPolicy(env)`` runs),
``paper`` (the paper's stack as published: Alg. 1 from the markers, pure PI) and ``default`` (the env's
default stack, the classical controller before the tuned one). Splits, each from rest, 200 steps:

* ``heldout``: rig-grade arms of a stream of their own (``draw_instance(default_rng([9001, i]), 1)``,
  disjoint from the tuning's training arms, the pools and the shifted rigs), 4 random targets each;
* ``shifted``: the suite's 20 shifted rigs, targets A-D;
* ``ideal``: the ideal arm with noise, targets A-D, 3 trials.

Every arm's env starts with a reset of its own (:data:`CALIBRATION_SEED`) before the arm's cases: a stack that
calibrates itself does so there, once per arm, and draws nothing from a case's stream, so that every stack meets
the same targets and noise on every case (calibrating takes a number from the env's generator).
Per stack and split, the true tip error averaged over the 6th and over the 10th second: mean, worst, and
success (mean position error under 1 cm and rotation under 5 deg in the window: the medium tier), and the
paired bootstrap 95 % interval of ``classical - paper`` and ``classical - default`` over the cases.
Then curvature tracking (Fig. 10/11 RMS) and the L path for each stack on both models.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from softarm_gym import _progress
from softarm_gym._cli import command_parser
from softarm_gym.evaluation.report import write_result

__all__ = ["STACKS", "HELDOUT_STREAM", "CALIBRATION_SEED", "per_arm", "arm_cases", "episode", "evaluate", "main"]

STACKS = ("classical", "paper", "default")
HELDOUT_STREAM = 9001
HELDOUT_SEEDS = 70_000
WINDOWS = {"6th": slice(100, 120), "10th": slice(180, 200)}
CALIBRATION_SEED = 89_999
"""The reset that starts every arm's env, before its cases (a self-calibrating stack calibrates there)."""


def _policy(env: Any, stack: str) -> Any:
    from softarm_gym.control.classical import ClassicalPolicy

    return ClassicalPolicy(env, stack="env" if stack == "default" else "tuned")


def _env_kwargs(stack: str) -> dict[str, Any]:
    return {} if stack == "classical" else {"segment_control": stack}


def episode(env: Any, policy: Any, seed: int, target: Any = None, steps: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """True tip position (cm) and rotation (deg) error per step of one episode of ``steps`` from rest (NaN after
    a fault)."""
    obs, _ = env.reset(seed=seed, options=None if target is None else {"target": target})
    pos, rot = np.full(steps, np.nan), np.full(steps, np.nan)
    for step in range(steps):
        action, _ = policy.predict(obs, episode_start=np.array([step == 0]))
        obs, _, terminated, _, info = env.step(action)
        pos[step], rot[step] = 100 * info["true_pos_error_m"], np.rad2deg(info["true_rot_error_rad"])
        if terminated:
            break
    return pos, rot


def _cases(split: str, quick: bool) -> list[tuple[Any, int, Any]]:
    """(rig instance or None, seed, target or None) of every case of a split."""
    from softarm_gym.evaluation.suite import POINT_TARGETS, SEEDS, shifted_rigs, target_pose
    from softarm_gym.realism import draw_instance

    n_arms = 2 if quick else 20
    if split == "heldout":
        arms = [draw_instance(np.random.default_rng([HELDOUT_STREAM, i]), 1.0) for i in range(n_arms)]
        return [
            (arm, HELDOUT_SEEDS + 100 * r + t, None) for r, arm in enumerate(arms) for t in range(2 if quick else 4)
        ]
    targets = [target_pose(name) for name in POINT_TARGETS]
    if split == "shifted":
        return [
            (arm, SEEDS["shifted"] + 100 * r + t, target)
            for r, arm in enumerate(shifted_rigs()[:n_arms])
            for t, target in enumerate(targets)
        ]
    return [(None, i, target) for target in targets for i in range(1 if quick else 3)]


def per_arm(cases: Iterable[Any], make: Callable[[Any], tuple[Any, Any]]) -> Iterator[tuple[Any, Any, Any]]:
    """``(env, agent, case)`` for every ``case`` (a tuple whose first item is its arm) in order: one env per arm,
    ``make(arm) -> (env, agent)``, started by the reset of :data:`CALIBRATION_SEED`, so that an agent that
    calibrates itself does so there, once per arm, and not on the draws of the arm's first case; closed after."""
    env: Any = None
    agent: Any = None
    arm_of_env: Any = object()
    try:
        for case in cases:
            if env is None or case[0] is not arm_of_env:
                if env is not None:
                    env.close()
                env, agent = make(case[0])
                arm_of_env = case[0]
                env.reset(seed=CALIBRATION_SEED)
            yield env, agent, case
    finally:
        if env is not None:
            env.close()


def arm_cases(stack: str, split: str, quick: bool = False) -> Iterator[tuple[Any, Any, int, Any]]:
    """``(env, policy, seed, target or None)`` of every case of ``split`` (:func:`per_arm`)."""
    import gymnasium as gym

    def make(arm: Any) -> tuple[Any, Any]:
        rig = {} if arm is None else {"realism": "rig", "rig_instance": arm}
        env = gym.make("SoftArm-Reach-v0", max_episode_steps=200, **rig, **_env_kwargs(stack))
        return env, _policy(env, stack)

    for env, policy, (_, seed, target) in per_arm(_cases(split, quick), make):
        yield env, policy, seed, target


def run_split(stack: str, split: str, quick: bool = False) -> dict[str, np.ndarray]:
    """Per case and window: position (cm) and rotation (deg) error of ``stack`` on ``split``."""
    out: dict[str, list[float]] = {f"{q}_{w}": [] for q in ("pos", "rot") for w in WINDOWS}
    for env, policy, seed, target in arm_cases(stack, split, quick):
        pos, rot = episode(env, policy, seed, target)
        for w, window in WINDOWS.items():
            out[f"pos_{w}"].append(float(pos[window].mean()))
            out[f"rot_{w}"].append(float(rot[window].mean()))
        _progress.tick()
    return {k: np.array(v) for k, v in out.items()}


def paired_interval(
    a: npt.ArrayLike, b: npt.ArrayLike, seed: int = 0, resamples: int = 10_000, groups: npt.ArrayLike | None = None
) -> list[float]:
    """Mean of ``a - b`` over paired cases and its percentile-bootstrap 95 % interval. ``groups``: each case's
    cluster (its arm): the bootstrap then draws whole clusters, since cases on one arm share the arm and its
    calibration and are not independent."""
    d = np.asarray(a, float) - np.asarray(b, float)
    rng = np.random.default_rng(seed)
    if groups is None:
        means = d[rng.integers(0, len(d), (resamples, len(d)))].mean(axis=1)
    else:
        _, first, cluster = np.unique(np.asarray(groups), return_index=True, return_inverse=True)
        cluster = np.argsort(np.argsort(first))[cluster]  # numbered in order of appearance: singletons draw as cases
        sums, sizes = np.bincount(cluster, weights=d), np.bincount(cluster)
        pick = rng.integers(0, len(sums), (resamples, len(sums)))
        means = sums[pick].sum(axis=1) / sizes[pick].sum(axis=1)
    return [float(d.mean()), float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def _summary(errors: dict[str, np.ndarray]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for w in WINDOWS:
        pos, rot = errors[f"pos_{w}"], errors[f"rot_{w}"]
        out[w] = {
            "mean_cm": float(pos.mean()),
            "worst_cm": float(pos.max()),
            "success": float(np.mean((pos < 1.0) & (rot < 5.0))),
            "mean_rot_deg": float(rot.mean()),
        }
    return out


def tracking(stack: str, quick: bool) -> dict[str, Any]:
    """Curvature tracking (Fig. 10/11 RMS after the approach) and the L path, ideal and rig-grade."""
    from softarm_gym.evaluation.suite import PolicySpec, run_curvature, run_l_path

    spec = PolicySpec(stack, "curvature", lambda env: _policy(env, stack), env_kwargs=_env_kwargs(stack))
    out = {}
    for model in ("ideal", "rig"):
        kwargs = {"realism": "rig"} if model == "rig" else {}
        curvature = run_curvature(spec, trials=1 if quick else 2, **kwargs)
        lpath = run_l_path(spec, trials=1 if quick else 3, **kwargs)
        out[model] = {
            "fig10_rms": curvature["profiles"]["fig10"]["rms_error"]["mean"],
            "fig11_rms": curvature["profiles"]["fig11"]["rms_error"]["mean"],
            "lpath_mean_cm": lpath["time_avg_pos_error_cm"],
        }
    return out


def evaluate(quick: bool = False) -> dict[str, Any]:
    splits = ("heldout", "shifted", "ideal")
    total = sum(len(_cases(s, quick)) for s in splits) * len(STACKS)
    raw: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    with _progress.progress(total, "classical stacks"):
        for stack in STACKS:
            raw[stack] = {split: run_split(stack, split, quick) for split in splits}
    result: dict[str, Any] = {"splits": {}, "tracking": {}}
    for split in splits:
        rows = {stack: _summary(raw[stack][split]) for stack in STACKS}
        for other in ("paper", "default"):
            rows[f"classical - {other}"] = {
                w: paired_interval(raw["classical"][split][f"pos_{w}"], raw[other][split][f"pos_{w}"]) for w in WINDOWS
            }
        result["splits"][split] = {"cases": len(raw["classical"][split]["pos_6th"]), **rows}
    for stack in STACKS:
        result["tracking"][stack] = tracking(stack, quick)
    return result


def table(result: dict[str, Any]) -> str:
    lines = []
    for split, rows in result["splits"].items():
        lines += [
            f"\n{split} ({rows['cases']} cases): true tip error, cm (mean / worst / success at 1 cm and 5 deg)\n",
            "| stack | 6th s | 10th s |",
            "|---|---|---|",
        ]
        for stack in STACKS:
            cells = [
                f"{r['mean_cm']:.3f} / {r['worst_cm']:.2f} / {100 * r['success']:.0f} %" for r in rows[stack].values()
            ]
            lines.append(f"| {stack} | {' | '.join(cells)} |")
        for other in ("paper", "default"):
            cells = [f"{m:+.3f} [{lo:+.3f}, {hi:+.3f}]" for m, lo, hi in rows[f"classical - {other}"].values()]
            lines.append(f"| classical - {other} (paired, 95 %) | {' | '.join(cells)} |")
    lines += ["\n| stack | model | Fig. 10 RMS (1/m) | Fig. 11 RMS (1/m) | L path mean (cm) |", "|---|---|---|---|---|"]
    for stack, models in result["tracking"].items():
        for model, r in models.items():
            lines.append(
                f"| {stack} | {model} | {r['fig10_rms']:.2f} | {r['fig11_rms']:.2f} | {r['lpath_mean_cm']:.3f} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = command_parser("python -m softarm_gym.evaluation.classical_eval", __doc__)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--quick", action="store_true", help="2 arms and fewer trials (a smoke test)")
    args = p.parse_args(argv)
    start = time.perf_counter()
    result = evaluate(args.quick)
    result["wall_s"] = round(time.perf_counter() - start, 1)
    write_result(args.out, "classical_eval", result, table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
