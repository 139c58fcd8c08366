"""Matplotlib figures in the style of the paper's Fig. 10-14, from benchmark results
(:class:`~softarm_gym.evaluation.suite.BenchmarkResult`).

Every function takes one or more results (one per policy, drawn side by side)
and writes a PNG; nothing here runs a simulation. The figures are matplotlib
``Figure`` objects drawn straight to their files, so importing this module
chooses no backend and opens no window (the ``viz`` extra brings matplotlib).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from softarm_gym.evaluation.suite import BenchmarkResult
from softarm_gym.tasks import l_path

__all__ = ["plot_point_to_point", "plot_l_path", "plot_curvature_tracking", "plot_error_over_time", "plot_all"]


def _arrow(ax: Any, pose: Any, color: str, length: float = 0.015) -> None:
    ax.annotate(
        "",
        xy=(pose[0] + length * np.cos(pose[2]), pose[1] + length * np.sin(pose[2])),
        xytext=(pose[0], pose[1]),
        arrowprops={"arrowstyle": "->", "color": color, "lw": 1.5},
    )


def _label_offsets(points: dict[str, np.ndarray], distance: float = 11.0) -> dict[str, tuple[float, float]]:
    """Text offsets (points) that keep each label off its marker and off its neighbours':
    outward from the arm's base, or up/down for two targets closer than 3 cm."""
    out = {}
    for name, p in points.items():
        near = [q for other, q in points.items() if other != name and np.hypot(*(p[:2] - q[:2])) < 0.03]
        if near:
            out[name] = (-distance if p[0] < 0 else distance, distance if p[1] >= near[0][1] else -1.6 * distance)
        else:
            phi = np.arctan2(p[1], p[0])
            out[name] = (distance * np.cos(phi), distance * np.sin(phi))
    return out


def _style_xy(ax: Any, title: str) -> None:
    ax.set_title(title)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)


def plot_point_to_point(results: list[BenchmarkResult], path: Path) -> Path:
    """Fig. 12: final arm shapes of every trial with the four target poses."""
    # The reachable half-plane is about twice as wide as it is tall: size the panels to it.
    fig = Figure(figsize=(5.6 * len(results), 3.4), layout="constrained")
    axes = fig.subplots(1, len(results), squeeze=False, sharex=True, sharey=True)  # one scale: shapes compare
    for ax, res in zip(axes[0], results, strict=True):
        targets = res.parts["p2p"]["targets"]
        offsets = _label_offsets({name: np.asarray(t["pose"]) for name, t in targets.items()})
        for name, t in targets.items():
            for shape in t["final_markers"]:
                m = np.asarray(shape)
                ax.plot(m[:, 0], m[:, 1], "-", color="0.2", lw=0.8)
                ax.plot(m[:, 0], m[:, 1], "o", color="tab:red", ms=2.5)
            pose = t["pose"]
            ax.plot(pose[0], pose[1], "s", color="m", ms=7, mfc="none")
            _arrow(ax, pose, "m")
            ax.annotate(
                name,
                pose[:2],
                xytext=offsets[name],
                textcoords="offset points",
                color="m",
                ha="center",
                va="center",
                fontweight="bold",
            )
        _style_xy(ax, f"{res.policy}: point to point")
        ax.margins(0.08)
    fig.savefig(path, dpi=120)
    return path


