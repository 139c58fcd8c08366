"""The comparison command, by subprocess: one harness for the classical numbers, the shipped policy runs."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from softarm_gym.evaluation.suite import classical_spec, run_suite

REPO = Path(__file__).resolve().parent.parent


def compare(tmp_path, *args):
    out = subprocess.run(
        [sys.executable, str(REPO / "baselines" / "compare.py"), "--quick", "--out", str(tmp_path), *args],
        capture_output=True,
        text=True,
        timeout=900,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_classical_rows_equal_the_baselines_own_benchmark(tmp_path):
    stdout = compare(tmp_path, "--policies", "classical", "--parts", "p2p", "random_reach")
    assert "point to point: mean position error (cm)" in stdout
    # the output says what was counted and what each part cost
    assert "Counts (`quick`; --full: the whole benchmark): point to point 2 trials a target" in stdout
    cost = next(line for line in stdout.splitlines() if line.startswith("| classical-curvature |"))
    walls = [c.strip() for c in cost.strip("|").split("|")[1:]]
    assert walls[0] and walls[4] and not walls[1]  # p2p and random_reach ran; p2p_rig did not
    reported = json.loads((tmp_path / "classical-curvature.json").read_text())
    own = run_suite(classical_spec(), parts=("p2p", "random_reach"), quick=True)
    from softarm_gym.evaluation.suite import BenchmarkResult

    assert BenchmarkResult(**reported).summary() == pytest.approx(own.summary(), rel=0, abs=0)


def test_shipped_policy_is_compared_with_plots_and_recordings(tmp_path):
    stdout = compare(tmp_path, "--policies", "classical", "shipped", "--parts", "p2p", "--rerun")
    assert "shipped-residual-ppo" in stdout
    for name in (
        "comparison.md",
        "all_trials.csv",
        "point_to_point.png",
        "shipped-residual-ppo.rrd",
        "classical-curvature.rrd",
        "shipped-residual-ppo.json",
    ):
        assert (tmp_path / name).is_file(), name
