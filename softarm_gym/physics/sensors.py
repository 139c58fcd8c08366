"""Motion-capture localization model (paper Sec. IV-A: OptiTrack at 20 Hz; SPEC 1.5).

Measured marker position = true position + Gaussian noise on each coordinate;
occasionally a marker is missing (NaN, a dropout) or displaced by an outlier
jump of fixed size in a random direction. All randomness comes from the
generator passed in, so a seeded env reproduces its measurements exactly.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from softarm_gym.params import SensorParams

__all__ = ["measure_markers", "draw_mocap_noise", "apply_mocap_model"]


def measure_markers(true_positions: ArrayLike, params: SensorParams, rng: np.random.Generator) -> NDArray[np.float64]:
    """One mocap frame of ``(m, 2)`` true marker positions (m) -> measured positions (m, NaN = missing).

    The draws are made in a fixed order whatever the probabilities are, so
    changing a rate does not shift the random stream of the other effects.
    """
    true_positions = np.asarray(true_positions, dtype=float)
    if true_positions.ndim != 2 or true_positions.shape[1] != 2:
        raise ValueError(f"true positions must have shape (m, 2), got {true_positions.shape}")
    return _mocap_frame(np.ascontiguousarray(true_positions), params, rng)


def _mocap_frame(
    true_positions: NDArray[np.float64], params: SensorParams, rng: np.random.Generator
) -> NDArray[np.float64]:
    """:func:`measure_markers` without the input checks, for a contiguous float64 ``(m, 2)``
    array (the simulator's own, every period)."""
    normal, uniform = draw_mocap_noise(rng, true_positions.shape[0])
    measured = np.empty(true_positions.shape)
    apply_mocap_model(
        true_positions,
        normal,
        uniform,
        params.noise_std,
        params.dropout_prob,
        params.outlier_prob,
        params.outlier_magnitude,
        measured,
    )
    return measured


def draw_mocap_noise(rng: np.random.Generator, m: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The random numbers of one frame of ``m`` markers: ``(normal (m, 2), uniform (3, m))``."""
    normal = rng.standard_normal((m, 2))
    # One draw for the three per-marker effects: the same stream as three calls
    # (random, random, uniform(-pi, pi)) in that order, at a third of the cost.
    return normal, rng.random((3, m))


@numba.njit(cache=True)
def apply_mocap_model(
    true_positions, normal, uniform, std, dropout_prob, outlier_prob, magnitude, out
):  # pragma: no cover - compiled
    """The mocap model for pre-drawn random numbers (:func:`draw_mocap_noise`) into ``out``
    (compiled: a dozen numpy calls a frame otherwise; callable from other compiled code)."""
    for i in range(true_positions.shape[0]):
        x = true_positions[i, 0] + normal[i, 0] * std
        y = true_positions[i, 1] + normal[i, 1] * std
        if uniform[1, i] < outlier_prob:
            direction = -math.pi + 2.0 * math.pi * uniform[2, i]
            x += magnitude * math.cos(direction)
            y += magnitude * math.sin(direction)
        if uniform[0, i] < dropout_prob:
            x = y = math.nan
        out[i, 0], out[i, 1] = x, y


def __getattr__(name: str) -> object:
    from softarm_gym import _compat  # names release 0.1 had here

    return _compat.moved_name(__name__, name)
