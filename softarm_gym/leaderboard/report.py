"""The leaderboard's outputs: ``leaderboard.md`` (tables with intervals, budgets, wall times, commands),
``leaderboard.json`` (every figure and every cell's raw errors) and the performance profiles."""

from __future__ import annotations

import json
import platform
from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym import __version__
from softarm_gym.leaderboard.aggregate import REPS, Row, interval, profiles, rows_from_cells, summarize
from softarm_gym.leaderboard.curves import curve, improvement, plot_curves
from softarm_gym.leaderboard.pairing import alike, too_few
from softarm_gym.leaderboard.protocol import BASELINES
from softarm_gym.leaderboard.tasks import board_task
from softarm_gym.learning import learner, learner_names
from softarm_gym.tasks.tiers import TIERS
from softarm_gym.training.learners.residual_ppo import RESIDUAL_SCALE, RIG_POOL

__all__ = ["write_report", "headline"]

_ORDER = ("classical", "paper", "residual_ppo", "bc", "ppo", "sac")


def _rank(algo: str) -> int:
    """Row order: the package's rows as before, other learners after them, random last."""
    order = [*_ORDER, *(n for n in learner_names() if n not in _ORDER), "random"]
    return order.index(algo) if algo in order else len(order)


def _unit(algo: str) -> str | None:
    return None if algo in BASELINES else learner(algo).budget_unit


def _ci(x: tuple[float, float, float], digits: int = 2, percent: bool = False) -> str:
    scale = 100.0 if percent else 1.0
    point, low, high = (v * scale for v in x)
    unit = " %" if percent else ""
    return f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]{unit}"


def headline(
    summaries: list[dict[str, Any]], tier: str, realism: str, data: list[Row] | None = None
) -> dict[str, Any] | None:
    """The learned row with the lowest mean position error on the shifted rigs against both classical rows (the
    tuned stack and the paper's): the intervals and whether they separate; with the rows' ``data``, also the
    paired differences (learned minus classical on the same cases, each case's mean over seeds) with intervals."""
    rows = [s for s in summaries if s["tier"] == tier and s["realism"] == realism]
    bases = {b: s for b in ("classical", "paper") for s in rows if s["algo"] == b}
    learned = [s for s in rows if s["algo"] not in BASELINES]
    if "classical" not in bases or not learned:
        return None
    best = min(learned, key=lambda s: s["shifted"]["mean_pos_error_cm"][0])
    b = best["shifted"]["mean_pos_error_cm"]
    out: dict[str, Any] = {"tier": tier, "realism": realism, "learned": best["algo"], "seeds": len(best["seeds"])}
    out["learned_cm"] = b
    by_key = {(r.algo, r.tier, r.realism): r for r in data or []}
    for base, summary in bases.items():
        c = summary["shifted"]["mean_pos_error_cm"]
        entry: dict[str, Any] = {
            "cm": c,
            "learned_better_separated": bool(b[2] < c[1]),
            "base_better_separated": bool(c[2] < b[1]),
        }
        if (best["algo"], tier, realism) in by_key and (base, tier, realism) in by_key:
            learned_row, base_row = by_key[(best["algo"], tier, realism)], by_key[(base, tier, realism)]
            columns = alike(learned_row, base_row)
            entry["paired_cases"] = int(columns.size)
            if not too_few(columns):
                learned_m, base_m = (r.matrix("shifted")[:, columns] for r in (learned_row, base_row))
                entry["paired_difference_cm"] = interval(learned_m - base_m.mean(axis=0), "mean")
        out[base] = entry
    return out


def write_report(
    cells: list[dict[str, Any]], tiers: list[str], out: Path, command: str, wall_s: float, task: str = "reach"
) -> None:
    """Write ``out``'s board of one task's kept cell results."""
    board_task(task)
    out.mkdir(parents=True, exist_ok=True)
    rows = rows_from_cells(cells, tiers)
    rows.sort(key=lambda r: (tiers.index(r.tier), r.realism, _rank(r.algo)))
    summaries = [summarize(r) for r in rows]
    _add_improvements(summaries, rows)
    heads = [h for t in tiers for m in ("ideal", "rig") if (h := headline(summaries, t, m, rows)) is not None]
    images = _plots(rows, tiers, out) + plot_curves(rows, tiers, out)
    data = {
        "version": __version__,
        "machine": f"{platform.node()} {platform.machine()}",
        "command": command,
        "task": task,
        "scoring": cells[0]["scoring"] if cells else {},
        "bootstrap_reps": REPS,
        "rows": summaries,
        "headline": heads,
        "cells": cells,
    }
    (out / "leaderboard.json").write_text(json.dumps(data, indent=1))
    (out / "leaderboard.md").write_text(_markdown(summaries, heads, images, data, wall_s))


