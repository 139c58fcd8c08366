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
    cost = next(line for line in stdout.splitlines() if line.startswith("| classical-tuned-curvature |"))
    walls = [c.strip() for c in cost.strip("|").split("|")[1:]]
    assert walls[0] and walls[4] and not walls[1]  # p2p and random_reach ran; p2p_rig did not
    reported = json.loads((tmp_path / "classical-tuned-curvature.json").read_text())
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
        "classical-tuned-curvature.rrd",
        "shipped-residual-ppo.json",
    ):
        assert (tmp_path / name).is_file(), name


def test_columns_say_which_stack_and_name_each_run_so_no_result_overwrites_another(tmp_path):
    """Two runs of one algorithm are two columns (their run directories' names; the same name twice gets -2), the
    classical columns say tuned and paper, and the table's last column names each row's best."""
    from softarm_gym.evaluation.compare import make_spec, unique_names
    from softarm_gym.evaluation.report import best_of, comparison_table
    from softarm_gym.evaluation.suite import BenchmarkResult

    config = {"algo": "ppo", "env_id": "SoftArm-Reach-v0", "env_kwargs": {"control_mode": "curvature"}}
    runs = []
    for folder in ("a/SoftArm-Reach-v0__ppo__0__1", "a/SoftArm-Reach-v0__ppo__1__1", "b/SoftArm-Reach-v0__ppo__0__1"):
        run = tmp_path / folder
        run.mkdir(parents=True)
        (run / "config.json").write_text(json.dumps(config))
        (run / "last_policy.json").write_text("{}")  # found, not loaded: a spec builds its policy later
        runs.append(str(run))
    names = [s.name for s in unique_names([make_spec(r) for r in runs])]
    assert names == ["SoftArm-Reach-v0__ppo__0__1", "SoftArm-Reach-v0__ppo__1__1", "SoftArm-Reach-v0__ppo__0__1-2"]
    assert [make_spec(n).name for n in ("classical", "paper")] == [
        "classical-tuned-curvature",
        "classical-paper-curvature",
    ]
    with pytest.raises(FileNotFoundError, match="no such run directory or model file"):
        make_spec(str(tmp_path / "runs" / "does_not_exist"))

    def result(name, error, success):
        reach = {"success_rate": success, "pos_error_cm": {"mean": error}, "rot_error_deg": {"mean": 1.0}}
        parts = {"random_reach": reach}
        return BenchmarkResult(policy=name, control_mode="curvature", env_kwargs={}, parts=parts, settings={})

    results = [result("classical-tuned-curvature", 0.3, 0.9), result("learned", 0.2, 0.9), result("random", 9.0, 0.0)]
    rows = {line.split("|")[1].strip(): line.split("|")[-2].strip() for line in comparison_table(results).splitlines()}
    assert rows["random reach targets: mean position error (cm)"] == "learned"
    assert rows["random reach targets: success rate"] == "classical-tuned-curvature, learned"  # a tie names both
    assert best_of({"a": 1.0, "b": 2.0}, higher=True) == ["b"]


def test_quick_writes_apart_from_the_main_jobs_results(tmp_path):
    """``--quick`` without ``--out`` writes results/compare-quick, never the main job's results/compare."""
    out = subprocess.run(
        [sys.executable, "-m", "softarm_gym", "compare", "--quick", "--policies", "random", "--parts", "curvature"],
        capture_output=True, text=True, timeout=900, cwd=tmp_path, env={**os.environ, "MUJOCO_GL": "egl"},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert (tmp_path / "results" / "compare-quick" / "random-curvature.json").is_file()
    assert not (tmp_path / "results" / "compare").exists()
