"""Tracking at speed: the same random reachable paths at 1x, 2x, 4x and 8x the paper's leg speed, every policy.

    python -m softarm_gym.evaluation.tracking --out results/tracking                    # classical and paper
    python -m softarm_gym.evaluation.tracking --policies classical paper runs/my_path_run --out results/tracking
    python -m softarm_gym.evaluation.tracking --quick --out /tmp/tracking                # a smoke test

A case is one random reachable path (``SoftArm-PathTrack-v0``'s ``path="random"``: 5 s at its first pose, three
legs, 5 s hold) on one arm, run at each speed of :data:`~softarm_gym.tasks.path.SPEEDS` (``speed=k``: the
legs take ``7 / k`` s, the same path at every speed). Its score is the RMS of the true tip position error over
the legs, from the end of the first hold to the end of the last leg (cm): the hold lets every policy reach the
path's start from rest, and the last hold, a reach, is left out. The episode ends with the last leg.

Splits, as the headline's (:mod:`softarm_gym.evaluation.headline`): ``shifted`` (the 20 shifted rigs, 2 paths
each), ``heldout`` (its 20 held-out arms, 2 paths each) and ``ideal`` (8 paths). One env per arm and speed,
started by a calibration reset of its own, so that every policy meets the same paths and noise. Reported per
split and speed: each policy's mean RMS with its 95 % interval over arms, and the paired difference against each
classical row; a table and a plot of RMS against speed.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym._cli import command_parser
from softarm_gym.evaluation.classical_eval import episode, paired_interval, per_arm
from softarm_gym.evaluation.headline import CLASSICAL_ROWS, HEADLINE_SEEDS, cases, mean_interval
from softarm_gym.evaluation.metrics import FAULT_CM
from softarm_gym.evaluation.report import write_result
from softarm_gym.tasks.path import SPEEDS

__all__ = ["SPLITS", "HOLD_S", "LEGS_S", "path_cases", "tracking_rms", "run_split", "evaluate", "table", "main"]

SPLITS = ("shifted", "heldout", "ideal")
HOLD_S = 5.0
"""The random path's first hold (and last), s."""
LEGS_S = 21.0
"""The random path's three legs at the paper's speed (7 s each), s."""
PATH_SEEDS = HEADLINE_SEEDS + 200_000


def path_cases(split: str, quick: bool = False) -> list[tuple[Any, int]]:
    """(rig instance or None, path seed) of every case: the headline's arms, 2 paths an arm (8 on the ideal arm;
    ``quick``: 2 arms, 1 path each, 2 on the ideal arm)."""
    arms = list(dict.fromkeys(arm for arm, _ in cases(split, quick)))  # each arm once, in order
    per = (1 if quick else 2) if split != "ideal" else (2 if quick else 8)
    if split == "ideal":
        return [(None, PATH_SEEDS + 50_000 + i) for i in range(per)]
    return [(arm, PATH_SEEDS + 100 * r + k) for r, arm in enumerate(arms) for k in range(per)]


def _arms_of(split: str, quick: bool) -> list[int]:
    """Each path case's cluster for the intervals: its arm's index (a cluster of its own on the ideal arm)."""
    out: list[int] = []
    seen: dict[int, int] = {}
    for i, (arm, _) in enumerate(path_cases(split, quick)):
        out.append(-1 - i if arm is None else seen.setdefault(id(arm), len(seen)))
    return out


def tracking_rms(errors_cm: np.ndarray, period: float, speed: float) -> float:
    """RMS of the true position error over the legs (after the first hold, to the last leg's end), cm; a fault
    scores :data:`~softarm_gym.evaluation.metrics.FAULT_CM`."""
    first = round(HOLD_S / period)
    last = first + math.ceil(LEGS_S / speed / period)
    window = np.nan_to_num(np.asarray(errors_cm, float)[first:last], nan=FAULT_CM)
    return float(np.sqrt(np.mean(window**2)))


def run_split(policy: str, split: str, speed: float, quick: bool = False) -> list[float]:
    """Each case's tracking RMS (cm) of ``policy`` (a name of ``compare``, or a run) at ``speed``."""
    import gymnasium as gym

    from softarm_gym.evaluation.compare import make_spec

    spec = make_spec(policy)
    period = 0.05
    steps = round(HOLD_S / period) + math.ceil(LEGS_S / speed / period)

    def make(arm: Any) -> tuple[Any, Any]:
        rig = {} if arm is None else {"realism": "rig", "rig_instance": arm}
        kwargs = {"control_mode": spec.control_mode, **spec.env_kwargs, **rig}
        env = gym.make("SoftArm-PathTrack-v0", path="random", speed=speed, max_episode_steps=steps, **kwargs)
        return env, spec.factory(env)

    out = []
    for env, agent, (_, seed) in per_arm(path_cases(split, quick), make):
        if hasattr(agent, "reset"):
            agent.reset()
        pos, _ = episode(env, agent, seed, steps=steps)
        out.append(tracking_rms(pos, float(env.unwrapped.backend.control_period), speed))
    return out


