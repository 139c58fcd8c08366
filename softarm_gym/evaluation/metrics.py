"""Time to accuracy: when a controller reaches a tolerance and stays within it, and what error it spends on the way.

One owner for the headline, the leaderboard, ``compare`` and the model cards. An episode is a trace of the true
tip error, one sample a control period, the sample ``k`` taken at ``(k + 1) * period`` (after the ``k``-th step):

* **settling time** to a tolerance: the time of the first sample of the episode's last run within it, so that
  the error stays within it from then to the end. A case that ends outside it never settled: it is *censored*
  at the episode's end (``inf`` here). A fault (NaN) is outside every tolerance.
* **success by time**: the fraction of cases settled by each time of a grid (the success-by-time curve).
* **restricted mean settling time** up to a horizon: the mean of ``min(T, horizon)``. Every case is followed to
  the same end, so the censoring is administrative and this is the Kaplan-Meier restricted mean exactly; a
  never-settled case counts the whole horizon. The **median** is ``inf`` when half the cases or more never settle.
* **error integral**: the integral of the true error over the episode (cm s), a fault scoring
  :data:`FAULT_CM` from the fault on (as the windowed errors do).

A case whose registration floor (the true error left when the measured tip is exactly on the target) is above a
tolerance cannot settle within it through feedback on the mocap: :func:`allowed` says which cases a tolerance
is judged on, and the others are counted apart, never hidden.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "FAULT_CM",
    "TOLERANCES_CM",
    "settling_time",
    "settling_times",
    "success_by_time",
    "restricted_mean",
    "median_time",
    "error_integral",
    "allowed",
]

FAULT_CM = 100.0
"""The error a faulted step scores (1 m: beyond any tolerance, and as the suite's windows score it)."""

TOLERANCES_CM = (0.5, 0.25)
"""The position tolerances of the headline's settling times, cm."""


def _within(errors: ArrayLike, tolerance: float) -> NDArray[np.bool_]:
    e = np.asarray(errors, dtype=float)
    return np.isfinite(e) & (e <= tolerance)


def settling_time(errors: ArrayLike, period: float, tolerance: float, *others: tuple[ArrayLike, float]) -> float:
    """The settling time (s) of one trace of ``errors`` (one a control ``period``) to ``tolerance``; ``others``:
    more ``(errors, tolerance)`` pairs that must hold at the same time (a rotation tolerance beside the position's).
    ``inf`` when the last sample is outside (censored at the episode's end)."""
    inside = _within(errors, tolerance)
    for more, bound in others:
        inside = inside & _within(more, bound)
    if inside.size == 0 or not inside[-1]:
        return float("inf")
    outside = np.flatnonzero(~inside)
    first = 0 if outside.size == 0 else int(outside[-1]) + 1
    return (first + 1) * float(period)


def settling_times(traces: ArrayLike, period: float, tolerance: float) -> NDArray[np.float64]:
    """:func:`settling_time` of every row of ``traces`` ``(cases, steps)``."""
    return np.array([settling_time(row, period, tolerance) for row in np.atleast_2d(traces)])


def success_by_time(times: ArrayLike, grid: ArrayLike) -> NDArray[np.float64]:
    """The fraction of cases settled by each time of ``grid`` (the success-by-time curve)."""
    t = np.asarray(times, dtype=float)
    if t.size == 0:
        raise ValueError("no cases: a success-by-time curve needs at least one")
    return np.array([float(np.mean(t <= g)) for g in np.asarray(grid, dtype=float)])


def restricted_mean(times: ArrayLike, horizon: float) -> float:
    """The restricted mean settling time up to ``horizon`` (s): the mean of ``min(T, horizon)``."""
    t = np.asarray(times, dtype=float)
    if t.size == 0:
        raise ValueError("no cases: a restricted mean needs at least one")
    return float(np.mean(np.minimum(t, horizon)))


def median_time(times: ArrayLike) -> float:
    """The median settling time (``inf`` when half the cases or more never settle)."""
    t = np.asarray(times, dtype=float)
    if t.size == 0:
        raise ValueError("no cases: a median needs at least one")
    return float(np.median(t))  # a never-settled case sorts last; a middle one of them makes it inf


def error_integral(errors: ArrayLike, period: float) -> float:
    """The integral of the true error over the episode (cm s): each sample held for one period, a fault
    (NaN) scoring :data:`FAULT_CM`."""
    e = np.asarray(errors, dtype=float)
    return float(np.sum(np.where(np.isfinite(e), e, FAULT_CM)) * period)


def allowed(floors: Sequence[float] | ArrayLike, tolerance: float) -> NDArray[np.bool_]:
    """Which cases a tolerance is judged on: those whose registration floor is within it."""
    return np.asarray(floors, dtype=float) <= tolerance
