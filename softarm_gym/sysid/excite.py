"""The excitation program: known piston inputs that make the arm's parameters show in its logs.

Each cylinder alone, in turn: a staircase of holds up to the top level and back down through the
same levels (``levels`` of them), then a chirp about mid-stroke. Then all of them together: each
segment's pair driven antagonistically by its own chirp, with its own frequencies and phase (the
program seed's only part). The holds at several levels separate a channel's gain from its
segment's stiffness (the pressure saturation bends the moment's curve, not the stiffness'); the
same level reached from below and from above shows hysteresis and friction (each reversal is a
stick); the chirps show damping, mass and the pressure lag. Which shape is the default was chosen
by a D-optimal criterion on the fit's Jacobian at the prior (:mod:`softarm_gym.sysid.design`).

Every target stays within ``max_level`` of the stroke and moves no faster than ``max_speed`` (the
rig's rate limit, :class:`~softarm_gym.hardware.RigConfig`), so the rig runs the program as
commanded; on the rig it goes through the same safety path as any run (the env, the rig backend's
limits and faults).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ExcitationSettings", "excitation_gaps", "program", "run_excitation"]


@dataclass(frozen=True)
class ExcitationSettings:
    """The program's shape (defaults: 60 s for the paper's 6-segment arm)."""

    duration: float = 60.0
    """s"""
    single_share: float = 0.5
    """Part of the duration spent on one cylinder at a time (the rest: all together)."""
    max_level: float = 0.8
    """Highest target, fraction of the stroke."""
    max_speed: float = 0.04
    """m/s: the rig's default rate limit."""
    chirp_band: tuple[float, float] = (0.1, 0.5)
    """Hz: low enough that the chirps stay under the rate limit."""
    levels: int = 3
    """Holds on the way up to the top level (and as many on the way down, the last at rest)."""
    chirp_share: float = 0.2
    """Part of each channel's window spent on its chirp (the rest: the staircase)."""
    parallel: bool = True
    """Every segment's staircases at once (each segment's bend is its own in the markers), rather
    than one cylinder at a time: holds as long as the part allows, not a twelfth of it."""

    def __post_init__(self) -> None:
        if not (self.duration > 0 and 0 < self.single_share < 1 and 0 < self.max_level <= 1 and self.max_speed > 0):
            raise ValueError(f"invalid excitation settings: {self}")
        if not (self.levels >= 1 and 0 <= self.chirp_share < 1):
            raise ValueError(f"levels must be >= 1 and chirp_share in [0, 1), got {self.levels}, {self.chirp_share}")
        if not 0 < self.chirp_band[0] < self.chirp_band[1]:
            raise ValueError(f"chirp_band must be increasing positive frequencies, got {self.chirp_band}")


def _phase(t: np.ndarray, f0: float, f1: float) -> np.ndarray:
    """Cycles of a linear chirp from f0 to f1 Hz over ``t``."""
    span = max(float(t[-1] - t[0]), 1e-9)
    tau = t - t[0]
    return f0 * tau + 0.5 * (f1 - f0) / span * tau**2


def _chirp(t: np.ndarray, f0: float, f1: float, phase: float = 0.0) -> np.ndarray:
    return np.sin(2 * np.pi * _phase(t, f0, f1) + phase)


