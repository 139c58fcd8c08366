"""Tune the classical stack as a lab would: on training arms only, then write the gains file it runs.

    python -m softarm_gym.evaluation.tune_classical --out runs/tune           # the grid, resumable
    python -m softarm_gym.evaluation.tune_classical --out runs/tune --write softarm_gym/control/tuned_gains.json

The training arms are rig instances of their own stream (``draw_instance(default_rng([TRAIN_STREAM, i]), 1)``),
disjoint from the 20 shifted rigs (stream 2014, fixed in a file), the rig pools (stream 7) and the held-out
arms of the evaluation (``classical_eval``, stream 9001); their targets are the Reach task's random ones with
seeds of their own, never the suite's targets A-D. For each point of a small grid (the fused estimator's
mocap-correction time constant and settled band, and a scale on the outer PI) it measures, from rest:

* ``rig``: the self-calibrated stack on every training arm and target, true tip error averaged over the 6th
  and over the 10th second;
* ``ideal``: the same on the ideal arm with noise (random targets of their own), 6th second.

The chosen point minimizes the rig error (mean of the two windows) among the points whose ideal error stays
within ``--ideal-budget`` (the ideal arm must not pay for the rig). Each point's result is a JSON file under
``<out>/points``: a second run skips what is there (resumable) and a grid point is never measured twice.

``--objective speed`` tunes for time to accuracy instead, on :data:`SPEED_GRID` (faster outer gains, with the
PI's anti-windup, and faster mocap corrections, around the accuracy-tuned point): the least restricted mean
settling time within 0.25 cm on the training arms (:mod:`softarm_gym.evaluation.metrics`, censored at the 10 s
episode's end), among the points within the ideal budget whose rig 10th-second error stays within
``--late-margin`` of the accuracy-tuned point's, measured in the same grid. On today's grid it chooses the
accuracy-tuned point itself (docs/control.md: faster gains cut the 6th second, but settle within 0.25 cm later
and lose the 10th second), so the package ships one tuned stack.
"""

from __future__ import annotations

import itertools
import json
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym import __version__, _progress
from softarm_gym._cli import command_parser
from softarm_gym.evaluation import metrics

PERIOD_S = 0.05
"""The control period of the episodes measured, s."""
HORIZON_S = 10.0
"""Their end (200 steps), where a case that never settles is censored."""

__all__ = ["TRAIN_STREAM", "GRID", "SPEED_GRID", "measure", "tune", "best", "fastest", "main"]

TRAIN_STREAM = 22
"""The seed stream of the training arms (see the module docstring for the streams it avoids)."""
TARGET_SEEDS = {"rig": 50_000, "ideal": 60_000}
"""First env seed of the training targets (the suite's parts use 0-40_100)."""
GRID: dict[str, tuple[float, ...]] = {
    "bias_time_constant": (0.4, 0.5, 0.6, 0.8, 1.0),
    "settled_band": (1.0, 2.0),
    "pi_scale": (0.75, 1.0, 1.25),
}
BASE_PI = (4.0e-4, 3.0e-3)
"""The outer PI the scale multiplies (the default stack's kp, ki)."""
SPEED_GRID: dict[str, tuple[float, ...]] = {
    "bias_time_constant": (0.3, 0.45, 0.6),
    "settled_band": (1.0, 2.0),
    "pi_scale": (1.0, 1.5, 2.0, 3.0),
}
"""The speed objective's grid: it holds the accuracy-tuned point (0.6, 2.0, 1.0), its reference."""
ACCURACY_POINT = {"bias_time_constant": 0.6, "settled_band": 2.0, "pi_scale": 1.0}
"""The point ``tuned_gains.json`` holds (the accuracy objective's choice)."""
SETTLE_CM = 0.25
"""The speed objective's tolerance, cm."""


def _episode_errors(env: Any, policy: Any, seed: int) -> np.ndarray:
    """True tip error per step, cm, of one 200-step episode from rest (a fault leaves NaN: the point fails)."""
    from softarm_gym.evaluation.classical_eval import episode

    return episode(env, policy, seed)[0]


def gains_of(point: dict[str, float], provenance: dict[str, Any] | None = None) -> Any:
    """The :class:`~softarm_gym.control.gains.ClassicalGains` of a grid point, for the paper's arm design."""
    from softarm_gym.control.gains import ClassicalGains

    return ClassicalGains(
        6, 0.033, 0.05, point["bias_time_constant"], point["settled_band"],
        BASE_PI[0] * point["pi_scale"], BASE_PI[1] * point["pi_scale"], provenance or {},
    )  # fmt: skip


