"""The claims across excitation programs and arms, and the coverage of the fit's intervals.

    python -m softarm_gym.sysid.survey --out docs/sysid_survey.json     # about 25 minutes on 2 cores
    python -m softarm_gym.sysid.survey --pairs edge-33:10 --out part.json   # a part of it; then
    python -m softarm_gym.sysid.survey --merge docs/sysid_survey.json part.json --out docs/sysid_survey.json

Every pair of a hidden arm and a program seed (default: arm ``hidden-31`` with program seeds 1-8,
``hidden-32`` with 9 and ``edge-33`` with 10; none of them the benchmark's or the tests'):
a 60 s excitation log, the fit, and against the truth:

* the claimed set, and whether it is the same for every pair;
* each claimed parameter's error, and whether it is within 5 %;
* coverage: the share of claimed parameters whose robust 95 % interval holds the truth (and the
  same for ``mujoco.sysid.calculate_intervals``' white-noise intervals, for comparison);
* the fit's wall and CPU time.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from softarm_gym._cli import command_parser

__all__ = ["PAIRS", "survey", "main"]

PAIRS: tuple[tuple[str, int], ...] = (*(("hidden-31", seed) for seed in range(1, 9)), ("hidden-32", 9), ("edge-33", 10))


def _pair(label: str, program_seed: int) -> dict[str, Any]:
    from softarm_gym.sysid.benchmark import arm, identify

    case = identify(arm(label), program_seed)
    case.pop("result")
    rows = case["parameters"]
    claimed = [name for name, row in rows.items() if row["identifiable"]]
    white = {
        name: abs(row["fitted"] - row["true"]) <= 1.96 * row["white_noise_standard_error"]
        for name, row in rows.items()
        if row["identifiable"] and row["white_noise_standard_error"] is not None
    }
    return {
        "arm": label,
        "program_seed": program_seed,
        "claimed": case["fit"]["claimed"],
        "latency_right": case["fit"]["latency"] == case["fit"]["true_latency"],
        "within_5pct": {name: abs(rows[name]["error_pct"]) <= 5 for name in claimed},
        "errors_pct": {name: rows[name]["error_pct"] for name in claimed},
        "covered": {name: rows[name]["covered"] for name in claimed},
        "covered_white_noise": white,
        "holdout": case["holdout"],
        "fit": case["fit"],
    }


def survey(pairs: tuple[tuple[str, int], ...] = PAIRS, log: Any = print) -> dict[str, Any]:
    out = []
    for label, seed in pairs:
        row = _pair(label, seed)
        log(
            f"{label} program {seed}: {len(row['claimed'])} claimed, "
            f"{sum(row['within_5pct'].values())} within 5 %, {sum(row['covered'].values())} covered; "
            f"fit {row['fit']['wall_time_s']:.0f} s"
        )
        out.append(row)
    return summarize(out)


def summarize(out: list[dict[str, Any]]) -> dict[str, Any]:
    """The survey's figures over its pairs' rows."""
    sets = {tuple(sorted(row["claimed"])) for row in out}
    covered = [c for row in out for c in row["covered"].values()]
    white = [c for row in out for c in row["covered_white_noise"].values()]
    within = [c for row in out for c in row["within_5pct"].values()]
    return {
        "pairs": out,
        "same_claimed_set": len(sets) == 1,
        "claimed_sets": [list(s) for s in sorted(sets)],
        "fewest_claimed": min(len(row["claimed"]) for row in out),
        "coverage": sum(covered) / max(len(covered), 1),
        "coverage_white_noise": sum(white) / max(len(white), 1),
        "within_5pct": sum(within) / max(len(within), 1),
        "fit_wall_s": [row["fit"]["wall_time_s"] for row in out],
        "fit_cpu_s": [row["fit"]["cpu_time_s"] for row in out],
    }


def main(argv: list[str] | None = None) -> None:
    p = command_parser("python -m softarm_gym.sysid.survey", __doc__)
    p.add_argument("--pairs", nargs="+", default=None, help="ARM:SEED pairs, e.g. hidden-40:3 (default: the survey's)")
    p.add_argument(
        "--merge", nargs="+", default=None, help="survey files to join (a later file's pair replaces an earlier's)"
    )
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    pairs = PAIRS
    if args.pairs:
        pairs = tuple((label, int(seed)) for label, _, seed in (text.rpartition(":") for text in args.pairs))
    if args.merge:  # a survey run in parts
        rows = {
            (r["arm"], r["program_seed"]): r for path in args.merge for r in json.loads(Path(path).read_text())["pairs"]
        }
        out = summarize(list(rows.values()))
    else:
        out = survey(pairs)
    print(
        f"same claimed set: {out['same_claimed_set']} (fewest {out['fewest_claimed']}); within 5 %: "
        f"{out['within_5pct']:.0%}; coverage {out['coverage']:.0%} (white-noise intervals "
        f"{out['coverage_white_noise']:.0%})"
    )
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