def _add_improvements(summaries: list[dict[str, Any]], rows: list[Row]) -> None:
    """Each learned row's probability of improvement over both classical rows on the shifted rigs, and its
    learning curve (the shifted cases), into its summary."""
    by_key = {(r.algo, r.tier, r.realism): r for r in rows}
    for s, row in zip(summaries, rows, strict=True):
        if row.algo in BASELINES:
            continue
        bases = {
            b: by_key[(b, row.tier, row.realism)]
            for b in ("classical", "paper")
            if (b, row.tier, row.realism) in by_key
        }
        columns = {b: alike(row, base) for b, base in bases.items()}
        s["p_improvement_shifted"] = {b: improvement(row, base) for b, base in bases.items() if not too_few(columns[b])}
        s["p_improvement_cases"] = {b: int(c.size) for b, c in columns.items()}
        s["curve_shifted"] = curve(row, "shifted")


def _improvement_cell(s: dict[str, Any]) -> str:
    p, cases = s.get("p_improvement_shifted") or {}, s.get("p_improvement_cases") or {}

    def cell(b: str) -> str:
        return _ci(p[b]) if b in p else f"too few paired cases ({cases[b]})"

    return " / ".join(cell(b) for b in ("classical", "paper") if b in p or b in cases) or "-"


def _against(base: str, entry: dict[str, Any]) -> str:
    verdict = (
        "**learned better, intervals apart**"
        if entry["learned_better_separated"]
        else f"{base} better, intervals apart"
        if entry["base_better_separated"]
        else "intervals overlap"
    )
    paired = (
        f", paired {_ci(entry['paired_difference_cm'])} cm"
        if "paired_difference_cm" in entry
        else f", too few paired cases ({entry['paired_cases']}) for a paired difference"
        if "paired_cases" in entry
        else ""
    )
    return f"{base} {_ci(entry['cm'])} cm ({verdict}{paired})"


TABLE_HEADER = (
    "| tier | model | policy | seeds | budget | train wall (s, mean / max) | success, targets "
    "| IQM error, targets (cm) | success, shifted | mean error, shifted (cm) | mean rotation error, shifted (deg) "
    "| P(better than classical / paper), shifted |"
)


def table_row(s: dict[str, Any]) -> str:
    """One row summary as a line of the table under :data:`TABLE_HEADER`."""
    unit = _unit(s["algo"])
    budget = f"{s['budget']:,} {unit}" if unit else "-"
    train = f"{s['train_wall_s']['mean']:.0f} / {s['train_wall_s']['max']:.0f}" if unit else "-"
    t, sh = s["targets"], s["shifted"]
    return (
        f"| {s['tier']} | {s['realism']} | {s['algo']} | {len(s['seeds'])} | {budget} | {train} "
        f"| {_ci(t['success'], 0, True)} | {_ci(t['iqm_pos_error_cm'])} | {_ci(sh['success'], 0, True)} "
        f"| {_ci(sh['mean_pos_error_cm'])} | {_ci(sh['mean_rot_error_deg'], 1)} | {_improvement_cell(s)} |"
    )