def measure(point: dict[str, float], n_arms: int, targets: int, ideal_targets: int) -> dict[str, Any]:
    """The errors of the tuned stack with ``point``'s gains on the training arms and the ideal arm (cm)."""
    import gymnasium as gym

    start = time.process_time()
    from softarm_gym.control.classical import ClassicalPolicy
    from softarm_gym.realism import draw_instance

    gains = gains_of(point)
    kwargs: dict[str, Any] = {"segment_control": "tuned", "gains": gains, "max_episode_steps": 200}
    rig6, rig10, rig_settle = [], [], []
    for r in range(n_arms):
        arm = draw_instance(np.random.default_rng([TRAIN_STREAM, r]), 1.0)
        env = gym.make("SoftArm-Reach-v0", realism="rig", rig_instance=arm, **kwargs)
        policy = ClassicalPolicy(env)
        for t in range(targets):
            errors = _episode_errors(env, policy, TARGET_SEEDS["rig"] + 100 * r + t)
            rig6.append(float(errors[100:120].mean()))
            rig10.append(float(errors[180:200].mean()))
            rig_settle.append(metrics.settling_time(errors, PERIOD_S, SETTLE_CM))
        env.close()
    env = gym.make("SoftArm-Reach-v0", **kwargs)
    policy = ClassicalPolicy(env)
    ideal = [_episode_errors(env, policy, TARGET_SEEDS["ideal"] + t) for t in range(ideal_targets)]
    env.close()
    ideal_settle = [metrics.settling_time(e, PERIOD_S, SETTLE_CM) for e in ideal]
    return {
        "point": point,
        "rig_6th_cm": float(np.mean(rig6)),
        "rig_10th_cm": float(np.mean(rig10)),
        "rig_worst_10th_cm": float(np.max(rig10)),
        "ideal_6th_cm": float(np.mean([e[100:120].mean() for e in ideal])),
        "rig_settle_rmst_s": metrics.restricted_mean(rig_settle, HORIZON_S),
        "rig_settled": float(np.isfinite(rig_settle).mean()),
        "ideal_settle_rmst_s": metrics.restricted_mean(ideal_settle, HORIZON_S),
        "cpu_s": round(time.process_time() - start, 1),
    }


def _key(point: dict[str, float]) -> str:
    return "__".join(f"{name}={point[name]:g}" for name in sorted(point))


def _points(grid: dict[str, tuple[float, ...]]) -> list[dict[str, float]]:
    names = list(grid)
    return [dict(zip(names, values, strict=True)) for values in itertools.product(*(grid[n] for n in names))]


def tune(
    out: Path,
    grid: dict[str, tuple[float, ...]] = GRID,
    n_arms: int = 10,
    targets: int = 4,
    ideal_targets: int = 8,
    workers: int = 2,
) -> list[dict[str, Any]]:
    """Measure every grid point not measured yet under ``out/points``; returns all results."""
    folder = Path(out) / "points"
    folder.mkdir(parents=True, exist_ok=True)
    todo = [p for p in _points(grid) if not (folder / f"{_key(p)}.json").is_file()]
    with _progress.progress(len(todo), "tune classical", unit="point"):
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [(p, pool.submit(measure, p, n_arms, targets, ideal_targets)) for p in todo]
            for point, future in futures:
                result = future.result()
                (folder / f"{_key(point)}.json").write_text(json.dumps(result, indent=1))
                _progress.tick()
    return [json.loads((folder / f"{_key(p)}.json").read_text()) for p in _points(grid)]


def best(results: list[dict[str, Any]], ideal_budget: float) -> dict[str, Any]:
    """The point with the least rig error (mean of the two windows) within the ideal budget."""
    allowed = [r for r in results if r["ideal_6th_cm"] <= ideal_budget and np.isfinite(r["rig_10th_cm"])]
    if not allowed:
        raise SystemExit(f"no grid point keeps the ideal arm within {ideal_budget} cm; widen the grid")
    return min(allowed, key=lambda r: (r["rig_6th_cm"] + r["rig_10th_cm"]) / 2)


