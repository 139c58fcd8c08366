"""The compiled vector helpers of the step path against their numpy forms."""

import numpy as np
import pytest

from softarm_gym.arrays import checked_clip, clip_finite, concatenate_clipped


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_checked_clip_equals_numpy_and_rejects_non_finite(dtype):
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = (rng.standard_normal(12) * 10 ** rng.uniform(-3, 30, 12)).astype(dtype)
        np.testing.assert_array_equal(checked_clip(x, -1.5, 2.0), np.clip(x.astype(np.float64), -1.5, 2.0))
    for bad in (np.nan, np.inf, -np.inf):
        x = np.zeros(6, dtype)
        x[4] = bad
        assert checked_clip(x, -1.0, 1.0) is None
        out = np.full(6, 7.0)
        assert not clip_finite(x, -1.0, 1.0, out)


def test_concatenate_clipped_equals_concatenate_clip_astype():
    rng = np.random.default_rng(1)
    parts = tuple(rng.standard_normal(n) * 3 for n in (12, 6, 12, 7, 6))
    low, high = -np.abs(rng.standard_normal(43)) * 2, np.abs(rng.standard_normal(43)) * 2
    parts[1][2] = np.nan  # NaN passes through, as in np.clip
    out = np.empty(43, np.float32)
    assert concatenate_clipped(parts, low, high, out)
    np.testing.assert_array_equal(out, np.clip(np.concatenate(parts), low, high).astype(np.float32))


def test_concatenate_clipped_refuses_wrong_total_size():
    parts = (np.zeros(3), np.zeros(4))
    out = np.full(8, 5.0, np.float32)
    assert not concatenate_clipped(parts, np.zeros(8), np.ones(8), out)
    assert not concatenate_clipped(parts, np.zeros(7), np.ones(7), out)
    assert (out == 5.0).all()  # nothing written