def _job(args: tuple[str, str, float, bool]) -> tuple[str, str, float, list[float]]:
    policy, split, speed, quick = args
    return policy, split, speed, run_split(policy, split, speed, quick)


def evaluate(
    policies: list[str],
    quick: bool = False,
    workers: int = 2,
    splits: tuple[str, ...] = SPLITS,
    speeds: tuple[float, ...] = SPEEDS,
) -> dict[str, Any]:
    """Every policy on every split at every speed (``workers`` processes): the raw RMS and the intervals."""
    jobs = [(p, s, v, quick) for p in policies for s in splits for v in speeds]
    raw: dict[str, dict[str, dict[str, list[float]]]] = {p: {s: {} for s in splits} for p in policies}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for policy, split, speed, rms in pool.map(_job, jobs):
            raw[policy][split][f"{speed:g}x"] = rms
    summary: dict[str, Any] = {}
    for split in splits:
        arms = _arms_of(split, quick)
        rows: dict[str, Any] = {}
        for policy in policies:
            rows[policy] = {}
            for speed in speeds:
                key = f"{speed:g}x"
                entry: dict[str, Any] = {"rms_cm": mean_interval(raw[policy][split][key], groups=arms)}
                for base in CLASSICAL_ROWS:
                    if base in policies and base != policy:
                        entry[f"vs {base}"] = paired_interval(
                            raw[policy][split][key], raw[base][split][key], groups=arms
                        )
                rows[policy][key] = entry
        summary[split] = {"cases": len(path_cases(split, quick)), "policies": rows}
    return {"policies": policies, "speeds": list(speeds), "quick": quick, "summary": summary, "raw": raw}


def table(result: dict[str, Any]) -> str:
    """RMS against speed, a table per split: mean [95 % CI]; paired difference against the classical rows."""
    speeds = [f"{v:g}x" for v in result["speeds"]]
    lines = []
    for split, rows in result["summary"].items():
        lines += [
            f"\n{split} ({rows['cases']} paths): tracking RMS over the legs, cm: mean [95 % CI]; below it the paired "
            "difference against classical / paper [95 % CI]\n",
            "| policy | " + " | ".join(speeds) + " |",
            "|---|" + "---|" * len(speeds),
        ]
        for policy, row in rows["policies"].items():
            name = Path(policy).name or policy
            lines.append(f"| {name} | " + " | ".join(_ci(row[k]["rms_cm"]) for k in speeds) + " |")
            for base in CLASSICAL_ROWS:
                if f"vs {base}" in row[speeds[0]]:
                    pairs = " | ".join(_ci(row[k][f"vs {base}"], signed=True) for k in speeds)
                    lines.append(f"| {name} - {base} | {pairs} |")
    return "\n".join(lines)


def _ci(x: list[float], signed: bool = False) -> str:
    f = "+.3f" if signed else ".3f"
    return f"{x[0]:{f}} [{x[1]:{f}}, {x[2]:{f}}]"


def plot(result: dict[str, Any], out: Path) -> Path:
    """``tracking.png``: RMS against speed, a panel per split, a line per policy with its interval."""
    from matplotlib.figure import Figure

    splits = list(result["summary"])
    fig = Figure(figsize=(4.0 * len(splits), 3.4))
    speeds = result["speeds"]
    for i, split in enumerate(splits):
        ax = fig.add_subplot(1, len(splits), i + 1)
        for policy, row in result["summary"][split]["policies"].items():
            rms = np.array([row[f"{v:g}x"]["rms_cm"] for v in speeds])
            ax.plot(speeds, rms[:, 0], marker="o", label=Path(policy).name or policy)
            ax.fill_between(speeds, rms[:, 1], rms[:, 2], alpha=0.2)
        ax.set_xscale("log", base=2)
        ax.set_xticks(speeds, [f"{v:g}x" for v in speeds])
        ax.set_xlabel("path speed (x the paper's)")
        ax.set_title(split)
        if i == 0:
            ax.set_ylabel("tracking RMS (cm)")
            ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "tracking.png"
    fig.savefig(path, dpi=110)
    return path


def main(argv: list[str] | None = None) -> int:
    p = command_parser("python -m softarm_gym.evaluation.tracking", __doc__)
    p.add_argument("--policies", nargs="+", default=["classical", "paper"])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--quick", action="store_true", help="2 arms, 1 path each, 2 ideal paths (a smoke test)")
    p.add_argument("--splits", nargs="+", default=list(SPLITS), choices=SPLITS)
    p.add_argument("--speeds", nargs="+", type=float, default=list(SPEEDS))
    args = p.parse_args(argv)
    start = time.perf_counter()
    result = evaluate(args.policies, args.quick, args.workers, tuple(args.splits), tuple(args.speeds))
    result["wall_s"] = round(time.perf_counter() - start, 1)
    write_result(args.out, "tracking", result, table(result))
    plot(result, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
