"""The leaderboard: the command end to end on a tiny budget (2 seeds, 1 tier), kept cells reused, the
rliable aggregation against hand-computed cases, a board's kept policies, a residual cell on the rig-grade
model, and the rl-zoo command with the shipped hyperparameters. No learning figure is asserted: those are in
docs."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import softarm_gym  # noqa: F401  (registers the ids)
from softarm_gym.leaderboard.aggregate import Row, interval, summarize
from softarm_gym.leaderboard.report import headline
from softarm_gym.leaderboard.scoring import Scoring, tier_success
from softarm_gym.tasks.tiers import TIERS

TINY = ["--n-targets", "2", "--n-rigs", "1", "--per-rig", "2", "--curve-points", "2", "--num-cpus", "2"]


def _leaderboard(tmp_path, *args):
    cmd = [sys.executable, "-m", "softarm_gym", "leaderboard", "--work", str(tmp_path / "work"),
           "--out", str(tmp_path / "out"), *TINY, *args]  # fmt: skip
    env = {**os.environ, "MINARI_DATASETS_PATH": str(tmp_path / "datasets")}
    # a hang guard, not a speed check: at load average 6-8 on 2 cores the tiny board ran past 900 s
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=2400, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc.stdout


def test_leaderboard_command_end_to_end_on_a_tiny_budget(tmp_path):
    args = ["--algos", "ppo", "bc", "--tiers", "easy", "--realism", "ideal", "--seeds", "2",
            "--budget", "ppo=2048", "--budget", "bc=2"]  # fmt: skip
    out = _leaderboard(tmp_path, *args)
    assert "7 cells" in out  # 2 learners x 2 seeds + classical + paper + random
    data = json.loads((tmp_path / "out" / "leaderboard.json").read_text())
    rows = {r["algo"]: r for r in data["rows"]}
    assert set(rows) == {"classical", "paper", "random", "ppo", "bc"}
    assert rows["ppo"]["seeds"] == [0, 1] and rows["classical"]["seeds"] == [0]
    for r in rows.values():
        for split, cases in (("targets", 2), ("shifted", 2)):
            point, low, high = r[split]["mean_pos_error_cm"]
            assert r[split]["cases"] == cases and low <= point <= high
    cell = json.loads((tmp_path / "work" / "ppo__easy__ideal__1" / "cell.json").read_text())
    assert cell["cell"]["budget"] == 2048 and "train_wall_s" in cell
    # its learning curve: 2 points of the budget, each scored on the curve's cases (2 targets, 1 shifted)
    assert [p["steps"] for p in cell["curve"]] == [1024, 2048]
    assert [len(p["scores"][s]["cases"]) for p in cell["curve"] for s in ("targets", "shifted")] == [2, 1, 2, 1]
    assert (tmp_path / "out" / "img" / "leaderboard_curves_easy.png").stat().st_size > 10_000
    # the cell scored its points over its 2 training processes: the figures of one process, to the bit
    from softarm_gym.leaderboard.protocol import Cell, cell_processes, score_policy
    from softarm_gym.training.runs import curve_points

    here, folder = Cell(**cell["cell"]), tmp_path / "work" / "ppo__easy__ideal__1"
    scoring = Scoring(**cell["scoring"])
    assert cell_processes(here, folder) == 2
    assert score_policy(here, folder, None, scoring) == cell["scores"]
    points = curve_points(folder / "run")
    assert [score_policy(here, folder, f, scoring.curve()) for _, f in points] == [p["scores"] for p in cell["curve"]]
    # over both classical rows, each on the cases both met alike: the rig's 2 against the paper's stack, 1 against
    # the classical row (it calibrates on the rig's first case), too few for a paired statistic: said, not NaN
    assert rows["ppo"]["p_improvement_cases"] == {"classical": 1, "paper": 2}
    assert set(rows["ppo"]["p_improvement_shifted"]) == {"paper"}
    text = (tmp_path / "out" / "leaderboard.md").read_text()
    assert "too few paired cases (1)" in text and "nan" not in text.lower()
    assert "| easy | ideal | classical | 1 |" in text and "2,048 env steps" in text and "[" in text
    assert (tmp_path / "out" / "img" / "leaderboard_easy.png").stat().st_size > 10_000
    assert data["headline"][0]["tier"] == "easy"
    # a cell ships with its model card, pickle-free, and loads as a policy
    from softarm_gym.leaderboard.ship import ship
    from softarm_gym.policies.learned import LearnedPolicy

    shipped = ship("ppo__easy__ideal__1", tmp_path / "work", tmp_path / "out" / "leaderboard.json", tmp_path / "card")
    card = (shipped / "README.md").read_text()
    assert "seed 1" in card and "2,048 env steps" in card and "[" in card and "paper's stack" in card
    assert {p.name for p in shipped.iterdir()} == {
        "README.md", "config.json", "learning_curve.png", "policy.json", "policy.safetensors"
    }  # fmt: skip
    import gymnasium as gym

    LearnedPolicy(gym.make("SoftArm-Reach-Easy-v1"), shipped)
    # a second call keeps every cell and only rewrites the tables
    out = _leaderboard(tmp_path, *args, "--aggregate-only")
    assert "cells on" not in out
    # the board keeps every learned cell's final policy; a fresh work folder rescores them under another scoring
    kept = {p.name for p in (tmp_path / "out" / "policies").iterdir()}
    assert kept == {"ppo__easy__ideal__0", "ppo__easy__ideal__1", "bc__easy__ideal__0", "bc__easy__ideal__1"}
    fresh = tmp_path / "fresh"
    out = _leaderboard(fresh, *args, "--n-targets", "3", "--from-board", str(tmp_path / "out"))
    assert "kept 7 cell(s)" in out and "4 with policies" in out
    rescored = json.loads((fresh / "work" / "ppo__easy__ideal__1" / "cell.json").read_text())
    assert rescored["train_wall_s"] == cell["train_wall_s"]  # not trained again: its time is the board's
    assert not (fresh / "work" / "ppo__easy__ideal__1" / "run" / "last.zip").exists()
    assert rescored["scores"] == score_policy(here, folder, None, Scoring(**rescored["scoring"]))  # the same policy
    assert len(rescored["scores"]["targets"]["cases"]) == 3 and rescored["curve"] == []
    with pytest.raises(AssertionError):
        _leaderboard(tmp_path, *args[:-4], "--budget", "ppo=4096", "--aggregate-only")  # a budget never run


def _row(algo, errors_cm, tier="medium", cases=None):
    errors = np.atleast_2d(errors_cm)
    cells = [
        {
            "cell": {"algo": algo, "tier": tier, "realism": "rig", "seed": s, "budget": 1},
            "train_wall_s": 1.0,
            "score_wall_s": 1.0,
            "scores": {
                split: {
                    "cases": list(cases or []),
                    "pos_error_cm": list(e),
                    "rot_error_deg": [1.0] * len(e),
                    "faulted": [False] * len(e),
                }
                for split in ("targets", "shifted")
            },
        }
        for s, e in enumerate(errors)
    ]
    return Row(algo, tier, "rig", cells)


def test_intervals_hold_the_point_and_a_constant_has_none():
    point, low, high = interval(np.full((3, 8), 2.5), "mean")
    assert point == low == high == 2.5
    rng = np.random.default_rng(0)
    x = rng.normal(1.0, 0.2, (5, 40))
    point, low, high = interval(x, "iqm")
    assert low < point < high and point == pytest.approx(np.mean(np.sort(x.ravel())[50:150]))
    assert high - low < 0.2  # 200 values: the interval is much narrower than the spread
    np.random.seed(5)
    before = np.random.random()
    np.random.seed(5)
    assert interval(x, "iqm") == (point, low, high)  # reproducible ...
    assert np.random.random() == before  # ... and the caller's global generator is left as it was


def test_the_fast_iqm_and_probability_of_improvement_are_rliables_to_the_bit():
    from rliable import metrics

    from softarm_gym.leaderboard.aggregate import iqm
    from softarm_gym.leaderboard.curves import probability_of_improvement

    rng = np.random.default_rng(3)
    for shape in [(1, 1), (1, 3), (2, 5), (5, 4), (5, 240), (3, 77)]:
        x = rng.normal(size=shape)
        coarse = np.round(x, 1)  # many ties: the trimmed slice and the U counts hold equal values
        for m in (x, coarse, (x > 0).astype(float)):
            assert iqm(m) == metrics.aggregate_iqm(m)
        y = np.round(rng.normal(size=(shape[0] + 1, shape[1])), 1)
        for a, b in [(x, y), (coarse, y), (coarse, coarse), (-coarse, coarse)]:
            assert probability_of_improvement(a, b) == metrics.probability_of_improvement(a, b)
    with_nan = rng.normal(size=(4, 6))
    with_nan[2, 3] = np.nan
    assert np.isnan(iqm(with_nan)) and np.isnan(metrics.aggregate_iqm(with_nan))  # scipy's NaN, not a trimmed one
    assert np.isnan(probability_of_improvement(with_nan, y[:, :6])) and np.isnan(
        metrics.probability_of_improvement(with_nan, y[:, :6])
    )


def test_headline_says_which_side_wins_only_when_the_intervals_separate():
    learned = summarize(_row("residual_ppo", [[0.5, 0.6, 0.55, 0.52]] * 5))
    classical = summarize(_row("classical", [1.5, 1.6, 1.4, 1.55]))
    close = summarize(_row("bc", [[1.0, 2.0, 0.2, 1.9]] * 2))
    paper = summarize(_row("paper", [0.4, 0.5, 0.45, 0.5]))
    h = headline([classical, paper, learned, close], "medium", "rig")
    assert h["learned"] == "residual_ppo"
    assert h["classical"]["learned_better_separated"] and not h["classical"]["base_better_separated"]
    assert not h["paper"]["learned_better_separated"]  # both classical rows are named, each judged on its own
    h = headline([classical, close], "medium", "rig")
    assert not h["classical"]["learned_better_separated"] and not h["classical"]["base_better_separated"]
    assert "paper" not in h


def test_rows_that_calibrate_and_rows_that_do_not_are_paired_on_the_rigs_later_cases_only():
    from softarm_gym.leaderboard.curves import improvement
    from softarm_gym.leaderboard.pairing import alike, first_on_arm
    from softarm_gym.leaderboard.protocol import calibrates

    names = [f"rig{r}-target{k}" for r in range(3) for k in range(2)]
    assert first_on_arm(names).tolist() == [True, False, True, False, True, False]
    assert [calibrates(a) for a in ("classical", "paper", "random", "ppo", "sac_jax", "bc", "residual_ppo")] == [
        True, False, False, False, False, True, True
    ]  # fmt: skip
    assert calibrates("residual_memory_ppo_20s") and calibrates("residual_lstm_ppo")
    # on the first case of each rig the from-scratch row is far better, on the others worse: paired, it is worse
    scratch = _row("ppo", [[0.1, 2.0, 0.1, 2.0, 0.1, 2.0]] * 3, cases=names)
    residual = _row("residual_ppo", [[0.1, 2.0, 0.1, 2.0, 0.1, 2.0]] * 3, cases=names)
    classical = _row("classical", [5.0, 1.0, 5.0, 1.0, 5.0, 1.0], cases=names)
    paper = _row("paper", [5.0, 1.0, 5.0, 1.0, 5.0, 1.0], cases=names)
    assert alike(scratch, classical).tolist() == [1, 3, 5] and alike(scratch, paper).tolist() == list(range(6))
    assert alike(residual, classical).tolist() == list(range(6)) and alike(residual, paper).tolist() == [1, 3, 5]
    assert improvement(scratch, classical)[0] == 0.0 and improvement(scratch, paper)[0] == 0.5
    assert improvement(residual, classical)[0] == 0.5 and improvement(residual, paper)[0] == 0.0
    rows = [scratch, classical, paper]
    h = headline([summarize(r) for r in rows], "medium", "rig", rows)
    assert h["classical"]["paired_cases"] == 3 and h["classical"]["paired_difference_cm"][0] == pytest.approx(1.0)
    assert h["paper"]["paired_cases"] == 6 and h["paper"]["paired_difference_cm"][0] == pytest.approx(-1.95)
    with pytest.raises(ValueError, match="other shifted cases"):
        alike(scratch, _row("classical", [1.0] * 6, cases=names[::-1]))


def test_a_calibration_changes_exactly_the_first_case_of_each_shifted_rig():
    """What the pairing rests on, on the scoring's own seeds: a calibrating env and one that does not calibrate
    meet the same target and first observation on every case of a rig but its first."""
    import gymnasium as gym

    from softarm_gym.evaluation import suite
    from softarm_gym.leaderboard.pairing import first_on_arm

    names, same = [], []
    for r, instance in enumerate(suite.shifted_rigs()[:2]):
        make = {"id": "SoftArm-Reach-Medium-Rig-v1", "rig_instance": instance}
        envs = [gym.make(**make, calibration="auto"), gym.make(**make)]
        for k in range(3):
            seed = suite.SEEDS["shifted"] + 100 * r + k
            (obs_a, _), (obs_b, _) = (env.reset(seed=seed) for env in envs)
            target_a, target_b = (env.unwrapped.task.target for env in envs)
            same.append(bool(np.array_equal(target_a, target_b) and np.array_equal(obs_a, obs_b)))
            names.append(f"rig{r}-target{k}")
        assert envs[0].unwrapped.calibration_mode == "auto" and envs[1].unwrapped.calibration_mode == "fixed"
    assert same == (~first_on_arm(names)).tolist()


def test_scoring_refuses_a_policy_that_calibrates_otherwise_than_declared():
    from softarm_gym.evaluation.suite import classical_spec
    from softarm_gym.leaderboard.scoring import score

    with pytest.raises(ValueError, match="declared calibrates=False"):
        score(classical_spec(), "rig", Scoring(1, 1, 1, 1), calibrates=False)
    with pytest.raises(ValueError, match="declared calibrates=True"):
        score(classical_spec(segment_control="paper"), "rig", Scoring(1, 1, 1, 1), calibrates=True)


def test_tier_success_uses_both_tolerances_and_fails_faulted_episodes():
    split = {"pos_error_cm": [0.4, 0.4, 1.5, 0.4], "rot_error_deg": [2.0, 4.0, 1.0, 1.0], "faulted": [0, 0, 0, 1]}
    assert tier_success(split, TIERS["hard"]).tolist() == [1, 0, 0, 0]
    assert tier_success(split, TIERS["easy"]).tolist() == [1, 1, 1, 0]
    with pytest.raises(ValueError, match="n_rigs must be at most"):
        Scoring(n_rigs=1000)


def test_a_residual_cell_trains_on_a_rig_pool_and_scores(tmp_path, monkeypatch):
    from softarm_gym.leaderboard.protocol import Cell, run_cell

    monkeypatch.setenv("SOFTARM_GYM_PROGRESS", "0")
    result = run_cell(Cell("residual_ppo", "hard", "rig", 0, 1024), tmp_path, Scoring(1, 1, 1, 2))
    config = json.loads((tmp_path / "residual_ppo__hard__rig__0" / "run" / "config.json").read_text())
    assert config["residual"] == 0.2 and config["env_kwargs"]["rig_pool"] == 8
    assert config["env_id"] == "SoftArm-Reach-Hard-Rig-v1"
    assert len(result["scores"]["shifted"]["pos_error_cm"]) == 1


def test_rl_zoo_trains_with_the_shipped_hyperparameters(tmp_path):
    # rl_zoo3 runs in its own process only: importing it here changes this process's numpy
    # state under later tests (tests/test_vector.py compares trajectories bit for bit)
    from softarm_gym.training.zoo import hyperparams_for

    ppo = hyperparams_for("ppo")["SoftArm-Reach-Medium-v1"]
    assert ppo["policy"] == "MlpPolicy" and ppo["env_kwargs"] == {"control_mode": "curvature"}
    assert "SoftArm-Reach-Hard-Rig-v1" in hyperparams_for("sac")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "SoftArm-Reach-Medium-v1",
           "--gym-packages", "softarm_gym", "--conf-file", "softarm_gym.training.zoo.ppo", "-n", "512",
           "--hyperparams", "n_steps:128", "-f", str(tmp_path), "--eval-freq", "-1", "--seed", "0"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Loading hyperparameters from: softarm_gym.training.zoo.ppo" in proc.stdout
    run = Path(tmp_path) / "ppo" / "SoftArm-Reach-Medium-v1_1"
    assert (run / "SoftArm-Reach-Medium-v1.zip").is_file()
    assert "batch_size" in (run / "SoftArm-Reach-Medium-v1" / "config.yml").read_text()


@pytest.mark.slow  # 15-40 s of rl-zoo3 training; the HER curve (train/her_curve.py) measures the same path
def test_the_goal_env_trains_with_hindsight_replay_through_the_zoo(tmp_path):
    from softarm_gym.training.zoo import hyperparams_for

    sac = hyperparams_for("sac")["SoftArm-ReachGoal-Easy-v1"]
    assert sac["policy"] == "MultiInputPolicy" and sac["replay_buffer_class"] == "HerReplayBuffer"
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", "SoftArm-ReachGoal-Easy-v1",
           "--gym-packages", "softarm_gym", "--conf-file", "softarm_gym.training.zoo.sac", "-n", "300",
           "--hyperparams", "learning_starts:150", "-f", str(tmp_path), "--eval-freq", "-1", "--seed", "0"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = Path(tmp_path) / "sac" / "SoftArm-ReachGoal-Easy-v1_1"
    assert (run / "SoftArm-ReachGoal-Easy-v1.zip").is_file()
    assert "HerReplayBuffer" in (run / "SoftArm-ReachGoal-Easy-v1" / "config.yml").read_text()


def test_a_path_cell_asks_for_the_path_tier_and_is_scored_on_the_suites_paths(tmp_path, monkeypatch):
    from softarm_gym.evaluation import suite
    from softarm_gym.leaderboard.protocol import Cell, request, run_cell
    from softarm_gym.leaderboard.report import write_report
    from softarm_gym.learning import learner

    cell = Cell("residual_memory_ppo", "medium", "rig", 0, 1024, "path")
    asked = request(cell, tmp_path / cell.name)
    assert cell.name == "residual_memory_ppo__path-medium__rig__0" and asked.env_id == "SoftArm-PathTrack-Medium-Rig-v1"
    kwargs = " ".join(learner(cell.algo).extra_arguments(asked))
    assert "error_integral = true" in kwargs and "max_episode_steps" not in kwargs  # 10 s would cut a path short
    assert "max_episode_steps = 200" in " ".join(learner(cell.algo).extra_arguments(request(Cell(
        "residual_memory_ppo", "medium", "rig", 0, 1024), tmp_path)))  # fmt: skip
    # a path case is the suite's random path of the same seed, scored as the suite scores it
    monkeypatch.setenv("SOFTARM_GYM_PROGRESS", "0")
    result = run_cell(Cell("classical", "medium", "ideal", 0, task="path"), tmp_path, Scoring(1, 1, 1, 1))
    assert result["cell"]["task"] == "path"
    assert result["scores"]["targets"]["cases"] == ["path0"] and result["scores"]["shifted"]["cases"] == ["rig0-path0"]
    reference = suite.run_random_path(suite.classical_spec(), n_paths=1)["trials"][0]
    assert result["scores"]["targets"]["pos_error_cm"] == [reference["pos_error_cm"]]
    # a reach cell records no task (its results from before tasks are kept); bc has no path datasets
    assert "task" not in Cell("ppo", "medium", "rig", 0, 1).to_dict()
    with pytest.raises(ValueError, match="path task has none"):
        Cell("bc", "medium", "rig", 0, 1, "path")
    write_report([result], ["medium"], tmp_path / "board", "cmd", 0.0, task="path")
    text = (tmp_path / "board" / "leaderboard.md").read_text()
    assert text.startswith("# Leaderboard: SoftArm-PathTrack tiers") and "random reachable paths" in text
    assert json.loads((tmp_path / "board" / "leaderboard.json").read_text())["task"] == "path"


def test_the_summary_merges_boards_run_in_parts_and_refuses_other_cases(tmp_path, capsys):
    from softarm_gym.leaderboard import summary

    docs = Path(__file__).resolve().parents[1] / "docs" / "boards"
    boards = [docs / "ppo_1m", docs / "sac_jax_1m"]
    rows = summary.merge(boards)
    keys = [(r["algo"], r["realism"], r["board"]) for r in rows]
    assert keys.count(("classical", "ideal", "ppo_1m")) == 1 and ("classical", "ideal", "sac_jax_1m") not in keys
    assert ("ppo", "ideal", "ppo_1m") in keys and ("sac_jax", "ideal", "sac_jax_1m") in keys
    ppo = next(r for r in rows if r["algo"] == "ppo")
    own = json.loads((docs / "ppo_1m" / "leaderboard.json").read_text())["rows"]
    assert ppo["shifted"] == next(r for r in own if r["algo"] == "ppo")["shifted"]  # the board's figures, as they were
    assert summary.main([str(b) for b in boards]) == 0
    assert "| medium | ideal | sac_jax | 5 | 1,000,000 env steps |" in capsys.readouterr().out

    other = tmp_path / "other"
    other.mkdir()
    data = json.loads((docs / "sac_jax_1m" / "leaderboard.json").read_text())
    data["scoring"]["n_rigs"] = 3
    (other / "leaderboard.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="other cases"):
        summary.merge([boards[0], other])
    with pytest.raises(FileNotFoundError, match="no leaderboard"):
        summary.merge([tmp_path])
    page = tmp_path / "page.md"  # --into: only the table between the markers changes
    page.write_text(f"# prose\n{summary.BEGIN}\nold table\n{summary.END}\nmore prose\n")
    assert summary.main([*map(str, boards), "--into", str(page)]) == 0
    text = page.read_text()
    assert text.startswith(f"# prose\n{summary.BEGIN}\n| tier |") and text.endswith(f"{summary.END}\nmore prose\n")
    assert "old table" not in text and summary.table(rows) in text
    page.write_text("no markers\n")
    with pytest.raises(ValueError, match="needs one line"):
        summary.write_into(page, "x")
    data["scoring"]["n_rigs"], data["task"] = 10, "path"  # the same scoring on another task's cases
    (other / "leaderboard.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="other cases"):
        summary.merge([boards[0], other])
    # one task a table: --task picks its boards and names the others left out
    assert summary.merge([boards[0], other], "reach") == summary.merge([boards[0]])
    assert {r["board"] for r in summary.merge([boards[0], other], "path")} == {"other"}
    assert summary.main([str(boards[0]), str(other), "--task", "path"]) == 0
    out = capsys.readouterr()
    assert "left out (not path boards): ppo_1m" in out.err and "| medium | ideal | sac_jax |" in out.out
    with pytest.raises(SystemExit, match="no path board"):
        summary.main([str(boards[0]), "--task", "path"])


def test_only_the_whole_protocol_writes_docs_without_an_out():
    from softarm_gym.leaderboard.command import default_out

    full = "docs/boards/full"
    assert default_out([]) == full and default_out(["--num-cpus", "2", "--work", "w"]) == full
    for part in (["--algos", "ppo"], ["--tiers", "medium"], ["--medium-seeds", "2"], ["--budget", "ppo=10"],
                 ["--n-rigs", "3"], ["--curve-points", "2"], ["--task", "path"]):  # fmt: skip
        assert default_out([*part, "--work", "w"]) == str(Path("w") / "board"), part
    assert default_out(["--algos", "ppo", "--out", "docs"]) == "docs"


def test_the_leaderboard_page_holds_the_summary_of_the_committed_boards():
    from softarm_gym.leaderboard import summary

    docs = Path(__file__).resolve().parents[1] / "docs"
    page = (docs / "leaderboard.md").read_text()
    boards = sorted(p.parent for p in (docs / "boards").glob("*/leaderboard.json"))
    table = summary.table(summary.merge(boards, "reach"))
    assert f"{summary.BEGIN}\n{table}{summary.END}\n" in page  # rerun the page's summary command after a new board
    path_page = (docs / "leaderboard_path.md").read_text()  # PathTrack's boards, on a page of their own
    assert f"{summary.BEGIN}\n{summary.table(summary.merge(boards, 'path'))}{summary.END}\n" in path_page


def test_a_committed_board_is_kept_in_a_fresh_work_folder_and_only_new_seeds_remain(tmp_path):
    from softarm_gym.leaderboard.command import _kept, adopt, plan

    board = Path(__file__).parents[1] / "docs" / "boards" / "sac_jax"
    recorded = json.loads((board / "leaderboard.json").read_text())["cells"]
    work = tmp_path / "work"
    names, restored = adopt([board], work)
    assert restored == []  # a board written before boards kept policies
    seeds = sum(r["cell"]["algo"] == "sac_jax" for r in recorded)
    assert len(names) == len(recorded) == seeds + 3 and seeds >= 3  # the learner's seeds and the three baselines
    cells = plan(["sac_jax"], ["medium"], ["ideal"], 3, seeds + 1, {"sac_jax": 300_000})
    todo = [c.name for c in cells if _kept(c, work, Scoring()) is None]
    assert todo == [f"sac_jax__medium__ideal__{seeds}"]  # one more seed: the others are the board's
    kept = json.loads((work / "sac_jax__medium__ideal__0" / "cell.json").read_text())
    assert kept == recorded[[r["cell"] for r in recorded].index(kept["cell"])]
    assert adopt([board / "leaderboard.json"], work) == ([], [])  # a cell the folder holds is left alone
    # a board is data from a file: a cell it records is checked as any kept result is
    bad = json.loads((board / "leaderboard.json").read_text())
    bad["cells"][0]["scores"]["targets"]["pos_error_cm"][0] = -1.0
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="pos_error_cm must be 12 errors"):
        adopt([tmp_path / "bad.json"], tmp_path / "other")
    bad = json.loads((board / "leaderboard.json").read_text())
    bad["cells"][-1]["cell"]["algo"] = "oracle"  # the last cell: the others are not written either
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(ValueError, match=rf"cells\[{len(recorded) - 1}\]"):
        adopt([tmp_path / "bad.json"], tmp_path / "other")
    assert not (tmp_path / "other").exists()  # nothing written from a board that fails its check


def test_a_board_keeps_and_restores_only_a_whole_pickle_free_policy(tmp_path):
    from softarm_gym.leaderboard.policies import keep, restore

    def run(name, files):
        folder = tmp_path / "work" / name / "run"
        folder.mkdir(parents=True)
        for f in files:
            (folder / f).write_text(f)
        return {"cell": {"algo": name.split("__")[0], "tier": "easy", "realism": "ideal", "seed": int(name[-1]),
                         "budget": 1}}  # fmt: skip

    whole = ["config.json", "last_policy.json", "last_policy.safetensors", "last.zip", "last_vecnormalize.pkl"]
    results = [run("ppo__easy__ideal__0", whole), run("ppo__easy__ideal__1", ["config.json", "last_policy.json"]),
               run("bc__easy__ideal__0", ["config.json", "policy.json", "policy.safetensors"])]  # fmt: skip
    assert keep(results, tmp_path / "work", tmp_path / "board") == ["ppo__easy__ideal__0", "bc__easy__ideal__0"]
    kept = tmp_path / "board" / "policies" / "ppo__easy__ideal__0"
    assert sorted(p.name for p in kept.iterdir()) == ["config.json", "last_policy.json", "last_policy.safetensors"]
    names = ["ppo__easy__ideal__0", "bc__easy__ideal__0", "ppo__easy__ideal__1"]
    assert restore(tmp_path / "board", names, tmp_path / "fresh") == names[:2]
    restored = tmp_path / "fresh" / "bc__easy__ideal__0" / "run"
    assert (restored / "policy.safetensors").read_text() == "policy.safetensors"
    assert restore(tmp_path / "board", names, tmp_path / "fresh") == []  # a run the folder holds is left alone
    # a board is data from elsewhere: a link in it (to a file outside it) is no policy file
    (kept / "last_policy.json").unlink()
    (kept / "last_policy.json").symlink_to(tmp_path / "work" / "ppo__easy__ideal__0" / "run" / "last_policy.json")
    assert restore(tmp_path / "board", names[:1], tmp_path / "other") == []
    (tmp_path / "board" / "policies" / "bc__easy__ideal__1").symlink_to(kept.parent / "bc__easy__ideal__0")
    assert restore(tmp_path / "board", ["bc__easy__ideal__1"], tmp_path / "other") == []  # nor is a linked folder


def test_adopting_a_board_sets_an_unfinished_run_aside_and_restores_the_boards_policy(tmp_path):
    from softarm_gym.leaderboard.command import adopt

    board = Path(__file__).parents[1] / "docs" / "boards" / "easy_hard_bc_200"
    name = "bc__easy__ideal__0"
    unfinished = tmp_path / name / "run"  # a run stopped before its cell.json was written
    unfinished.mkdir(parents=True)
    (unfinished / "config.json").write_text("{}")
    (unfinished / "policy.json").write_text("half-trained")
    (tmp_path / "bc__easy__ideal__1" / "run").mkdir(parents=True)  # and one of a cell the board does not adopt
    (tmp_path / "bc__easy__ideal__1" / "cell.json").write_text("{}")
    names, restored = adopt([board], tmp_path)
    kept = board / "policies" / name
    assert sorted(restored) == sorted(p.name for p in kept.parent.iterdir() if p.name != "bc__easy__ideal__1")
    assert name in restored and "bc__easy__ideal__1" not in names and len(names) == len(restored) + 6  # baselines
    assert (tmp_path / name / "run" / "policy.json").read_bytes() == (kept / "policy.json").read_bytes()
    assert (tmp_path / name / "run.unfinished" / "policy.json").read_text() == "half-trained"  # set aside, not lost
    assert (tmp_path / "bc__easy__ideal__1" / "run").is_dir()  # a cell with a result is left alone


def test_a_committed_boards_kept_policy_rescores_to_its_recorded_scores(tmp_path):
    from softarm_gym.leaderboard.policies import restore
    from softarm_gym.leaderboard.protocol import Cell, score_policy

    board = Path(__file__).parents[1] / "docs" / "boards" / "easy_hard_bc_200"
    data = json.loads((board / "leaderboard.json").read_text())
    want = {"algo": "bc", "tier": "easy", "realism": "ideal", "seed": 0}
    record = next(r for r in data["cells"] if r["cell"] == {**r["cell"], **want})
    cell = Cell(**record["cell"])
    assert restore(board, [cell.name], tmp_path) == [cell.name]
    assert score_policy(cell, tmp_path / cell.name, None, Scoring(**record["scoring"])) == record["scores"]


def test_a_tiny_board_says_too_few_paired_cases_instead_of_nan(tmp_path):
    """One rig, two cases: a row that calibrates and one that does not meet one case alike (the rig's second),
    too few for a paired statistic. The board says so (no NaN, no numpy warning) and keeps the paired figures it
    can take (against the paper's row, which does not calibrate either: both cases)."""
    import warnings

    from softarm_gym.leaderboard.report import write_report

    names = ["rig0-target0", "rig0-target1"]
    rows = [
        _row("ppo", [[0.4, 0.3]] * 2, tier="easy", cases=names),
        _row("classical", [0.5, 0.6], tier="easy", cases=names),
        _row("paper", [0.9, 0.8], tier="easy", cases=names),
    ]
    for row in rows:
        for cell in row.cells:
            cell["scoring"] = Scoring(n_targets=1, n_rigs=1, per_rig=2, curve_points=1).to_dict()
    cells = [cell for row in rows for cell in row.cells]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # "Mean of empty slice" was one
        write_report(cells, ["easy"], tmp_path, "softarm-gym leaderboard ...", 1.0)
    text = (tmp_path / "leaderboard.md").read_text()
    assert "nan" not in text.lower()
    assert "too few paired cases (1)" in text  # against classical: the rig's first case is not alike
    data = json.loads((tmp_path / "leaderboard.json").read_text())
    ppo = next(r for r in data["rows"] if r["algo"] == "ppo")
    assert set(ppo["p_improvement_shifted"]) == {"paper"} and ppo["p_improvement_cases"] == {"classical": 1, "paper": 2}
