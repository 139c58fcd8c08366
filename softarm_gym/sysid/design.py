"""Which excitation program: D-optimal over a family of shapes, on the fit's Jacobian at the prior.

    python -m softarm_gym.sysid.design --out docs/sysid_design.json     # about 3 minutes on 2 cores
    python -m softarm_gym.sysid.design --claims 1 2 3 4 5 6 7 8 9 10 --out docs/sysid_claim_design.json

Each candidate program of :data:`FAMILY` is run on the prior arm (the simulator, no noise) and the
fit's finite-difference Jacobian is taken there, every parameter in units of its prior scale. The
criterion is D-optimality: the log-determinant of the information ``J^T J`` (in units of the
measurement noise) over the parameters with an effect, so a program that leaves any of them
unseen scores low. The candidate with the highest criterion is :class:`ExcitationSettings`'
default; ``tests/test_sysid.py`` checks that the default is still the family's best.

With ``--claims``, the fit's design test instead (:attr:`~softarm_gym.sysid.fit.FitSettings.design_within`):
the default program at each given program seed, every parameter's noise-only 95 % interval at the
prior, the set that may be claimed, and whether it is the same for every seed.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym._cli import command_parser
from softarm_gym.realism import RealismRanges, RigInstance
from softarm_gym.sysid.excite import ExcitationSettings

__all__ = ["FAMILY", "information", "d_criterion", "evaluate", "claim_design", "main"]

FAMILY: dict[str, ExcitationSettings] = {
    "in turn, 2 levels": ExcitationSettings(parallel=False, levels=2, chirp_share=0.45, single_share=0.7),
    "in turn, 3 levels": ExcitationSettings(parallel=False, levels=3, chirp_share=0.35, single_share=0.7),
    "parallel, 2 levels": ExcitationSettings(levels=2, chirp_share=0.35, single_share=0.7),
    "parallel, 3 levels": ExcitationSettings(levels=3, chirp_share=0.35, single_share=0.7),
    "parallel, 4 levels": ExcitationSettings(levels=4, chirp_share=0.25, single_share=0.7),
    "parallel, 3 levels, no chirp": ExcitationSettings(levels=3, chirp_share=0.0, single_share=0.7),
    "parallel, 3 levels, long together": ExcitationSettings(levels=3, chirp_share=0.2, single_share=0.5),
}
"""The candidates: one cylinder at a time or every segment at once, how many hold levels, how much
of each channel's window is a chirp, how much of the program drives every cylinder together."""


def information(settings: ExcitationSettings, prior: RigInstance | None = None, program_seed: int = 0) -> np.ndarray:
    """The fit's Jacobian at ``prior`` on the program ``settings``: residuals in noise units, per prior scale."""
    import gymnasium as gym

    from softarm_gym.envs.runlog import read_log
    from softarm_gym.params import SystemParams
    from softarm_gym.sysid.excite import run_excitation
    from softarm_gym.sysid.fit import FitSettings, Replay, instance_from, parameters

    arm = prior or replace(RealismRanges().nominal, latency=1)
    with tempfile.TemporaryDirectory() as folder:
        env = gym.make("SoftArm-Reach-Rig-v0", rig_instance=arm, control_mode="piston")
        try:
            log = read_log(run_excitation(env, Path(folder) / "design.mcap", settings, program_seed=program_seed))
        finally:
            env.close()
    chosen = parameters(arm)
    step = FitSettings().fd_step
    replay = Replay([log], SystemParams(), len(chosen) + 1)
    values = np.array([p.prior for p in chosen])
    scales = np.array([p.scale for p in chosen])
    points = np.concatenate([np.zeros((len(chosen), 1)), step * np.eye(len(chosen))], axis=1)
    r = replay.residuals([instance_from(values + scales * z, chosen, arm) for z in points.T])
    return (r[:, 1:] - r[:, :1]) / step


def d_criterion(jacobian: np.ndarray) -> float:
    """log det of ``J^T J`` over the columns with an effect (per parameter, so candidates with the
    same parameters compare; natural log)."""
    seen = np.linalg.norm(jacobian, axis=0) > 0
    sign, logdet = np.linalg.slogdet(jacobian[:, seen].T @ jacobian[:, seen])
    return float(logdet / seen.sum()) if sign > 0 else -np.inf


def evaluate(family: dict[str, ExcitationSettings] | None = None, log: Any = print) -> dict[str, Any]:
    """The criterion and the per-parameter standard errors of every candidate; the best one named."""
    from softarm_gym.sysid.fit import _standard_errors, parameters

    names = [p.name for p in parameters(RealismRanges().nominal)]
    rows: dict[str, dict[str, Any]] = {}
    for label, settings in (family or FAMILY).items():
        j = information(settings)
        se, _ = _standard_errors(j)
        rows[label] = {
            "settings": asdict(settings),
            "d_criterion": d_criterion(j),
            "standard_error_of_scale": dict(zip(names, [float(e) for e in se], strict=True)),
        }
        log(f"{label}: D = {rows[label]['d_criterion']:.3f}")
    best = max(rows, key=lambda k: float(rows[k]["d_criterion"]))
    return {"best": best, "candidates": rows}


def claim_design(seeds: Sequence[int], log: Any = print) -> dict[str, Any]:
    """The design test of the claims on the default program, for each program seed."""
    from softarm_gym.sysid.fit import FitSettings, _standard_errors, never_claimed, parameters

    chosen = parameters(RealismRanges().nominal)
    within = FitSettings().design_within
    rows: dict[str, dict[str, Any]] = {}
    inside: list[float] = []
    outside: list[float] = []
    for seed in seeds:
        se, _ = _standard_errors(information(ExcitationSettings(), program_seed=seed))
        half = {p.name: 1.96 * float(e) * p.scale / abs(p.prior) for p, e in zip(chosen, se, strict=True) if p.prior}
        candidates = [p.name for p in chosen if p.name in half and not never_claimed(p)]
        may = sorted(n for n in candidates if half[n] <= within)
        rows[str(seed)] = {"half_width": half, "may_be_claimed": may}
        inside += [half[n] for n in may]
        outside += [half[n] for n in candidates if n not in may]
        log(f"program seed {seed}: {len(may)} may be claimed")
    may_sets = {tuple(row["may_be_claimed"]) for row in rows.values()}
    return {
        "design_within": within,
        "same_set": len(may_sets) == 1,
        "widest_claimable": max(inside, default=None),
        "narrowest_other": min(outside, default=None),
        "seeds": rows,
    }


def main(argv: list[str] | None = None) -> None:
    p = command_parser("python -m softarm_gym.sysid.design", __doc__)
    p.add_argument("--out", default=None, help="write the figures here (.json)")
    p.add_argument("--claims", nargs="+", type=int, default=None, help="the claims' design test at these program seeds")
    args = p.parse_args(argv)
    if args.claims:
        out = claim_design(args.claims)
        print(
            f"same set for every seed: {out['same_set']}; widest claimable interval {out['widest_claimable']:.2%}, "
            f"narrowest other {out['narrowest_other']:.2%} (the line: {out['design_within']:.0%})"
        )
    else:
        out = evaluate()
        print(f"best: {out['best']}")
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
