"""Where the fit starts: the static gains read off the log's holds, before any iteration.

A channel's static gain is the steady bend of its segment per piston stroke. Wherever the log holds
a command still long enough to settle, the bend it shows and the bend the prior's replay of the same
command shows differ by the ratio of the arm's gain to the prior's (in the linear range, the other
parameters held): one replay, no iteration. Levenberg-Marquardt from the prior must find that ratio
through the dynamics, and on an arm 20 % off it can settle in a local minimum where a wrong latency
or damping makes up for part of it. Started at the ratios, it starts where the steady motion fits.

The bends come from the markers by the paper's Alg. 1 (:func:`~softarm_gym.kinematics.curvatures_from_markers`),
on the log and on the replay alike; the registration (marker offsets, the mocap frame) shifts the
reading by a near-constant, which the line through the holds at rest and bent takes up.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from softarm_gym.kinematics import curvatures_from_markers

if TYPE_CHECKING:
    from softarm_gym.envs.runlog import Episode
    from softarm_gym.sysid.fit import Parameter

__all__ = ["hold_frames", "gain_ratios", "gain_start"]


def hold_frames(targets: np.ndarray, period: float, settle: float) -> np.ndarray:
    """The marker frames (index into ``markers``, one after each command) where every piston target
    has been still for at least ``settle`` seconds."""
    still = np.concatenate([[False], np.all(np.diff(targets, axis=0) == 0.0, axis=1)])
    run = np.zeros(len(targets), dtype=int)
    for t in range(1, len(targets)):
        run[t] = run[t - 1] + 1 if still[t] else 0
    return np.flatnonzero(run * period >= settle - 1e-9) + 1


def gain_ratios(
    episodes: Sequence[Episode],
    replayed: Sequence[np.ndarray],
    period: float,
    base_angle: float,
    settle: float = 1.0,
    min_frames: int = 10,
) -> dict[tuple[int, str], float]:
    """Per ``(segment, side)`` whose channel alone holds its segment bent somewhere in the log: the
    slope of the logged bend over the replayed one across those holds and the holds at rest (a line
    with an offset: the registration bends the reading by a constant)."""
    pairs: dict[tuple[int, str], list[np.ndarray]] = {}
    for episode, markers in zip(episodes, replayed, strict=True):
        frames = hold_frames(episode.piston_targets, period, settle)
        logged = curvatures_from_markers(_filled(episode.markers)[frames], base_angle)[0]
        simulated = curvatures_from_markers(markers[frames], base_angle)[0]
        targets = episode.piston_targets[frames - 1]
        for i in range(logged.shape[1]):
            for side, other in (("agonist", 2 * i + 1), ("antagonist", 2 * i)):  # the other side at rest
                ok = (targets[:, other] == 0) & np.isfinite(logged[:, i])
                pairs.setdefault((i, side), []).append(np.stack([simulated[ok, i], logged[ok, i]]))
    out = {}
    for key, parts in pairs.items():
        x, y = np.concatenate(parts, axis=1)
        if len(x) >= min_frames and np.ptp(x) > 0:
            out[key] = float(np.polyfit(x, y, 1)[0])
    return out


def _filled(markers: np.ndarray) -> np.ndarray:
    """A lost marker (NaN) keeps its last seen position (the bends of its frame are then stale, not NaN)."""
    out = markers.copy()
    for t in range(1, len(out)):
        lost = ~np.isfinite(out[t])
        out[t][lost] = out[t - 1][lost]
    return out


def gain_start(
    chosen: Sequence[Parameter], ratios: dict[tuple[int, str], float], lows: np.ndarray, highs: np.ndarray
) -> np.ndarray:
    """The starting ``z``: each static gain with a ratio scaled by it (within the box), the rest at the prior."""
    z = np.zeros(len(chosen))
    for k, p in enumerate(chosen):
        if not p.name.startswith("static_gain_"):
            continue
        side, index = p.name.split("_")[2], int(p.name.rsplit("_", 1)[1])
        if (index, side) in ratios:
            z[k] = np.clip(p.prior * (ratios[(index, side)] - 1.0) / p.scale, lows[k], highs[k])
    return z
