"""The identification benchmark: hidden simulated arms, identified from their logs alone.

    python -m softarm_gym.sysid.benchmark --out docs/sysid_benchmark.json     # about 10 minutes on 2 cores

For each of two hidden arms, rig-grade realism and mocap noise on (:func:`~softarm_gym.sysid.fit.hidden_instance`:
seed 21, every factor and magnitude of the preset off by up to 20 %; and seed 22 at the edge, every one
17-20 % off; marker offsets and the mocap frame drawn within their ranges; latency 1 frame):

1. a 60 s excitation log (program seed 5) and a 10 s held-out log with other inputs (program seed 9);
2. the fit (timed), the recovered-versus-true table with the robust 95 % intervals, the held-out tip
   prediction error of the prior, the fitted and the true model;
3. the classical controller (self-calibrating, Table IV's steady point-to-point, targets A-D) run on
   the fitted twin and on the hidden arm: its steady error on each, and their difference, which is
   what a twin is for.

The claims across program seeds and arms, and the intervals' coverage, are
:mod:`softarm_gym.sysid.survey`'s.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium as gym

from softarm_gym._cli import command_parser
from softarm_gym.params import SystemParams
from softarm_gym.realism import RealismRanges, RigInstance

__all__ = ["ARMS", "arm", "identify", "controller_on", "run", "main"]

ARMS = ("hidden-21", "edge-22")
"""The benchmark's hidden arms (see :func:`arm`)."""


def arm(label: str) -> RigInstance:
    """``hidden-N``: :func:`~softarm_gym.sysid.fit.hidden_instance` of seed N; ``edge-N``: the same at
    the edge of the range (every factor and magnitude 17-20 % off)."""
    from softarm_gym.sysid.fit import hidden_instance

    kind, _, seed = label.partition("-")
    if kind not in ("hidden", "edge") or not seed.isdigit():
        raise ValueError(f"an arm is 'hidden-N' or 'edge-N' (N a seed), got {label!r}")
    return hidden_instance(int(seed), edge=0.85 if kind == "edge" else None)


def excitation_log(path: Path, instance: RigInstance, duration: float, program_seed: int, seed: int = 0) -> Path:
    from softarm_gym.sysid.excite import ExcitationSettings, run_excitation

    env = gym.make("SoftArm-Reach-Rig-v0", rig_instance=instance, control_mode="piston")
    try:
        return run_excitation(env, path, ExcitationSettings(duration=duration), seed=seed, program_seed=program_seed)
    finally:
        env.close()


def identify(
    hidden: RigInstance, program_seed: int, duration: float = 60.0, holdout: float = 10.0, holdout_seed: int = 9
) -> dict[str, Any]:
    """Excite ``hidden``, fit it, and score the fit against the truth and a held-out log."""
    from softarm_gym.envs.runlog import read_log
    from softarm_gym.sysid.fit import Replay, fit, values_of

    with tempfile.TemporaryDirectory() as folder:
        fit_log = read_log(excitation_log(Path(folder) / "fit.mcap", hidden, duration, program_seed))
        held_log = read_log(excitation_log(Path(folder) / "held.mcap", hidden, holdout, holdout_seed, seed=1))
    result = fit([fit_log], RealismRanges().nominal, log=lambda _: None)
    truth = dict(zip((p.name for p in result.params), values_of(hidden, result.params).tolist(), strict=True))
    table = {}
    for p in result.params:
        value, true, error = result.values[p.name], truth[p.name], result.standard_errors.get(p.name)
        table[p.name] = {
            "prior": p.prior,
            "true": true,
            "fitted": value,
            "error_pct": 100 * (value - true) / abs(true) if true else None,
            "standard_error": error,
            "covered": None if error is None else bool(abs(value - true) <= 1.96 * error),
            "white_noise_standard_error": result.white_noise_errors.get(p.name),
            "identifiable": p.name in result.identifiable,
            "why_not": result.not_identifiable.get(p.name),
        }
    held = Replay([held_log], SystemParams(), 1)
    return {
        "program_seed": program_seed,
        "result": result,
        "fit": {
            key: result.to_dict()[key]
            for key in (
                "iterations",
                "rollouts",
                "cost_before",
                "cost_after",
                "noise_floor",
                "termination",
                "latency",
                "latency_costs",
                "latency_ambiguous",
                "wall_time_s",
                "cpu_time_s",
            )
        }
        | {"true_latency": hidden.latency, "claimed": result.claimed},
        "parameters": table,
        "holdout": {
            "prior_tip_rms_mm": 1e3 * held.tip_rms(RealismRanges().nominal),
            "fitted_tip_rms_mm": 1e3 * held.tip_rms(result.instance),
            "true_model_tip_rms_mm": 1e3 * held.tip_rms(hidden),
        },
    }


