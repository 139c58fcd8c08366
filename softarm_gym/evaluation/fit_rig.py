"""Fit the rig preset's uncertain magnitudes to the paper's Table IV, and hold the rest of the table out.

    python -m softarm_gym.evaluation.fit_rig [--out docs/realism_fit.json] [--trials 10]

The paper's controller, run the paper's way (``segment_control="paper"``: Alg. 1
from the markers and a pure PI, no feedforward), on the rig-grade model
(``realism="rig"``: a new rig instance every trial), reaches targets A-D from
rest; the error is the mean true tip error over steps 180-200 (the 10th
second: Table IV's "after a settling period"). Four magnitudes are fitted
within their physical ranges by bounded Nelder-Mead (``scipy.optimize.minimize``)
on the sum of squared residuals, with common random numbers (the same seeds
at every evaluation). Stick-slip makes the error a rough function of the
magnitudes (1 % more friction can move a target's mean by 0.1 cm), which
defeats the finite-difference Jacobian of a least-squares solver (tried:
``least_squares`` rejected every step and stayed at its start); a simplex of
30 % steps averages over that roughness.

* the kinetic friction of a ball transfer, 1-10 mN (SPEC 8: 2-10 mN);
* the elastomer's hysteresis half-band, 0.25-2 1/m;
* the half-width of the marker placement offsets along the arm, 0-2 mm;
* the half-width of the mocap frame's registration residual, 0-1 deg.

The data are the position and rotation means of targets A and B (4 of Table
IV's 16 numbers), as relative residuals, with a weak prior (weight 0.1 in
units of each range) pulling each magnitude toward the middle of its range.
Held out: everything of C and D and every s.d. The result, with the held-out comparison, is written as JSON;
:data:`softarm_gym.realism.FITTED` holds the values in force.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from softarm_gym._cli import command_parser
from softarm_gym.evaluation.suite import PAPER_TABLE_IV, classical_spec, steady_point_to_point
from softarm_gym.realism import RealismRanges

__all__ = ["FIT_PARAMETERS", "FIT_DATA", "ranges_with", "table_iv", "fit", "main"]

FIT_PARAMETERS = {  # name: (low, high, prior centre); the prior's unit is the half-range
    "transfer_friction": (1e-3, 10e-3, 4e-3),
    "hysteresis": (0.25, 2.0, 1.0),
    "marker_offset": (0.0, 2e-3, 1e-3),
    "mocap_angle": (0.0, math.radians(1.0), math.radians(0.5)),
}
FIT_DATA = (("A", "pos_cm"), ("A", "rot_deg"), ("B", "pos_cm"), ("B", "rot_deg"))
"""The Table IV numbers fitted (4 of 16); everything else is held out."""
PRIOR_WEIGHT = 0.1


def ranges_with(values: dict[str, float], base: RealismRanges | None = None) -> RealismRanges:
    """The realism ranges with the fitted magnitudes as their nominal values and half-widths."""
    base = base or RealismRanges()
    nominal = replace(base.nominal, transfer_friction=values["transfer_friction"], hysteresis=values["hysteresis"])
    return replace(base, nominal=nominal, marker_offset=values["marker_offset"], mocap_angle=values["mocap_angle"])


def table_iv(ranges: RealismRanges | None, targets=("A", "B", "C", "D"), trials: int = 10) -> dict[str, dict]:
    """The paper's controller, the paper's way, on the rig-grade model with these ranges: steady-state Table IV."""
    return steady_point_to_point(
        classical_spec(segment_control="paper"), trials, tuple(targets), realism="rig", realism_ranges=ranges
    )


def fit(trials: int = 10, max_evaluations: int = 40, verbose: bool = True) -> dict:
    """Run the fit; returns the fitted values, the optimizer's record and the held-out table."""
    from scipy.optimize import minimize

    names = list(FIT_PARAMETERS)
    low = np.array([FIT_PARAMETERS[n][0] for n in names])
    high = np.array([FIT_PARAMETERS[n][1] for n in names])
    centre = np.array([FIT_PARAMETERS[n][2] for n in names])
    unit = (high - low) / 2
    targets = sorted({t for t, _ in FIT_DATA})
    paper = {(t, key): PAPER_TABLE_IV[t][key][0] for t, key in FIT_DATA}
    history = []

    def residuals(z: np.ndarray) -> np.ndarray:  # z: the magnitudes in units of their half-range
        values = dict(zip(names, (low + z * unit).tolist(), strict=True))
        table = table_iv(ranges_with(values), targets, trials)
        data = [(table[t][key] - paper[t, key]) / paper[t, key] for t, key in FIT_DATA]
        history.append({"values": values, "table": table})
        if verbose:
            print(
                "  "
                + "  ".join(f"{n}={v:.4g}" for n, v in values.items())
                + "  -> "
                + "  ".join(f"{t} {key} {table[t][key]:.3f}" for t, key in FIT_DATA),
                flush=True,
            )
        return np.array([*data, *(PRIOR_WEIGHT * (z - (centre - low) / unit))])

    start = time.perf_counter()
    z0 = (centre - low) / unit
    simplex = np.vstack([z0, z0 + 0.3 * np.eye(len(names))])
    result = minimize(
        lambda z: float(np.sum(residuals(z) ** 2)),
        z0,
        method="Nelder-Mead",
        bounds=[(0.0, 2.0)] * len(names),
        options={"maxfev": max_evaluations, "initial_simplex": simplex, "xatol": 0.02, "fatol": 1e-3},
    )
    values = dict(zip(names, (low + result.x * unit).tolist(), strict=True))
    return {
        "fitted": values,
        "fit_data": [list(d) for d in FIT_DATA],
        "trials": trials,
        "cost": float(result.fun),
        "evaluations": int(result.nfev),
        "status": result.message,
        "parameters": FIT_PARAMETERS,
        "prior_weight": PRIOR_WEIGHT,
        "history": history,
        "wall_time_s": time.perf_counter() - start,
    }