def _markdown(summaries: list[dict], heads: list[dict], images: list[str], data: dict, wall_s: float) -> str:
    sc, task = data["scoring"], board_task(data["task"])
    lines = [
        f"# Leaderboard: {task.family} tiers, ideal and rig-grade",
        "",
        f"Written by `{data['command']}` (softarm-gym {data['version']}, {data['machine']}; "
        f"{wall_s:.0f} s for the cells this call ran, the rest kept from earlier calls).",
        "",
        f"Every policy is scored on the same cases: {sc.get('n_targets')} {task.cases} on the model it "
        f"was trained on (`targets`) and {sc.get('per_rig')} random {task.case}s on each of the first "
        f"{sc.get('n_rigs')} shifted rigs of the benchmark suite, rig-grade and never trained on (`shifted`); one "
        f"episode from rest each, {task.error}. Success: that error within the tier's tolerances "
        "(easy 2 cm; medium 1 cm and 5 deg; hard 5 mm and 3 deg). Intervals: 95 % stratified bootstrap (rliable, "
        f"{data['bootstrap_reps']} replications, over seeds within cases and over cases). IQM: interquartile mean.",
        "",
    ]
    for h in heads:
        lines.append(
            f"* {h['tier']}, {h['realism']}: best learned ({h['learned']}, {h['seeds']} seed{'s' * (h['seeds'] != 1)}) "
            f"{_ci(h['learned_cm'])} cm mean error on the shifted rigs; "
            + "; ".join(_against(base, h[base]) for base in ("classical", "paper") if base in h)
            + "."
        )
    lines += ["", TABLE_HEADER, "|" + "---|" * 12]
    lines += [table_row(s) for s in summaries]
    lines += [
        "",
        "Rows: `classical` is the tuned classical stack (the strongest classical controller: docs/control.md) and "
        "`paper` the paper's stack as published (it assumes the default map; the classical row calibrates "
        "itself through the backend on every arm); neither learns: one run, the interval is over cases; "
        "`random` uniform actions; `ppo` and `sac` from "
        f"scratch; `residual_ppo` PPO learning a correction of scale {RESIDUAL_SCALE} to the classical controller "
        f"(rig-grade runs train on a pool of {RIG_POOL} rig instances, `rig_pool`); `bc` behaviour cloning of the "
        "tier's noisy-expert Minari dataset (`softarm-gym datasets`). The classical and random rows are the same "
        "runs in every tier (their errors do not depend on it; success does). Hyperparameters: "
        f"`softarm_gym/training/configs/{task.family}-v1.toml`. Scoring wall time per policy: "
        + ", ".join(
            sorted({f"{s['algo']} {s['score_wall_s']:.0f} s" for s in summaries if s["tier"] == summaries[0]["tier"]})
        )
        + ".",
        "",
    ]
    lines += [
        "P(better): rliable's probability of improvement, the chance that the row's error on a shifted case is "
        "below the classical row's (over every pair of runs), with its 95 % interval. A row that calibrates each "
        "arm (the classical row, the residuals, BC) and one that does not (the paper's stack, from scratch) meet "
        "the first case of each rig with other targets, so P(better) and the paired differences between them are "
        "taken over the rigs' later cases only (`softarm_gym.leaderboard.pairing`). Learning curves: every "
        f"run's policy at {sc.get('curve_points', 10)} evenly spaced points of its budget, scored on "
        f"{min(sc.get('n_targets', 12), 12)} {task.case}s and {min(sc.get('n_rigs', 10), 10)} shifted cases "
        "(subsets of the cells' cases); IQM with 95 % stratified-bootstrap bands, the classical rows as levels.",
        "",
    ]
    lines += [f"![{'learning curves' if 'curves' in img else 'performance profiles'}]({img})" for img in images]
    lines += [
        "",
        "Rerun any budget anywhere: `softarm-gym leaderboard --budget ppo=100000 --seeds 5 ...` "
        "(`--help`); cells already computed are kept. How to read it, and what these budgets cannot show: "
        "`docs/training.md`.",
        "",
    ]
    return "\n".join(lines)


def _plots(rows: list[Row], tiers: list[str], out: Path) -> list[str]:
    from matplotlib.figure import Figure

    taus = np.linspace(0.0, 5.0, 26)
    images = []
    (out / "img").mkdir(exist_ok=True)
    for tier in tiers:
        models = [m for m in ("ideal", "rig") if any(r.tier == tier and r.realism == m for r in rows)]
        if not models:
            continue
        fig = Figure(figsize=(10, 3.2 * len(models)), layout="constrained")
        axes = fig.subplots(len(models), 2, squeeze=False)
        for i, realism in enumerate(models):
            chosen = [r for r in rows if r.tier == tier and r.realism == realism]
            for j, split in enumerate(("targets", "shifted")):
                ax = axes[i][j]
                for label, (point, band) in profiles(chosen, split, taus).items():
                    (line,) = ax.plot(taus, point, label=label)
                    ax.fill_between(taus, band[0], band[1], alpha=0.2, color=line.get_color())
                ax.axvline(100 * TIERS[tier].position, color="grey", ls="--", lw=0.8)
                ax.set_title(f"{tier}, trained {realism}: {split}")
                ax.set_xlabel("position error tolerance tau (cm)")
                ax.set_ylabel("fraction of episodes with error <= tau")
                ax.set_ylim(0, 1)
                ax.grid(alpha=0.3)
                ax.legend(fontsize=7)
        name = f"img/leaderboard_{tier}.png"
        fig.savefig(out / name, dpi=110)
        images.append(name)
    return images