def controller_on(instance: RigInstance, trials: int) -> dict[str, dict[str, float]]:
    """The self-calibrating classical controller's steady Table IV (A-D) on a rig-grade ``instance``."""
    from softarm_gym.evaluation.suite import PolicySpec, steady_point_to_point

    def factory(env: gym.Env) -> Any:
        from softarm_gym.control.classical import ClassicalPolicy

        return ClassicalPolicy(env)

    spec = PolicySpec("classical", "curvature", factory)
    return steady_point_to_point(spec, trials, realism="rig", rig_instance=instance)


def run(arms: dict[str, RigInstance], program_seed: int = 5, trials: int = 5) -> dict[str, Any]:
    out: dict[str, Any] = {"program_seed": program_seed, "trials": trials, "arms": {}}
    for label, hidden in arms.items():
        start = time.perf_counter()
        case = identify(hidden, program_seed)
        twin = case.pop("result").instance
        on_twin, on_arm = controller_on(twin, trials), controller_on(hidden, trials)
        case["controller"] = {
            name: {
                "twin_cm": on_twin[name]["pos_cm"],
                "arm_cm": on_arm[name]["pos_cm"],
                "difference_cm": on_twin[name]["pos_cm"] - on_arm[name]["pos_cm"],
            }
            for name in on_arm
        }
        case["wall_s"] = time.perf_counter() - start
        out["arms"][label] = case
    return out


def _print(out: dict[str, Any]) -> None:
    for label, case in out["arms"].items():
        f, h = case["fit"], case["holdout"]
        print(
            f"\n## {label}: {len(f['claimed'])} claimed; fit {f['wall_time_s']:.0f} s wall, "
            f"{f['cpu_time_s']:.0f} s CPU; "
            f"cost {f['cost_after']:.4g} (floor {f['noise_floor']:.4g}); latency {f['latency']} (true "
            f"{f['true_latency']}{', ambiguous' if f['latency_ambiguous'] else ''}); {f['termination']}"
        )
        print(
            f"held-out tip RMS: prior {h['prior_tip_rms_mm']:.2f} mm, fitted {h['fitted_tip_rms_mm']:.2f} mm, "
            f"true model {h['true_model_tip_rms_mm']:.2f} mm"
        )
        print("| parameter | true | fitted | error % | 95 % interval % | claimed |\n|---|---|---|---|---|---|")
        for name, row in case["parameters"].items():
            error = "" if row["error_pct"] is None else f"{row['error_pct']:+.2f}"
            se = row["standard_error"]
            width = "" if se is None or not row["true"] else f"+-{100 * 1.96 * se / abs(row['true']):.2f}"
            print(
                f"| {name} | {row['true']:.4g} | {row['fitted']:.4g} | {error} | {width} | "
                f"{'yes' if row['identifiable'] else 'no'} |"
            )
        print("| target | twin cm | arm cm | difference cm |\n|---|---|---|---|")
        for name, row in case["controller"].items():
            print(f"| {name} | {row['twin_cm']:.3f} | {row['arm_cm']:.3f} | {row['difference_cm']:+.3f} |")


def main(argv: list[str] | None = None) -> None:
    p = command_parser("python -m softarm_gym.sysid.benchmark", __doc__)
    p.add_argument("--arms", nargs="+", default=list(ARMS), help="hidden-N or edge-N (default: %(default)s)")
    p.add_argument("--program-seed", type=int, default=5)
    p.add_argument("--trials", type=int, default=5, help="steady Table IV trials a target")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    out = run({label: arm(label) for label in args.arms}, args.program_seed, args.trials)
    _print(out)
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
