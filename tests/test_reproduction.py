"""Table IV reproduced on the rig-grade model (the paper's controller, the paper's way), the ideal
model's settling beside it, the shifted-rig split, and the reproduce command."""

import json
import subprocess
import sys

import numpy as np
import pytest

from softarm_gym.evaluation.suite import classical_spec, run_shifted, shifted_rigs, steady_point_to_point
from softarm_gym.realism import LIMITS, RealismRanges


@pytest.fixture(scope="module")
def rig_table():
    # gym.make("SoftArm-Reach-v0", target=..., realism="rig", segment_control="paper", max_episode_steps=200),
    # 10 trials a target from rest, the mean true error over steps 180-200.
    return steady_point_to_point(classical_spec(segment_control="paper"), 10, realism="rig")


def test_table_iv_is_reproduced_on_the_rig_grade_model(rig_table):
    pos = [t["pos_cm"] for t in rig_table.values()]
    rot = [t["rot_deg"] for t in rig_table.values()]
    assert 0.45 <= np.mean(pos) <= 1.0, pos
    assert all(0.2 <= p <= 1.6 for p in pos), pos
    assert 0.4 <= np.mean(rot) <= 2.5, rot


def test_on_the_ideal_model_the_same_controller_has_settled():
    table = steady_point_to_point(classical_spec(segment_control="paper"), 2, realism="ideal")
    assert max(t["pos_cm"] for t in table.values()) < 0.25


def test_the_shifted_rigs_are_fixed_valid_and_distinct():
    rigs = shifted_rigs()
    assert len(rigs) == 20 and len(set(rigs)) == 20
    for rig in rigs:
        RealismRanges().check(rig)
        assert rig.transfer_friction > 0 and LIMITS["latency"][0] <= rig.latency
    assert shifted_rigs() == rigs


def test_shifted_part_reports_mean_worst_and_spread():
    result = run_shifted(classical_spec(), n_rigs=2, random_targets=1)
    assert result["n_rigs"] == 2 and len(result["per_rig"]) == 2 and len(result["trials"]) == 10
    pos = result["pos_error_cm"]
    assert pos["worst"] >= pos["mean"] > 0 and pos["sd"] >= 0
    assert {t["rig"] for t in result["trials"]} == {0, 1}


@pytest.mark.slow  # 110 s: the reproduction command end to end (test_table_iv_is_reproduced runs by default)
def test_reproduce_quick_writes_the_side_by_side_report(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "softarm_gym", "reproduce", "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = (tmp_path / "README.md").read_text()
    for column in (
        "paper's controller, ideal",
        "paper's controller, rig-grade",
        "classical controller, ideal",
        "classical controller, rig-grade",
        "default stack, ideal",
        "default stack, rig-grade",
        "rot true (measured), deg",
        "random, rig-grade",
        "ball-transfer friction",
        "shifted rigs",
    ):
        assert column in text, column
    realism = json.loads((tmp_path / "realism.json").read_text())
    assert set(realism["table_iv"]["paper's controller, rig-grade"]) == {"A", "B", "C", "D"}