def plot_l_path(results: list[BenchmarkResult], path: Path) -> Path:
    """Fig. 13: the L path and the measured end-effector trajectories."""
    ref = l_path()
    t = np.linspace(0, ref.duration, 300)
    poses = np.array([ref(s) for s in t])
    corners = ref.poses[[1, 2, 3]]
    # Frame the L itself (the approach from rest, the first 5 s, is drawn faint and runs off it).
    low, high = corners[:, :2].min(axis=0) - 0.015, corners[:, :2].max(axis=0) + 0.015
    fig = Figure(figsize=(4.8 * len(results), 4.4), layout="constrained")
    axes = fig.subplots(1, len(results), squeeze=False)
    for ax, res in zip(axes[0], results, strict=True):
        lp = res.parts["lpath"]
        times = np.asarray(lp["time_s"])
        ax.plot(poses[:, 0], poses[:, 1], "--", color="m", lw=2, label="requested")
        for pose in corners:
            _arrow(ax, pose, "m", length=0.008)
        for i, tip in enumerate(lp["tip_trajectories"]):
            tip = np.asarray(tip)
            on_path = times[: len(tip)] >= ref.times[1]
            ax.plot(tip[~on_path, 0], tip[~on_path, 1], color="tab:blue", lw=0.6, alpha=0.25)
            ax.plot(
                tip[on_path, 0],
                tip[on_path, 1],
                color="tab:blue",
                lw=0.9,
                alpha=0.8,
                label="end effector" if i == 0 else None,
            )
        for label, pose, offset in zip("ACB", corners, ((9, -9), (9, 9), (10, 0)), strict=True):
            ax.annotate(
                label, pose[:2], xytext=offset, textcoords="offset points", ha="center", va="center", fontweight="bold"
            )
        _style_xy(ax, f"{res.policy}: L path")
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])
        ax.legend(loc="lower right", fontsize=8)
    fig.savefig(path, dpi=120)
    return path


def plot_error_over_time(results: list[BenchmarkResult], path: Path) -> Path:
    """Fig. 14: L-path position and rotation error over time (mean over trials)."""
    fig = Figure(figsize=(7, 5), layout="constrained")
    a1, a2 = fig.subplots(2, 1, sharex=True)
    for res in results:
        lp = res.parts["lpath"]
        a1.plot(lp["time_s"], lp["mean_pos_error_cm"], label=res.policy)
        a2.plot(lp["time_s"], lp["mean_rot_error_deg"], label=res.policy)
    a1.set_ylabel("position error (cm)")
    a2.set_ylabel("rotation error (deg)")
    a2.set_xlabel("time (s)")
    for a in (a1, a2):
        a.axvline(5.0, color="0.6", ls=":")
        a.grid(alpha=0.3)
        a.set_yscale("log")
    a1.legend(fontsize=8)
    a1.set_title("L path: error over time (mean of trials; A reached at 5 s)")
    fig.savefig(path, dpi=120)
    return path


def plot_curvature_tracking(results: list[BenchmarkResult], path: Path) -> Path:
    """Fig. 10-11: requested and actual curvature of the tracked segment, and the error."""
    fig = Figure(figsize=(10, 5.5), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    for col, name in enumerate(("fig10", "fig11")):
        for res in results:
            c = res.parts["curvature"]["profiles"][name]
            if res is results[0]:
                axes[0, col].plot(c["time_s"], c["reference"], "b:", lw=2, label="requested")
            axes[0, col].plot(c["time_s"], c["true"], lw=1.2, label=res.policy)
            axes[1, col].plot(c["time_s"], c["error"], lw=1.0, label=res.policy)
        seg = results[0].parts["curvature"]["profiles"][name]["segment"]
        axes[0, col].set_title(f"{'Fig. 10' if name == 'fig10' else 'Fig. 11'}: segment {seg}")
        axes[0, col].set_ylabel("curvature (1/m)")
        axes[1, col].set_ylabel("error (1/m)")
        axes[1, col].set_xlabel("time (s)")
        for a in axes[:, col]:
            a.grid(alpha=0.3)
        axes[0, col].legend(fontsize=8)
    fig.align_ylabels(axes[:, 0])
    fig.align_ylabels(axes[:, 1])
    fig.savefig(path, dpi=120)
    return path


def plot_all(results: list[BenchmarkResult], folder: Path | str) -> list[Path]:
    """Every figure whose benchmark part all ``results`` have."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    have = set.intersection(*(set(r.parts) for r in results))
    out = []
    if "p2p" in have:
        out.append(plot_point_to_point(results, folder / "point_to_point.png"))
    if "lpath" in have:
        out.append(plot_l_path(results, folder / "l_path.png"))
        out.append(plot_error_over_time(results, folder / "l_path_error.png"))
    if "curvature" in have:
        out.append(plot_curvature_tracking(results, folder / "curvature_tracking.png"))
    return out
