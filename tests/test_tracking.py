"""Tracking at speed (softarm_gym.evaluation.tracking): the window, the cases, and harder at speed."""

import numpy as np
import pytest

from softarm_gym.evaluation import tracking


def test_the_rms_is_taken_over_the_legs_only():
    period, speed = 0.05, 4.0
    hold, legs = 100, int(np.ceil(21.0 / speed / period))  # 5 s of hold, then 106 steps of legs
    errors = np.concatenate([np.full(hold, 9.0), np.full(legs, 3.0), np.full(50, 7.0)])
    assert tracking.tracking_rms(errors, period, speed) == pytest.approx(3.0)  # neither hold counts
    errors[hold + 1] = np.nan  # a fault scores 1 m
    expected = np.sqrt(((legs - 1) * 9.0 + 100.0**2) / legs)
    assert tracking.tracking_rms(errors, period, speed) == pytest.approx(expected)


def test_the_cases_are_the_headlines_arms_and_every_speed_runs_the_same_paths():
    cases = tracking.path_cases("shifted")
    assert len(cases) == 40 and len({seed for _, seed in cases}) == 40
    assert len(tracking.path_cases("ideal")) == 8 and all(arm is None for arm, _ in tracking.path_cases("ideal"))


def test_the_classical_stack_tracks_worse_at_eight_times_the_papers_speed():
    slow = tracking.run_split("classical", "ideal", 1.0, quick=True)
    fast = tracking.run_split("classical", "ideal", 8.0, quick=True)
    assert len(slow) == len(fast) == 2 and all(np.isfinite(slow + fast))
    assert all(s < f for s, f in zip(slow, fast, strict=True)), (slow, fast)


def test_the_command_writes_its_table_plot_and_result(tmp_path):
    import json

    argv = ["--policies", "classical", "paper", "--splits", "ideal", "--speeds", "1", "4", "--quick", "--workers",
            "1", "--out", str(tmp_path)]  # fmt: skip
    assert tracking.main(argv) == 0
    result = json.loads((tmp_path / "tracking.json").read_text())
    assert set(result["raw"]["paper"]["ideal"]) == {"1x", "4x"} and len(result["raw"]["paper"]["ideal"]["4x"]) == 2
    text = (tmp_path / "tracking.md").read_text()
    assert "| paper - classical |" in text and (tmp_path / "tracking.png").stat().st_size > 10_000
