"""Matplotlib figures in the style of the paper's Fig. 10-14, from :class:`~softarm_gym.evaluation.suite.BenchmarkResult`s.

Every function takes one or more results (one per policy, drawn side by side)
and writes a PNG; nothing here runs a simulation.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from softarm_gym.evaluation.suite import BenchmarkResult  # noqa: E402
from softarm_gym.tasks import l_path  # noqa: E402

__all__ = ["plot_point_to_point", "plot_l_path", "plot_curvature_tracking", "plot_error_over_time", "plot_all"]


def _arrow(ax, pose, color, length=0.015):
    ax.annotate("", xy=(pose[0] + length * np.cos(pose[2]), pose[1] + length * np.sin(pose[2])),
                xytext=(pose[0], pose[1]), arrowprops=dict(arrowstyle="->", color=color, lw=1.5))


def _style_xy(ax, title: str) -> None:
    ax.set_title(title)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)


def plot_point_to_point(results: list[BenchmarkResult], path: Path) -> Path:
    """Fig. 12: final arm shapes of every trial with the four target poses."""
    fig, axes = plt.subplots(1, len(results), figsize=(4.5 * len(results), 4.5), squeeze=False)
    for ax, res in zip(axes[0], results):
        for name, t in res.parts["p2p"]["targets"].items():
            for shape in t["final_markers"]:
                m = np.asarray(shape)
                ax.plot(m[:, 0], m[:, 1], "-", color="0.2", lw=0.8)
                ax.plot(m[:, 0], m[:, 1], "o", color="tab:red", ms=2.5)
            pose = t["pose"]
            ax.plot(pose[0], pose[1], "s", color="m", ms=7, mfc="none")
            _arrow(ax, pose, "m")
            ax.text(pose[0] + 0.006, pose[1] + 0.006, name, color="m")
        _style_xy(ax, f"{res.policy}: point to point")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_l_path(results: list[BenchmarkResult], path: Path) -> Path:
    """Fig. 13: the L path and the measured end-effector trajectories."""
    ref = l_path()
    t = np.linspace(0, ref.duration, 300)
    poses = np.array([ref(s) for s in t])
    fig, axes = plt.subplots(1, len(results), figsize=(4.5 * len(results), 4.5), squeeze=False)
    for ax, res in zip(axes[0], results):
        ax.plot(poses[:, 0], poses[:, 1], "--", color="m", lw=2, label="requested")
        for pose in ref.poses[[1, 2, 3]]:
            _arrow(ax, pose, "m")
        for i, tip in enumerate(res.parts["lpath"]["tip_trajectories"]):
            tip = np.asarray(tip)
            ax.plot(tip[:, 0], tip[:, 1], color="tab:blue", lw=0.8, alpha=0.7, label="end effector" if i == 0 else None)
        for label, pose in zip("ACB", ref.poses[[1, 2, 3]]):
            ax.text(pose[0] + 0.003, pose[1] + 0.003, label)
        _style_xy(ax, f"{res.policy}: L path")
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_error_over_time(results: list[BenchmarkResult], path: Path) -> Path:
    """Fig. 14: L-path position and rotation error over time (mean over trials)."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_curvature_tracking(results: list[BenchmarkResult], path: Path) -> Path:
    """Fig. 10-11: requested and actual curvature of the tracked segment, and the error."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 5.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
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

