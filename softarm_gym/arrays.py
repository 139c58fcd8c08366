"""Compiled helpers for the checks every step makes on small vectors.

An env step validates and clips a handful of 6- to 40-element vectors (the
action, piston targets, the drive command, the observation). With numpy each
check is two or three ufunc calls of about a microsecond each, whatever the
size; these loops do the same in one call of a few hundred nanoseconds.
All take 1-D arrays.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["clip_finite", "checked_clip", "concatenate_clipped"]


@numba.njit(cache=True)
def clip_finite(values, low: float, high: float, out) -> bool:  # pragma: no cover - compiled
    """``out = min(max(values, low), high)``; returns whether every value was finite
    (``out`` is then complete; otherwise it must not be used)."""
    for i in range(values.shape[0]):
        v = values[i]
        if not math.isfinite(v):
            return False
        out[i] = min(max(v, low), high)
    return True


@numba.njit(cache=True)
def concatenate_clipped(parts, low, high, out) -> bool:  # pragma: no cover - compiled
    """``out = clip(concatenate(parts), low, high)``; returns False (``out`` unusable)
    when the parts' total length is not ``len(out)``. ``parts``: a tuple of C-contiguous
    1-D float64 arrays; ``out`` may be float32 (each value is rounded once, as ``astype`` does).
    NaN passes through."""
    total = 0
    for part in parts:
        total += part.shape[0]
    if total != out.shape[0] or total != low.shape[0] or total != high.shape[0]:
        return False
    k = 0
    for part in parts:
        for i in range(part.shape[0]):
            value = part[i]
            if value < low[k]:
                value = low[k]
            elif value > high[k]:
                value = high[k]
            out[k] = value
            k += 1
    return True


def checked_clip(values: NDArray, low: float, high: float) -> NDArray[np.float64] | None:
    """``values`` clipped to ``[low, high]`` as a new float64 array, or None if any is not finite."""
    out = np.empty(values.shape[0])
    return out if clip_finite(values, low, high, out) else None
