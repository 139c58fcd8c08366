"""Motion-capture localization model (paper Sec. IV-A: OptiTrack at 20 Hz; SPEC 1.5).

Measured marker position = true position + Gaussian noise on each coordinate;
occasionally a marker is missing (NaN, a dropout) or displaced by an outlier
jump of fixed size in a random direction. All randomness comes from the
generator passed in, so a seeded env reproduces its measurements exactly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import SensorParams

__all__ = ["measure_markers"]


def measure_markers(
    true_positions: ArrayLike, params: SensorParams, rng: np.random.Generator
) -> NDArray[np.float64]:
    """One mocap frame of ``(m, 2)`` true marker positions (m) -> measured positions (m, NaN = missing).

    The draws are made in a fixed order whatever the probabilities are, so
    changing a rate does not shift the random stream of the other effects.
    """
    true_positions = np.asarray(true_positions, dtype=float)
    shape = true_positions.shape
    measured = true_positions + rng.standard_normal(shape) * params.noise_std
    # One draw for the three per-marker effects: the same stream as three calls
    # (random, random, uniform(-pi, pi)) in that order, at a third of the cost.
    u = rng.random((3, *shape[:-1]))
    dropped = u[0] < params.dropout_prob
    jumped = u[1] < params.outlier_prob
    if jumped.any():
        direction = -np.pi + 2.0 * np.pi * u[2][jumped]
        measured[jumped] += params.outlier_magnitude * np.stack([np.cos(direction), np.sin(direction)], axis=-1)
    measured[dropped] = np.nan
    return measured