def fastest(results: list[dict[str, Any]], ideal_budget: float, late_margin: float) -> dict[str, Any]:
    """The point with the least rig restricted mean settling time within 0.25 cm, among those within the ideal
    budget whose rig 10th-second error is within ``late_margin`` cm of the accuracy-tuned point's."""
    reference = next((r for r in results if r["point"] == ACCURACY_POINT), None)
    if reference is None:
        raise SystemExit(f"the speed objective needs the accuracy-tuned point {ACCURACY_POINT} in its grid")
    late = reference["rig_10th_cm"] + late_margin
    allowed = [r for r in results if r["ideal_6th_cm"] <= ideal_budget and r["rig_10th_cm"] <= late]
    return min(allowed, key=lambda r: r["rig_settle_rmst_s"])  # the reference itself is always allowed


def main(argv: list[str] | None = None) -> int:
    p = command_parser("python -m softarm_gym.evaluation.tune_classical", __doc__)
    p.add_argument("--out", type=Path, required=True, help="folder of the per-point results (resumable)")
    p.add_argument("--arms", type=int, default=10, help="training arms")
    p.add_argument("--targets", type=int, default=4, help="random targets per training arm")
    p.add_argument("--ideal-targets", type=int, default=8)
    p.add_argument(
        "--ideal-budget", type=float, default=0.035, help="cm: the ideal arm's 6th-second error cap (70 %% of its bar)"
    )
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--quick", action="store_true", help="2 arms, 1 target, 2 grid points (a smoke test)")
    p.add_argument("--write", type=Path, default=None, help="write the chosen gains to this gains file")
    p.add_argument(
        "--objective",
        choices=("accuracy", "speed"),
        default="accuracy",
        help="accuracy: least rig error (GRID); speed: least time to 0.25 cm keeping the 10th second (SPEED_GRID)",
    )
    p.add_argument("--late-margin", type=float, default=0.01, help="cm: the speed objective's 10th-second slack")
    args = p.parse_args(argv)
    speed = args.objective == "speed"
    grid, n_arms, targets, ideal_targets = SPEED_GRID if speed else GRID, args.arms, args.targets, args.ideal_targets
    if args.quick:
        grid = {"bias_time_constant": (0.6, 3.0), "settled_band": (2.0,), "pi_scale": (1.0,)}
        n_arms, targets, ideal_targets = 2, 1, 1
    start = time.perf_counter()
    results = tune(args.out, grid, n_arms, targets, ideal_targets, args.workers)
    budget = args.ideal_budget if not args.quick else float("inf")
    chosen = fastest(results, budget, args.late_margin) if speed else best(results, budget)
    order = (lambda r: r["rig_settle_rmst_s"]) if speed else (lambda r: (r["rig_6th_cm"] + r["rig_10th_cm"]) / 2)
    for r in sorted(results, key=order):
        mark = "  <- chosen" if r is chosen else ""
        settle = f"; to {SETTLE_CM} cm {r['rig_settle_rmst_s']:.2f} s" if "rig_settle_rmst_s" in r else ""
        print(
            f"{_key(r['point'])}: rig {r['rig_6th_cm']:.3f} / {r['rig_10th_cm']:.3f} cm (6th / 10th s), "
            f"worst {r['rig_worst_10th_cm']:.2f}{settle}; ideal {r['ideal_6th_cm']:.4f} cm{mark}"
        )
    if args.write is not None:
        point = chosen["point"]
        gains_of(
            point,
            {
                "command": " ".join(["python -m softarm_gym.evaluation.tune_classical", *(argv or sys.argv[1:])]),
                "training_arms": f"draw_instance(default_rng([{TRAIN_STREAM}, i]), 1.0), i < {n_arms}",
                "targets": f"Reach random targets, seeds {TARGET_SEEDS['rig']} + 100 i + t, t < {targets}; ideal "
                f"seeds {TARGET_SEEDS['ideal']} + t, t < {ideal_targets}",
                "grid": {k: list(v) for k, v in grid.items()},
                "objective": (
                    f"least rig restricted mean settling time within {SETTLE_CM} cm (10 s horizon), with the ideal "
                    f"6th s within {args.ideal_budget} cm and the rig 10th s within {args.late_margin} cm of "
                    f"{ACCURACY_POINT}'s"
                    if speed
                    else f"least rig error (6th and 10th s) with the ideal 6th s within {args.ideal_budget} cm"
                ),
                "result": chosen,
                "package_version": __version__,
                "python": platform.python_version(),
                "wall_s_this_call": round(time.perf_counter() - start, 1),
                "cpu_s_all_points": round(sum(r.get("cpu_s", float("nan")) for r in results), 1),
            },
        ).save(args.write)
        print(f"wrote {args.write}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