def program(
    n_cylinders: int, stroke: float, period: float, settings: ExcitationSettings | None = None, seed: int = 0
) -> np.ndarray:
    """Piston targets (m), shape ``(steps, n_cylinders)``, one row per control period."""
    s = settings or ExcitationSettings()
    steps = round(s.duration / period)
    t = np.arange(steps) * period
    raw = np.zeros((steps, n_cylinders))
    single_end = round(s.single_share * steps)
    top = s.max_level * stroke
    if s.parallel:  # every segment at once: its first channel's window, then its other's
        window = single_end // 2
        for segment in range(n_cylinders // 2):
            first = 2 * segment + segment % 2  # neighbours bend opposite ways: the arm zig-zags, not curls
            for k, cylinder in enumerate((first, first ^ 1)):
                rows = slice(k * window, (k + 1) * window)
                raw[rows, cylinder] = _staircase_and_chirp(t[rows], top, s)
    else:  # each cylinder alone, in turn
        window = single_end // n_cylinders
        for c in range(n_cylinders):
            rows = slice(c * window, (c + 1) * window)
            raw[rows, c] = _staircase_and_chirp(t[rows], top, s)
    rng = np.random.default_rng(seed)
    together = np.arange(single_end, steps)
    if len(together) > 1:
        tt = t[together]
        for segment in range(n_cylinders // 2):
            f0, f1 = sorted(rng.uniform(*s.chirp_band, 2))
            wave = _chirp(tt, f0, f1, rng.uniform(0, 2 * np.pi))
            envelope = np.clip(np.minimum(tt - tt[0], tt[-1] - tt) / 1.0, 0, 1)  # 1 s fades in and out
            raw[together, 2 * segment] = top * np.clip(-wave, 0, None) * envelope
            raw[together, 2 * segment + 1] = top * np.clip(wave, 0, None) * envelope
    return _slew_limited(raw, s.max_speed * period)


def _staircase_and_chirp(t: np.ndarray, top: float, s: ExcitationSettings) -> np.ndarray:
    """One channel's window: holds at ``top * k / levels`` up to the top and back down to rest,
    then a chirp about mid-stroke (its first and last 5 % at rest, for the slew)."""
    out = np.zeros(len(t))
    n_stairs = round((1.0 - s.chirp_share) * len(t))
    ups = np.arange(1, s.levels + 1) / s.levels
    holds = np.concatenate([ups, ups[::-1][1:], [0.0]])
    out[:n_stairs] = top * holds[np.arange(n_stairs) * len(holds) // max(n_stairs, 1)]
    margin = max(1, round(0.05 * (len(t) - n_stairs)))
    chirp = slice(n_stairs + margin, len(t) - margin)
    if chirp.stop - chirp.start > 1:
        out[chirp] = 0.5 * top * (1 - 0.8 * np.cos(2 * np.pi * _phase(t[chirp], *s.chirp_band)))
    return out


def _slew_limited(raw: np.ndarray, max_step: float) -> np.ndarray:
    out = np.empty_like(raw)
    previous = np.zeros(raw.shape[1])
    for i, row in enumerate(raw):
        previous = np.clip(row, previous - max_step, previous + max_step)
        out[i] = previous
    return out


def excitation_gaps(logs: Sequence[Any], min_share: float = 0.5, min_travel: float = 0.25) -> list[str]:
    """What ``logs`` lack for a fit, one sentence each (empty: nothing obvious): less than
    ``min_share`` of the default program's duration, or a cylinder whose commanded piston travel
    spans less than ``min_travel`` of the stroke (its gain and stiffness cannot show)."""
    out = []
    default = ExcitationSettings().duration
    total = sum(float(log.duration) for log in logs)
    if total < min_share * default:
        out.append(
            f"the logs hold {total:.0f} s; the excitation program takes {default:.0f} s to take every channel "
            "through its staircase of holds and its chirp (`softarm-gym excite --duration 60`)"
        )
    stroke = float(logs[0].meta["stroke"])
    targets = np.concatenate([e.piston_targets for log in logs for e in log.episodes])
    travel = np.ptp(targets, axis=0) / stroke
    still = [int(c) for c in np.flatnonzero(travel < min_travel)]
    if still:
        out.append(
            f"cylinder(s) {still} moved less than {min_travel:.0%} of the stroke (least: {travel.min():.0%}): "
            "their static gains and stiffness have nothing to show in"
        )
    return out


def run_excitation(
    env: Any, out: str | Path, settings: ExcitationSettings | None = None, seed: int = 0, program_seed: int = 0
) -> Path:
    """Run the program on a softarm env in piston mode (simulator, emulator or rig) and log it to ``out``."""
    from softarm_gym import _progress
    from softarm_gym.envs.runlog import RunLogger

    base = env.unwrapped
    if base.control_mode != "piston":
        raise ValueError(
            f"the excitation drives piston targets: make the env with control_mode='piston', not {base.control_mode!r}"
        )
    b = base.backend
    targets = program(b.n_cylinders, b.stroke, b.control_period, settings, program_seed)
    logger = RunLogger(base, out)  # the env itself: the program, not a TimeLimit, sets the length
    try:
        logger.reset(seed=seed)
        with _progress.progress(len(targets), "excite", unit="step"):
            for row in targets:
                _, _, terminated, _, info = logger.step((2.0 * row / b.stroke - 1.0).astype(np.float32))
                _progress.tick()
                if terminated:
                    raise RuntimeError(f"the excitation stopped: {info.get('fault', 'terminated')}")
    finally:
        logger.log.close()  # the log only: the env is the caller's
    return Path(out)
