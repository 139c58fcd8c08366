"""Aggregation with rliable: score matrices (runs x cases), interquartile means, stratified-bootstrap
95 % confidence intervals and performance profiles.

A row is one (algorithm, tier, model); its runs are its seeds and its "tasks" (rliable's word)
are the evaluation cases of a split. Every interval resamples runs within cases *and* the cases
themselves (rliable's ``task_bootstrap=True``), so that a row with one run (the classical
controller and random, which do not learn) gets an interval too, and every row's interval
means the same thing: how much the figure would move with other seeds and other cases.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from softarm_gym._extras import require
from softarm_gym.leaderboard.protocol import BASELINES
from softarm_gym.leaderboard.scoring import tier_success
from softarm_gym.tasks.tiers import TIERS

__all__ = ["Row", "rows_from_cells", "interval", "iqm", "summarize", "profiles"]

SPLITS = ("targets", "shifted")
REPS = 2000
"""Bootstrap replications of the tables' intervals (rliable's default is 50,000: minutes for a leaderboard)."""
PROFILE_REPS = 500
"""Replications of the performance profiles' bands (drawn, not tabulated)."""


@dataclass
class Row:
    """The runs of one (algo, tier, realism)."""

    algo: str
    tier: str
    realism: str
    cells: list[dict[str, Any]]

    @property
    def seeds(self) -> list[int]:
        return [c["cell"]["seed"] for c in self.cells]

    def matrix(self, split: str, key: str = "pos_error_cm") -> np.ndarray:
        """``(runs, cases)`` of ``key`` (cm or deg), or of the tier's success (``key="success"``)."""
        if key == "success":
            return np.array([tier_success(c["scores"][split], TIERS[self.tier]) for c in self.cells])
        return np.array([c["scores"][split][key] for c in self.cells], dtype=float)


def rows_from_cells(cells: list[dict[str, Any]], tiers: list[str]) -> list[Row]:
    """Group cells into rows; a baseline cell (tier-independent) becomes a row in every tier."""
    rows: dict[tuple[str, str, str], Row] = {}
    for c in sorted(cells, key=lambda c: (c["cell"]["algo"], c["cell"]["seed"])):
        algo, realism = c["cell"]["algo"], c["cell"]["realism"]
        for t in tiers if algo in BASELINES else [c["cell"]["tier"]]:
            rows.setdefault((algo, t, realism), Row(algo, t, realism, [])).cells.append(c)
    return list(rows.values())


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """rliable's stratified bootstrap draws from numpy's global generator (its ``random_state`` reaches only
    arch, which does not use it for these draws): seed it for one estimate, then put the caller's state back."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():  # arch 7 warns that rliable still hands it a random_state
            warnings.simplefilter("ignore", FutureWarning)
            yield
    finally:
        np.random.set_state(state)


def interval(matrix: np.ndarray, statistic: str, seed: int = 0) -> tuple[float, float, float]:
    """``(point, low, high)``: the statistic (``"mean"`` or ``"iqm"``) of a ``(runs, cases)`` matrix and its
    stratified-bootstrap 95 % interval (over runs within cases and over cases)."""
    return intervals(matrix[..., None], [(statistic, 0)], seed)[0]


def iqm(scores: np.ndarray) -> float:
    """rliable's ``aggregate_iqm`` (scipy's 25 % ``trim_mean`` of every entry), bit for bit (test), without scipy's
    per-call argument checks: a bootstrap calls it thousands of times, and those checks were most of a
    leaderboard's aggregation time. A matrix with a NaN goes to rliable's own (scipy propagates it)."""
    flat = np.ravel(scores)
    if flat.size == 0 or np.isnan(flat).any():
        from rliable import metrics

        return float(metrics.aggregate_iqm(scores))
    low = int(0.25 * flat.size)
    return float(np.mean(np.partition(flat, (low, flat.size - low - 1))[low : flat.size - low]))


def intervals(stack: np.ndarray, statistics: list[tuple[str, int]], seed: int = 0) -> list[tuple[float, float, float]]:
    """Several statistics of one ``(runs, cases, metrics)`` stack from one bootstrap (the same resampled
    runs and cases for all): ``statistics`` lists ``(statistic, metric index)``."""
    require("rliable", "bench")
    from rliable import library as rly
    from rliable import metrics

    funcs = {"mean": metrics.aggregate_mean, "iqm": iqm}

    def compute(x: np.ndarray) -> np.ndarray:
        return np.array([funcs[name](x[..., k]) for name, k in statistics])

    with _seeded(seed):
        point, ci = rly.get_interval_estimates({"x": stack}, compute, task_bootstrap=True, reps=REPS)
    return [(float(point["x"][i]), float(ci["x"][0][i]), float(ci["x"][1][i])) for i in range(len(statistics))]


def summarize(row: Row) -> dict[str, Any]:
    """Every figure of one row with its interval."""
    out: dict[str, Any] = {"algo": row.algo, "tier": row.tier, "realism": row.realism, "seeds": row.seeds}
    for split in SPLITS:
        pos = row.matrix(split)
        stack = np.stack([row.matrix(split, "success"), pos, row.matrix(split, "rot_error_deg")], axis=-1)
        success, iqm, mean, rot = intervals(stack, [("mean", 0), ("iqm", 1), ("mean", 1), ("mean", 2)])
        out[split] = {
            "cases": int(pos.shape[1]),
            "success": success,
            "iqm_pos_error_cm": iqm,
            "mean_pos_error_cm": mean,
            "mean_rot_error_deg": rot,
        }
    train = [c["train_wall_s"] for c in row.cells]
    out["budget"] = row.cells[0]["cell"]["budget"]
    out["train_wall_s"] = {"mean": float(np.mean(train)), "max": float(np.max(train))}
    out["score_wall_s"] = float(np.mean([c["score_wall_s"] for c in row.cells]))
    return out


def profiles(rows: list[Row], split: str, taus_cm: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per row label, the fraction of episodes (runs x cases) with position error <= tau and its 95 % band."""
    require("rliable", "bench")
    from rliable import library as rly

    scores = {f"{r.algo}": -r.matrix(split) for r in rows}  # error <= tau  <=>  -error >= -tau
    with _seeded(0):
        points, cis = rly.create_performance_profile(scores, -taus_cm + 1e-12, task_bootstrap=True, reps=PROFILE_REPS)
    return {k: (points[k], cis[k]) for k in scores}
