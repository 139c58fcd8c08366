"""The identification benchmark: a hidden simulated arm, identified from its logs alone.

    python -m softarm_gym.sysid.benchmark --out docs/sysid_benchmark.json     # about 5 minutes on 2 cores

1. A hidden rig instance (:func:`~softarm_gym.sysid.fit.hidden_instance`: every factor and
   magnitude of the preset perturbed by up to 20 %, marker offsets and the mocap frame drawn
   within their ranges), rig-grade realism and mocap noise on.
2. A 60 s excitation log of it, and a 10 s held-out log with other inputs.
3. The fit (timed), the recovered-versus-true table, the held-out tip prediction error of the
   prior and of the fitted model.
4. The classical baseline on the hidden arm, steady point-to-point (Table IV, A-D), with the
   calibration it would get from the fitted twin, from the prior model, and from calibrating
   on the hidden arm itself (the reference: what a lab gets by calibrating on the rig).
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

__all__ = ["run", "main"]


def _log(path: Path, instance: RigInstance, duration: float, seed: int, program_seed: int) -> Path:
    from softarm_gym.sysid.excite import ExcitationSettings, run_excitation

    env = gym.make("SoftArm-Reach-Rig-v0", rig_instance=instance, control_mode="piston")
    return run_excitation(env, path, ExcitationSettings(duration=duration), seed=seed, program_seed=program_seed)


def _baseline_error(arm: RigInstance, calibration: Any, trials: int) -> dict[str, float]:
    from softarm_gym.evaluation.reproduction import mean_row
    from softarm_gym.evaluation.suite import PolicySpec, steady_point_to_point

    def factory(env: gym.Env) -> Any:
        from softarm_gym.control.classical import ClassicalPolicy

        return ClassicalPolicy(env, calibration)

    spec = PolicySpec("classical", "curvature", factory)
    return mean_row(steady_point_to_point(spec, trials, realism="rig", rig_instance=arm))


def run(seed: int = 1, duration: float = 60.0, holdout: float = 10.0, trials: int = 5) -> dict[str, Any]:
    from softarm_gym.control.calibration import calibrate
    from softarm_gym.envs.runlog import read_log
    from softarm_gym.sysid.fit import Replay, fit, hidden_instance, values_of

    hidden = hidden_instance(seed)
    prior = RealismRanges().nominal
    with tempfile.TemporaryDirectory() as folder:
        fit_log = read_log(_log(Path(folder) / "fit.mcap", hidden, duration, seed=0, program_seed=0))
        held_log = read_log(_log(Path(folder) / "held.mcap", hidden, holdout, seed=1, program_seed=7))
    start = time.perf_counter()
    result = fit([fit_log], prior)
    fit_time = time.perf_counter() - start
    truth = dict(zip((p.name for p in result.params), values_of(hidden, result.params).tolist(), strict=True))
    table = {
        name: {
            "prior": p.prior,
            "true": truth[name],
            "fitted": result.values[name],
            "error_pct": 100 * (result.values[name] - truth[name]) / abs(truth[name]) if truth[name] else None,
            "standard_error": result.standard_errors.get(name),
            "identifiable": name in result.identifiable,
            "why_not": result.not_identifiable.get(name),
        }
        for name, p in ((p.name, p) for p in result.params)
    }
    held = Replay([held_log], SystemParams(), 1)
    prediction = {
        "prior_tip_rms_mm": 1e3 * held.tip_rms(prior),
        "fitted_tip_rms_mm": 1e3 * held.tip_rms(result.instance),
        "true_model_tip_rms_mm": 1e3 * held.tip_rms(hidden),
    }

    def calibration_on(arm: RigInstance) -> Any:
        env = gym.make("SoftArm-Reach-Rig-v0", rig_instance=arm)
        env.reset(seed=0)
        return calibrate(env)

    baseline = {
        "fitted twin's calibration": _baseline_error(hidden, calibration_on(result.instance), trials),
        "prior model's calibration": _baseline_error(hidden, calibration_on(prior), trials),
        "calibrated on the hidden arm": _baseline_error(hidden, calibration_on(hidden), trials),
    }
    return {
        "seed": seed,
        "log_s": duration,
        "holdout_s": holdout,
        "fit_time_s": fit_time,
        "fit": {
            "iterations": result.iterations,
            "replays": result.rollouts,
            "cost_before": result.cost_before,
            "cost_after": result.cost_after,
            "latency": result.latency,
        },
        "parameters": table,
        "holdout": prediction,
        "baseline_table_iv": baseline,
        "identifiable_within_5pct": all(
            abs(row["error_pct"]) <= 5 for row in table.values() if row["identifiable"] and row["error_pct"] is not None
        ),
    }


def main(argv: list[str] | None = None) -> None:
    p = command_parser("python -m softarm_gym.sysid.benchmark", __doc__)
    p.add_argument("--seed", type=int, default=1, help="which hidden arm")
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--trials", type=int, default=5, help="steady Table IV trials a target")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    out = run(args.seed, args.duration, trials=args.trials)
    print(
        f"fit: {out['fit_time_s']:.0f} s; held-out tip RMS: prior {out['holdout']['prior_tip_rms_mm']:.2f} mm, "
        f"fitted {out['holdout']['fitted_tip_rms_mm']:.2f} mm (the true model: "
        f"{out['holdout']['true_model_tip_rms_mm']:.2f} mm, the noise)"
    )
    print("| parameter | prior | true | fitted | error % | identifiable |\n|---|---|---|---|---|---|")
    for name, row in out["parameters"].items():
        error = "" if row["error_pct"] is None else f"{row['error_pct']:+.2f}"
        print(
            f"| {name} | {row['prior']:.4g} | {row['true']:.4g} | {row['fitted']:.4g} | {error} | "
            f"{'yes' if row['identifiable'] else 'no'} |"
        )
    for label, row in out["baseline_table_iv"].items():
        print(f"baseline with the {label}: {row['pos_cm']:.3f} cm, {row['rot_deg']:.2f} deg")
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
