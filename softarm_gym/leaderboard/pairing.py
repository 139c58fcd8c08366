"""Which shifted cases two rows of a board met alike, for the statistics that pair them.

A policy that calibrates each arm through the env (``calibrates``: the classical row, every residual, BC on its
dataset's env) does so inside the env's first reset on that arm, and the calibration takes one number from the
episode's generator before the case's target and sensor noise are drawn (``SoftArmEnv.reset``). So on the first
case of each shifted rig a calibrating row meets another target, and other noise, than a row that does not
calibrate; on the rig's later cases both meet the same ones (test: the targets and first observations agree on
exactly those cases). Rows of the same kind meet every case alike. A probability of improvement or a paired
difference between the kinds is therefore taken over the later cases only (30 of the 40 on a board's default
scoring); the unpaired figures (means, IQMs, success) keep every case.
"""

from __future__ import annotations

import numpy as np

from softarm_gym.leaderboard.aggregate import Row
from softarm_gym.leaderboard.protocol import calibrates

__all__ = ["first_on_arm", "alike", "MIN_PAIRED", "too_few"]

MIN_PAIRED = 2
"""The fewest cases met alike that a paired statistic is taken over: with fewer (a tiny board) it has no spread,
or no value, and the board says "too few paired cases" instead of printing NaN."""


def too_few(columns: np.ndarray) -> str | None:
    """``"too few paired cases (n)"`` when ``columns`` (from :func:`alike`) are fewer than :data:`MIN_PAIRED`."""
    return f"too few paired cases ({columns.size})" if columns.size < MIN_PAIRED else None


def first_on_arm(cases: list[str]) -> np.ndarray:
    """Per shifted case (``rig<r>-<case><k>``), whether it is the first its rig's env meets."""
    arms = [name.split("-", 1)[0] for name in cases]
    return np.array([arm not in arms[:i] for i, arm in enumerate(arms)], dtype=bool)


def alike(row: Row, base: Row) -> np.ndarray:
    """The columns of the shifted split that ``row`` and ``base`` met with the same targets and noise."""
    cases = row.cells[0]["scores"]["shifted"]["cases"]
    if base.cells[0]["scores"]["shifted"]["cases"] != cases:
        raise ValueError(f"{row.algo} and {base.algo} were scored on other shifted cases")
    keep = np.ones(len(cases), dtype=bool)
    if calibrates(row.algo) != calibrates(base.algo):
        keep &= ~first_on_arm(cases)
    return np.flatnonzero(keep)
