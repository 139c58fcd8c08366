"""The figures behind ``docs/reproduction``: Table IV at steady state on the ideal and the rig-grade
model, and what each non-ideality costs the baselines. ``softarm-gym reproduce`` runs them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from softarm_gym import _progress
from softarm_gym.evaluation.suite import PolicySpec, classical_spec, random_spec, steady_point_to_point
from softarm_gym.realism import RealismRanges, RigInstance

__all__ = ["TABLE_IV_COLUMNS", "table_iv_columns", "effect_instances", "nonideality_costs"]

TABLE_IV_COLUMNS: tuple[tuple[str, str, str], ...] = (
    # (label, policy, realism)
    ("paper's controller, ideal", "paper", "ideal"),
    ("paper's controller, rig-grade", "paper", "rig"),
    ("classical controller, ideal", "tuned", "ideal"),
    ("classical controller, rig-grade", "tuned", "rig"),
    ("default stack, ideal", "default", "ideal"),
    ("default stack, rig-grade", "default", "rig"),
    ("random, rig-grade", "random", "rig"),
)


def _spec(policy: str) -> PolicySpec:
    return random_spec() if policy == "random" else classical_spec(segment_control=policy)


def table_iv_columns(trials: int = 10) -> dict[str, dict]:
    """Steady-state Table IV for every column of :data:`TABLE_IV_COLUMNS` (rig-grade: a new rig
    instance every trial, drawn from the trial's seed; the classical stacks calibrate themselves on each)."""
    with _progress.progress(len(TABLE_IV_COLUMNS) * 4 * trials, "Table IV columns"):
        return {
            label: steady_point_to_point(_spec(policy), trials, realism=realism)
            for label, policy, realism in TABLE_IV_COLUMNS
        }


def effect_instances(ranges: RealismRanges | None = None) -> dict[str, RigInstance]:
    """The ideal arm with one non-ideality at a time, at the rig preset's nominal magnitude
    (for the marker and frame effects: one draw at the full half-width, seed 0)."""
    r = ranges or RealismRanges()
    ideal, nom = RigInstance.ideal(), r.nominal
    rng = np.random.default_rng(0)
    n = ideal.n_segments
    offsets = rng.uniform(-1, 1, (n + 1, 2)) * np.array([r.marker_offset, r.marker_offset_normal])
    spread = rng.uniform(*r.channel_gain, (2, n))
    return {
        "ball-transfer friction": replace(
            ideal, transfer_friction=nom.transfer_friction, stiction_ratio=nom.stiction_ratio
        ),
        "hysteresis and creep": replace(
            ideal, hysteresis=nom.hysteresis, creep_fraction=nom.creep_fraction, creep_time=nom.creep_time
        ),
        "channel gains (c_m -20 %, channel spread)": replace(
            ideal,
            agonist_gain=tuple((r.moment_gain[0] + 0.1) * spread[0]),
            antagonist_gain=tuple((r.moment_gain[0] + 0.1) * spread[1]),
        ),
        "marker offsets": replace(ideal, marker_offsets=tuple(map(tuple, offsets.tolist()))),
        "mocap misregistration": replace(ideal, mocap_angle=r.mocap_angle, mocap_offset=(r.mocap_offset,) * 2),
        f"latency, {r.latency[1]} frame{'s' if r.latency[1] > 1 else ''}": replace(ideal, latency=r.latency[1]),
    }


def nonideality_costs(trials: int = 3) -> dict[str, dict[str, float]]:
    """Mean steady-state Table IV error over A-D of both classical controllers on the ideal arm
    and with each effect of :func:`effect_instances` alone."""
    cases = {"none (ideal)": RigInstance.ideal(), **effect_instances()}
    with _progress.progress(len(cases) * 2 * 4 * trials, "non-ideality costs"):
        return _costs(cases, trials)


def _costs(cases: dict[str, RigInstance], trials: int) -> dict[str, dict[str, float]]:
    out = {}
    for name, instance in cases.items():
        row = {}
        for policy in ("paper", "default"):
            table = steady_point_to_point(_spec(policy), trials, realism="rig", rig_instance=instance)
            row[f"{policy}_pos_cm"] = float(np.mean([t["pos_cm"] for t in table.values()]))
            row[f"{policy}_rot_deg"] = float(np.mean([t["rot_deg"] for t in table.values()]))
        out[name] = row
    return out


def mean_row(table: dict[str, dict[str, float]]) -> dict[str, float]:
    """The mean over targets of a steady-state Table IV."""
    return {key: float(np.mean([t[key] for t in table.values()])) for key in ("pos_cm", "rot_deg")} | {
        "worst_target_cm": float(max(t["pos_cm"] for t in table.values())),
        "best_target_cm": float(min(t["pos_cm"] for t in table.values())),
    }
