"""The identification report: what was fitted, how well, and the markers before and after."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from softarm_gym.envs.runlog import RunLog
from softarm_gym.params import SystemParams
from softarm_gym.sysid.fit import FitResult, Replay

__all__ = ["write_report"]


def _tip_plot(path: Path, log: RunLog, prior: np.ndarray, fitted: np.ndarray) -> Path:
    episode = log.episodes[0]
    t = episode.times - episode.times[0]
    fig = Figure(figsize=(9, 5.5), layout="constrained")
    (ax_x, ax_y), (ax_e, ax_xy) = fig.subplots(2, 2)
    for ax, axis, label in ((ax_x, 0, "tip x (m)"), (ax_y, 1, "tip y (m)")):
        ax.plot(t, episode.markers[:, -1, axis], ".", ms=1.5, color="0.4", label="logged")
        ax.plot(t, prior[:, -1, axis], lw=0.9, label="prior model")
        ax.plot(t, fitted[:, -1, axis], lw=0.9, label="fitted model")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    ax_x.legend(fontsize=8)
    for sim, label in ((prior, "prior model"), (fitted, "fitted model")):
        ax_e.plot(t, 1e3 * np.linalg.norm(sim[:, -1] - episode.markers[:, -1], axis=1), lw=0.8, label=label)
    ax_e.set_ylabel("tip error (mm)")
    ax_e.set_xlabel("time (s)")
    ax_e.grid(alpha=0.3)
    ax_e.legend(fontsize=8)
    ax_xy.plot(episode.markers[:, -1, 0], episode.markers[:, -1, 1], ".", ms=1, color="0.4", label="logged")
    ax_xy.plot(fitted[:, -1, 0], fitted[:, -1, 1], lw=0.6, label="fitted model")
    ax_xy.set_aspect("equal")
    ax_xy.set_xlabel("x (m)")
    ax_xy.set_ylabel("y (m)")
    ax_xy.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    return path


def write_report(
    folder: Path, result: FitResult, logs: list[RunLog], params: SystemParams, holdout: dict[str, Any] | None
) -> Path:
    """``folder/report.md`` with ``tip.png``; returns the report's path."""
    folder.mkdir(parents=True, exist_ok=True)
    replay = Replay(logs[:1], params, 2)
    prior_run, fitted_run = replay.simulate([result.prior, result.instance])
    figure = _tip_plot(folder / "tip.png", logs[0], prior_run[0][0], fitted_run[0][0])
    fit_rms = replay.tip_rms(result.instance)
    prior_rms = replay.tip_rms(result.prior)
    lines = [
        "# System identification report",
        "",
        f"Logs: {', '.join(str(log.path) for log in logs)} ({sum(log.duration for log in logs):.0f} s); "
        f"backend {logs[0].meta['backend']}.",
        "",
        f"Fit: {result.iterations} Levenberg-Marquardt iterations (mujoco.sysid.optimize), {result.rollouts} "
        f"replays, {result.wall_time_s:.0f} s ({result.cpu_time_s:.0f} s CPU); cost (sum of squared residuals in "
        f"units of the noise) {result.cost_before:.4g} at the prior, {result.cost_after:.4g} fitted, against a "
        f"noise floor of {result.noise_floor:.4g}. Stopped: {result.termination or 'nothing to fit'}.",
        "",
        *(
            [
                f"Past a physical limit at the optimum: {', '.join(result.at_limits)}. The twin holds them within "
                f"the limits (a segment scaled as a whole, its static gains kept; what is still past one, held at "
                f"it); the twin's cost {result.twin_cost:.4g}. A parameter this moves is not claimed.",
                "",
            ]
            if result.at_limits
            else []
        ),
        f"Mocap latency: {result.latency} frame(s), "
        + (result.not_identifiable["latency"] if result.latency_ambiguous else "identified")
        + f" (cost at the fit for each candidate: "
        f"{', '.join(f'{k}: {v:.4g}' for k, v in result.latency_costs.items())}).",
        "",
        "| tip RMS error | prior model | fitted model |",
        "|---|---|---|",
        f"| fitted logs | {prior_rms * 1e3:.2f} mm | {fit_rms * 1e3:.2f} mm |",
    ]
    if holdout:
        lines.append(
            f"| held-out log ({holdout['log']}) | {holdout['tip_rms_m_prior'] * 1e3:.2f} mm | "
            f"{holdout['tip_rms_m_fitted'] * 1e3:.2f} mm |"
        )
    lines += [
        "",
        "## Identified",
        "",
        "95 % intervals from the block sandwich (robust to the correlated residuals stick-slip leaves); beside "
        "them, mujoco.sysid.calculate_intervals' white-noise figure.",
        "",
        "| parameter | prior | fitted | 95 % interval | white-noise 95 % |",
        "|---|---|---|---|---|",
    ]
    by_name = {p.name: p for p in result.params}
    for name in result.identifiable:
        white = result.white_noise_errors.get(name)
        lines.append(
            f"| {name} | {by_name[name].prior:.5g} | {result.values[name]:.5g} | "
            f"+-{1.96 * result.standard_errors[name]:.2g} | {'' if white is None else f'+-{1.96 * white:.2g}'} |"
        )
    lines += [
        "",
        "## Fitted, not claimed (the twin carries the fitted value)",
        "",
        "| parameter | prior | fitted | why not claimed |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {name} | {by_name[name].prior:.5g} | {result.values[name]:.5g} | {result.not_identifiable[name]} |"
        for name in result.unclaimed
    ]
    lines += ["", "## Held at the prior (the twin carries the prior value)", "", "| parameter | why |", "|---|---|"]
    lines += [f"| {name} | {result.not_identifiable[name]} |" for name in result.held]
    lines += ["", f"![tip: logged, prior and fitted]({figure.name})", ""]
    path = folder / "report.md"
    path.write_text("\n".join(lines))
    return path
