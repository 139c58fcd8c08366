"""Learning curves and probability of improvement: what more budget would buy, and how often a learned row
beats the strongest classical controller.

* :func:`curve`: a row's IQM position error at each saved point of its runs (``cell.json``'s ``curve``, scored
  on :data:`~softarm_gym.leaderboard.protocol.CURVE_SCORING`'s cases), with the stratified-bootstrap 95 %
  interval at each point: rliable's sample-efficiency curve.
* :func:`level`: a baseline row's IQM on the same cases (its cells' scores hold them: the curve's cases are a
  subset of every cell's), drawn as a level line.
* :func:`improvement`: rliable's probability of improvement of a row over another on the shifted rigs,
  ``P(X < Y)`` for the position error (over the cases both met alike, of every pair of runs), with its 95 %
  interval.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym._extras import require
from softarm_gym.leaderboard.aggregate import Row, _seeded, interval
from softarm_gym.leaderboard.pairing import alike

__all__ = ["curve", "level", "improvement", "probability_of_improvement", "plot_curves"]

IMPROVEMENT_REPS = 500
"""Bootstrap replications of a probability of improvement."""


def curve(row: Row, split: str) -> dict[str, Any] | None:
    """``{"steps", "cases", "iqm_pos_error_cm": [(point, low, high), ...]}`` over the runs' common points;
    None if a run has no curve."""
    curves = [c.get("curve") or [] for c in row.cells]
    if not curves or not all(curves):
        return None
    n = min(len(c) for c in curves)
    points = []
    for i in range(n):
        matrix = np.array([c[i]["scores"][split]["pos_error_cm"] for c in curves], dtype=float)
        points.append(interval(np.nan_to_num(matrix, nan=100.0), "iqm"))
    cases = list(curves[0][0]["scores"][split]["cases"])
    return {"steps": [int(curves[0][i]["steps"]) for i in range(n)], "cases": cases, "iqm_pos_error_cm": points}


def level(row: Row, split: str, cases: list[str]) -> tuple[float, float, float]:
    """A row's IQM position error (and interval) on ``cases`` of ``split``, from its cells' scores."""
    names = row.cells[0]["scores"][split]["cases"]
    keep = [names.index(c) for c in cases if c in names]
    return interval(np.nan_to_num(row.matrix(split)[:, keep], nan=100.0), "iqm")


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """rliable's ``probability_of_improvement`` of two ``(runs, cases)`` score matrices, bit for bit (test), counted
    over pairs of runs instead of through scipy's Mann-Whitney U (whose per-call checks were most of the time
    of a bootstrap of it): per case, P(x > y) + P(x = y) / 2 (0.5 where the columns are equal), then the mean.
    Scores with a NaN go to rliable's own."""
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        from rliable import metrics

        return float(metrics.probability_of_improvement(x, y))
    greater = (x[:, None, :] > y[None, :, :]).sum(axis=(0, 1))
    ties = (x[:, None, :] == y[None, :, :]).sum(axis=(0, 1))
    per_case = (greater + 0.5 * ties) / (x.shape[0] * y.shape[0])
    equal = (x == y).all(axis=0) if x.shape == y.shape else False  # np.array_equal of each case's columns
    return float(np.mean(np.where(equal, 0.5, per_case)))


def improvement(row: Row, base: Row, seed: int = 0) -> tuple[float, float, float]:
    """Probability that ``row`` has a lower position error than ``base`` on a shifted case (rliable's probability
    of improvement, scores being minus the errors), with its 95 % interval; over the cases both met alike
    (:func:`~softarm_gym.leaderboard.pairing.alike`)."""
    require("rliable", "bench")
    from rliable import library as rly

    columns = alike(row, base)
    x, y = (-np.nan_to_num(r.matrix("shifted")[:, columns], nan=100.0) for r in (row, base))

    def statistic(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.array([probability_of_improvement(a, b)])

    with _seeded(seed):
        point, ci = rly.get_interval_estimates({"p": [x, y]}, statistic, reps=IMPROVEMENT_REPS)
    return float(point["p"][0]), float(ci["p"][0][0]), float(ci["p"][1][0])


def plot_curves(rows: list[Row], tiers: list[str], out: Path) -> list[str]:
    """One figure per tier with curves: IQM error against env steps, each learned row with its band, the
    classical rows as levels; ``img/leaderboard_curves_<tier>.png``."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    images = []
    for tier in tiers:
        chosen = [r for r in rows if r.tier == tier and curve(r, "shifted") is not None]
        if not chosen:
            continue
        models = sorted({r.realism for r in chosen})
        fig = Figure(figsize=(10, 3.4 * len(models)), layout="constrained")
        axes = fig.subplots(len(models), 2, squeeze=False)
        for i, realism in enumerate(models):
            for j, split in enumerate(("targets", "shifted")):
                ax = axes[i][j]
                cases: list[str] = []
                for r in (r for r in chosen if r.realism == realism):
                    c = curve(r, split)
                    assert c is not None
                    cases = c["cases"]
                    iqm = np.array(c["iqm_pos_error_cm"])
                    (line,) = ax.plot(c["steps"], iqm[:, 0], marker="o", ms=3, label=f"{r.algo} ({len(r.cells)})")
                    ax.fill_between(c["steps"], iqm[:, 1], iqm[:, 2], alpha=0.2, color=line.get_color())
                for r in rows:
                    if r.tier == tier and r.realism == realism and r.algo in ("classical", "paper") and cases:
                        value = level(r, split, cases)[0]
                        ax.axhline(value, ls="--" if r.algo == "classical" else ":", color="k", lw=1, label=r.algo)
                ax.set_xscale("log")
                ax.set_yscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())  # decades only: the minor labels overlap
                ax.set_title(f"{tier}, trained {realism}: {split}")
                ax.set_xlabel("env steps")
                ax.set_ylabel("IQM position error (cm)")
                ax.grid(alpha=0.3, which="both")
                ax.legend(fontsize=7)
        name = f"img/leaderboard_curves_{tier}.png"
        fig.savefig(out / name, dpi=110)
        images.append(name)
    return images
