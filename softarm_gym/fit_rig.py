"""Fit the rig preset's uncertain magnitudes to the paper's Table IV, and hold the rest of the table out.

    python -m softarm_gym.fit_rig [--out docs/realism_fit.json] [--trials 10]

The paper's controller, run the paper's way (``segment_control="paper"``: Alg. 1
from the markers and a pure PI, no feedforward), on the rig-grade model
(``realism="rig"``: a new rig instance every trial), reaches targets A-D from
rest; the error is the mean true tip error over steps 180-200 (the 10th
second: Table IV's "after a settling period"). Three magnitudes are fitted
within their physical ranges by ``scipy.optimize.least_squares`` (bounded
trust region, common random numbers: the same seeds at every evaluation):

* the kinetic friction of a ball transfer, 1-10 mN (SPEC 8: 2-10 mN);
* the elastomer's hysteresis half-band, 0.25-2 1/m;
* the half-width of the marker placement offsets, 0-2 mm.

The data are the position means of targets A and B only (2 of Table IV's 16
numbers), with a weak prior pulling each magnitude toward the middle of its
range (the three are not separately identifiable from two numbers). Held
out: the position means of C and D, all rotations and every s.d. The result,
with the held-out comparison, is written as JSON; :data:`softarm_gym.realism.FITTED`
holds the values in force.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np

from .benchmark import PAPER_TABLE_IV, target_pose
from .realism import RealismRanges

__all__ = ["FIT_PARAMETERS", "table_iv", "fit", "main"]

FIT_PARAMETERS = {  # name: (low, high, prior centre, unit scale for the prior)
    "transfer_friction": (1e-3, 10e-3, 4e-3, 3e-3),
    "hysteresis": (0.25, 2.0, 1.0, 0.75),
    "marker_offset": (0.0, 2e-3, 1e-3, 1e-3),
}
FIT_TARGETS = ("A", "B")
PRIOR_WEIGHT = 0.1
SETTLED_STEPS = (180, 200)


def ranges_with(values: dict[str, float], base: RealismRanges | None = None) -> RealismRanges:
    """The realism ranges with the fitted magnitudes as their nominal values."""
    base = base or RealismRanges()
    nominal = replace(base.nominal, transfer_friction=values["transfer_friction"], hysteresis=values["hysteresis"])
    return replace(base, nominal=nominal, marker_offset=values["marker_offset"])


def table_iv(ranges: RealismRanges | None, targets=("A", "B", "C", "D"), trials: int = 10, realism: str = "rig",
             segment_control: str = "paper", seed: int = 0) -> dict[str, dict[str, float]]:
    """The controller's Table IV on the given model: per target, mean and s.d. over ``trials`` of the
    true position (cm) and rotation (deg) error over steps 180-200 from rest."""
    from .baseline import ClassicalPolicy

    first, last = SETTLED_STEPS
    out = {}
    for name in targets:
        env = gym.make("SoftArm-Reach-v0", target=target_pose(name), realism=realism, segment_control=segment_control,
                       realism_ranges=ranges, max_episode_steps=last)
        policy = ClassicalPolicy(env)
        pos, rot = [], []
        for i in range(trials):
            obs, _ = env.reset(seed=seed + i)
            e, r = [], []
            for step in range(last):
                action, _ = policy.predict(obs, episode_start=np.array([step == 0]))
                obs, _, terminated, _, info = env.step(action)
                e.append(info["true_pos_error_m"])
                r.append(info["true_rot_error_rad"])
                if terminated:
                    raise RuntimeError(f"trial {i} on target {name} faulted: {info.get('fault')}")
            pos.append(100 * float(np.mean(e[first:])))
            rot.append(float(np.rad2deg(np.mean(r[first:]))))
        env.close()
        out[name] = {"pos_cm": float(np.mean(pos)), "pos_sd_cm": float(np.std(pos, ddof=1)),
                     "rot_deg": float(np.mean(rot)), "rot_sd_deg": float(np.std(rot, ddof=1))}
    return out


def fit(trials: int = 10, max_evaluations: int = 12, verbose: bool = True) -> dict:
    """Run the fit; returns the fitted values, the optimizer's record and the held-out table."""
    from scipy.optimize import least_squares

    names = list(FIT_PARAMETERS)
    low = np.array([FIT_PARAMETERS[n][0] for n in names])
    high = np.array([FIT_PARAMETERS[n][1] for n in names])
    centre = np.array([FIT_PARAMETERS[n][2] for n in names])
    unit = np.array([FIT_PARAMETERS[n][3] for n in names])
    history = []

    def residuals(z: np.ndarray) -> np.ndarray:
        values = dict(zip(names, (z * unit).tolist(), strict=True))
        table = table_iv(ranges_with(values), FIT_TARGETS, trials)
        data = [(table[t]["pos_cm"] - PAPER_TABLE_IV[t]["pos_cm"][0]) / PAPER_TABLE_IV[t]["pos_cm"][0]
                for t in FIT_TARGETS]
        prior = PRIOR_WEIGHT * (z - centre / unit)
        history.append({"values": values, "table": table})
        if verbose:
            print("  " + "  ".join(f"{n}={v:.4g}" for n, v in values.items()) + "  -> " +
                  "  ".join(f"{t}: {table[t]['pos_cm']:.3f} cm" for t in FIT_TARGETS), flush=True)
        return np.array([*data, *prior])

    start = time.perf_counter()
    # Scaled variables of order 1; a large difference step because stick-slip makes the
    # error a rough function of the magnitudes at small scales.
    result = least_squares(residuals, centre / unit, bounds=(low / unit, high / unit), diff_step=0.1,
                           max_nfev=max_evaluations, x_scale=1.0)
    values = dict(zip(names, (result.x * unit).tolist(), strict=True))
    return {"fitted": values, "fit_targets": list(FIT_TARGETS), "trials": trials, "cost": float(result.cost),
            "evaluations": int(result.nfev), "status": result.message, "parameters": FIT_PARAMETERS,
            "prior_weight": PRIOR_WEIGHT, "history": history, "wall_time_s": time.perf_counter() - start}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m softarm_gym.fit_rig", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="docs/realism_fit.json")
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--max-evaluations", type=int, default=12)
    args = p.parse_args(argv)
    out = Path(args.out)
    if out.parent and not out.parent.is_dir():
        raise SystemExit(f"output folder {out.parent} does not exist")
    print(f"fitting {list(FIT_PARAMETERS)} to Table IV position means of {list(FIT_TARGETS)}")
    result = fit(args.trials, args.max_evaluations)
    print("fitted: " + ", ".join(f"{k} = {v:.4g}" for k, v in result["fitted"].items()))
    result["table_iv"] = table_iv(ranges_with(result["fitted"]), trials=args.trials)
    result["paper"] = PAPER_TABLE_IV
    for name, row in result["table_iv"].items():
        paper = PAPER_TABLE_IV[name]
        held = "fit" if name in FIT_TARGETS else "held out"
        print(f"  {name} ({held}): {row['pos_cm']:.3f} +- {row['pos_sd_cm']:.3f} cm, {row['rot_deg']:.2f} +- "
              f"{row['rot_sd_deg']:.2f} deg   paper {paper['pos_cm'][0]} +- {paper['pos_cm'][1]} cm, "
              f"{paper['rot_deg'][0]} +- {paper['rot_deg'][1]} deg")
    out.write_text(json.dumps(result, indent=1, default=lambda x: x if not isinstance(x, float) or
                              math.isfinite(x) else str(x)))
    print(f"wrote {out} ({result['wall_time_s']:.0f} s)")


if __name__ == "__main__":
    main()