def main(argv: list[str] | None = None) -> None:
    p = command_parser("softarm-gym fit-rig", __doc__)
    p.add_argument("--out", default="docs/realism_fit.json")
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--max-evaluations", type=int, default=40)
    args = p.parse_args(argv)
    from softarm_gym.evaluation.report import output_folder

    out = Path(args.out)
    output_folder(out.parent)  # fail now, not after the fit
    if out.is_dir():
        raise SystemExit(f"--out {out} is a folder; give a file name")
    print(f"fitting {list(FIT_PARAMETERS)} to Table IV's {[' '.join(d) for d in FIT_DATA]}")
    result = fit(args.trials, args.max_evaluations)
    print("fitted: " + ", ".join(f"{k} = {v:.4g}" for k, v in result["fitted"].items()))
    result["table_iv"] = table_iv(ranges_with(result["fitted"]), trials=args.trials)
    result["paper"] = PAPER_TABLE_IV
    for name, row in result["table_iv"].items():
        paper = PAPER_TABLE_IV[name]
        held = "fit: means" if any(t == name for t, _ in FIT_DATA) else "held out"
        print(
            f"  {name} ({held}): {row['pos_cm']:.3f} +- {row['pos_sd_cm']:.3f} cm, {row['rot_deg']:.2f} +- "
            f"{row['rot_sd_deg']:.2f} deg   paper {paper['pos_cm'][0]} +- {paper['pos_cm'][1]} cm, "
            f"{paper['rot_deg'][0]} +- {paper['rot_deg'][1]} deg"
        )
    out.write_text(
        json.dumps(result, indent=1, default=lambda x: x if not isinstance(x, float) or math.isfinite(x) else str(x))
    )
    print(f"wrote {out} ({result['wall_time_s']:.0f} s)")


if __name__ == "__main__":
    main()
