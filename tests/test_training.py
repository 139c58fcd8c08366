"""Training scripts by subprocess with tiny budgets: end to end, resume, killed runs, mismatches."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from softarm_gym.policies.learned import LearnedPolicy, ModelMismatch

REPO = Path(__file__).resolve().parent.parent
TINY = ["--no-progress", "--eval-episodes", "1", "--n-envs", "1"]


def train(script, *args, runs):
    out = subprocess.run(
        [sys.executable, str(REPO / "train" / script), "--runs", str(runs), *TINY, *args],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return Path(out.stdout.split("run directory: ")[1].split()[0])


def steps_in(model_zip):
    from stable_baselines3 import PPO, SAC

    algo = json.loads((model_zip.parent / "config.json").read_text())["algo"]
    return {"ppo": PPO, "sac": SAC}[algo].load(model_zip, device="cpu").num_timesteps


@pytest.mark.parametrize("script, steps", [("ppo.py", 2000), ("sac.py", 2500)])
def test_script_trains_saves_loads_and_resumes(tmp_path, script, steps):
    run = train(
        script,
        "--env",
        "SoftArm-Reach-v0",
        "--timesteps",
        str(steps),
        "--eval-freq",
        "1000",
        "--checkpoint-freq",
        "1000",
        runs=tmp_path,
    )
    assert run.name.startswith(f"SoftArm-Reach-v0__{script[:3]}__0__")
    for name in ("config.json", "last.zip", "last_vecnormalize.pkl", "best.zip", "eval/evaluations.npz"):
        assert (run / name).is_file(), name
    assert list((run / "tb").iterdir())  # TensorBoard logs
    first = steps_in(run / "last.zip")
    assert first >= steps
    env = gym.make("SoftArm-Reach-v0")
    policy = LearnedPolicy(env, run)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs, episode_start=[True])
    assert env.action_space.contains(action)
    train(script, "--resume", str(run), "--timesteps", str(steps + 1024), runs=tmp_path)
    assert steps_in(run / "last.zip") > first


def test_killed_run_leaves_a_loadable_checkpoint_and_resumes(tmp_path):
    cmd = [
        sys.executable,
        str(REPO / "train" / "ppo.py"),
        "--runs",
        str(tmp_path),
        *TINY,
        "--timesteps",
        "50000",
        "--checkpoint-freq",
        "512",
        "--eval-freq",
        "100000",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env={**os.environ, "MUJOCO_GL": "egl"}
    )
    run = Path(proc.stdout.readline().split("run directory: ")[1].strip())
    deadline = time.time() + 300
    while not (run / "last.zip").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.5)  # let it get into the middle of the next rollout / save
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (run / "last.zip").is_file()
    killed_at = steps_in(run / "last.zip")
    assert 0 < killed_at < 50000
    train("ppo.py", "--resume", str(run), "--timesteps", str(killed_at + 1024), runs=tmp_path)
    assert steps_in(run / "last.zip") >= killed_at + 1024


def test_model_for_another_control_mode_is_refused(tmp_path):
    run = train("ppo.py", "--timesteps", "1024", "--eval-freq", "100000", runs=tmp_path)
    with pytest.raises(ModelMismatch, match=r"action shape|control_mode"):
        LearnedPolicy(gym.make("SoftArm-Reach-v0", control_mode="piston"), run)
    with pytest.raises(FileNotFoundError):
        LearnedPolicy(gym.make("SoftArm-Reach-v0"), tmp_path / "missing")


def test_residual_wrapper_with_zero_correction_is_the_baseline():
    from softarm_gym.control.classical import ClassicalPolicy
    from softarm_gym.envs.wrappers import ResidualWrapper

    plain = gym.make("SoftArm-Reach-v0")
    wrapped = ResidualWrapper(gym.make("SoftArm-Reach-v0"), scale=0.1)
    policy = ClassicalPolicy(plain, stack="env")  # a residual's classical half runs the env's stack
    obs, _ = plain.reset(seed=4)
    wobs, _ = wrapped.reset(seed=4)
    for i in range(20):
        action, _ = policy.predict(obs, episode_start=[i == 0])
        obs, *_ = plain.step(action)
        wobs, *_ = wrapped.step(np.zeros(6, np.float32))
        np.testing.assert_array_equal(wobs[: obs.shape[0]], obs)


def test_ray_sweep_runs_two_trials_locally_and_writes_the_combined_table(tmp_path):
    out = tmp_path / "sweep"
    cmd = [
        sys.executable,
        str(REPO / "train" / "sweep.py"),
        "--seeds",
        "3",
        "--grid",
        "n_steps=32,64",
        "--timesteps",
        "64",
        "--n-envs",
        "2",
        "--eval-freq",
        "64",
        "--eval-episodes",
        "1",
        "--checkpoint-freq",
        "64",
        "--num-cpus",
        "2",
        "--out",
        str(out),
    ]
    # a hang guard, not a speed check: at load average 6-8 on 2 cores the sweep ran past 600 s
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=2400, env={**os.environ, "MUJOCO_GL": "egl"})
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    rows = json.loads((out / "results.json").read_text())
    assert [r["overrides"] for r in rows] == ["n_steps=32", "n_steps=64"]
    for row, n_steps in zip(rows, (32, 64), strict=False):
        assert row["exit"] == 0 and np.isfinite(row["best_eval_reward"]) and row["steps"] >= 64
        config = json.loads((Path(row["run_dir"]) / "config.json").read_text())
        assert config["hyperparameters"]["n_steps"] == n_steps and config["seed"] == 3
    table = (out / "results.md").read_text()
    assert table.count("\n") == 4 and "n_steps=64" in table
    assert (out / "results.csv").read_text().startswith("trial,seed,overrides")


def test_hyperparameter_overrides_parse_as_toml():
    from softarm_gym.training.runs import parse_override

    assert parse_override("learning_rate=1e-3") == ("learning_rate", 1e-3)
    assert parse_override("net=[64, 64]") == ("net", [64, 64])
    assert parse_override("schedule=linear") == ("schedule", "linear")
    with pytest.raises(Exception, match="KEY=VALUE"):
        parse_override("no-equals-sign")


def test_train_takes_any_registered_sb3_learner(tmp_path):
    """``softarm-gym train --algo residual_ppo`` is ``--algo ppo --residual 0.2`` (the learner's file says so)."""
    from softarm_gym.training.train import main

    main(["--algo", "residual_ppo", "--env", "SoftArm-Reach-v0", "--timesteps", "64", "--n-envs", "1",
          "--runs", str(tmp_path), "--run-name", "r", "--no-progress",
          "--eval-freq", "1000000", "--checkpoint-freq", "1000000",
          "--hp", "n_steps=64", "--hp", "batch_size=32"])  # fmt: skip
    config = json.loads((tmp_path / "r" / "config.json").read_text())
    assert (config["algo"], config["residual"]) == ("ppo", 0.2)
    assert (tmp_path / "r" / "last_policy.json").is_file()


def test_the_memory_residual_trains_with_its_learning_curve_and_scores_on_its_own_env(tmp_path):
    """``residual_memory_ppo`` is the residual on the tuned stack with the error integral and 200-step episodes;
    ``--curve-points`` leaves a policy at each point of the budget, and each loads on the env the run names."""
    import gymnasium as gym

    from softarm_gym.evaluation.suite import learned_spec
    from softarm_gym.policies.learned import LearnedPolicy
    from softarm_gym.training.runs import curve_points
    from softarm_gym.training.train import main

    main(["--algo", "residual_memory_ppo", "--env", "SoftArm-Reach-Medium-v1", "--timesteps", "96", "--n-envs", "2",
          "--runs", str(tmp_path), "--run-name", "m", "--no-progress", "--curve-points", "3",
          "--eval-freq", "1000000", "--checkpoint-freq", "1000000",
          "--hp", "n_steps=16", "--hp", "batch_size=32"])  # fmt: skip
    run = tmp_path / "m"
    config = json.loads((run / "config.json").read_text())
    assert config["env_kwargs"]["error_integral"] and config["env_kwargs"]["segment_control"] == "tuned"
    assert config["env_kwargs"]["max_episode_steps"] == 200
    points = curve_points(run)
    assert [steps for steps, _ in points] == [32, 64, 96]  # each the first step past k/3 of the budget
    spec = learned_spec(run)
    assert spec.env_kwargs == {"error_integral": True, "error_integral_leak": 0.5, "segment_control": "tuned"}
    assert config["residual"] == {"scale": 0.2, "gate": 0.01}
    env = gym.make("SoftArm-Reach-Medium-v1", **spec.env_kwargs)
    for _, policy_file in points:
        policy = LearnedPolicy(env, policy_file)
        obs, _ = env.reset(seed=0)
        action, _ = policy.predict(obs, episode_start=np.array([True]))
        assert action.shape == (6,) and np.all(np.abs(action) <= 1)
    with pytest.raises(ModelMismatch, match=r"error_integral=True \(the env has False"):
        LearnedPolicy(gym.make("SoftArm-Reach-Medium-v1"), run)  # without the error integral: refused, named
    with pytest.raises(ModelMismatch, match=r"segment_control='tuned' \(the env has 'paper'"):
        LearnedPolicy(gym.make("SoftArm-Reach-Medium-v1", **{**spec.env_kwargs, "segment_control": "paper"}), run)


def test_the_20s_residual_is_the_memory_residual_with_its_two_changes_and_the_variant_chosen(tmp_path):
    """``residual_memory_ppo_20s`` trains what ``train/residual_variants.py --only episode20s_gate20`` chose:
    the memory residual with 400-step reach episodes and a 2 cm gate, and its command is the shipped policy's
    (its model card's); the memory residual's own command (the policy shipped before it) is unchanged."""
    import importlib.util
    import tomllib

    from softarm_gym.learning import TrainRequest, learner

    def hp(argv):  # the gate and the parsed env kwargs of a learner's or a variant's arguments
        values = [argv[i + 1] for i, a in enumerate(argv) if a == "--hp"]
        kwargs = next(v for v in values if v.startswith("env_kwargs="))
        return [v for v in values if v.startswith("residual_gate=")], tomllib.loads(kwargs)["env_kwargs"]

    reach = TrainRequest("SoftArm-Reach-Medium-Rig-v1", 1000, 0, tmp_path, realism="rig")
    path = TrainRequest("SoftArm-PathTrack-Medium-Rig-v1", 1000, 0, tmp_path, realism="rig")
    memory = learner("residual_memory_ppo").extra_arguments(reach)
    assert memory == [
        "--residual",
        "0.2",
        "--hp",
        "residual_gate=0.01",
        "--hp",
        "env_kwargs={control_mode = "
        '"curvature", segment_control = "tuned", error_integral = true, error_integral_leak = 0.5, '
        "reward_precision_weight = 1.0, max_episode_steps = 200, rig_pool = 8, rig_pool_ideal = 4}",
    ]
    long = learner("residual_memory_ppo_20s")
    gate, kwargs = hp(long.extra_arguments(reach))
    assert gate == ["residual_gate=0.02"] and kwargs == {**hp(memory)[1], "max_episode_steps": 400}
    card = (REPO / "softarm_gym" / "policies" / "reach_residual_rig" / "README.md").read_text()
    shipped = TrainRequest("SoftArm-Reach-Medium-Rig-v1", 1_000_000, 0, Path("run"), "medium", "rig")
    assert f"alone: `{long.command(shipped)}`" in card
    assert "max_episode_steps" not in hp(long.extra_arguments(path))[1]  # a path keeps its 30 s
    spec = importlib.util.spec_from_file_location("variants", REPO / "train" / "residual_variants.py")
    variants = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(variants)
    assert hp([x for a in variants.VARIANTS["episode20s_gate20"] for x in ("--hp", a)]) == (gate, kwargs)


@pytest.mark.parametrize("algo, kwargs", [("ppo", {}), ("sac", {}), ("ppo", {"activation_fn": "ReLU"})])
def test_the_numpy_forward_is_the_torch_forward(tmp_path, algo, kwargs):
    """Evaluation runs a pickle-free policy's deterministic action in numpy: equal to SB3's torch forward
    within float32 rounding on 1,000 random observations (PPO's clipped mean, SAC's squashed mean)."""
    import stable_baselines3
    import torch

    from softarm_gym.policies.format import export_policy, load_policy

    policy_kwargs = {"activation_fn": getattr(torch.nn, kwargs["activation_fn"])} if kwargs else {}
    env = gym.make("SoftArm-Reach-v0")
    model = getattr(stable_baselines3, algo.upper())("MlpPolicy", env, device="cpu", policy_kwargs=policy_kwargs)
    loaded = load_policy(export_policy(model, None, tmp_path / "p"))
    assert loaded.actor is not None
    obs = np.random.default_rng(0).normal(0, 3, (1000, env.observation_space.shape[0])).astype(np.float32)
    torch_actions, _ = loaded.policy.predict(obs, deterministic=True)
    np.testing.assert_allclose(loaded.predict(obs), torch_actions, rtol=0, atol=2e-6)
    np.testing.assert_allclose(loaded.predict(obs[0]), torch_actions[0], rtol=0, atol=2e-6)


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["--hp", "learning_rat=1e-3"],
            "--hp learning_rat: not a hyperparameter of PPO (--algo ppo); did you mean learning_rate?",
        ),
        (["--hp", "seed=3"], "--hp seed: set by the trainer"),
        (["--control-mode", "bogus"], "control_mode must be one of ('curvature', 'piston', 'voltage'), got 'bogus'"),
        (["--env", "SoftArm-Reach-v9"], "--env 'SoftArm-Reach-v9' is not a registered env id"),
    ],
)
def test_a_mistake_in_the_training_arguments_is_one_line_and_leaves_no_run_directory(tmp_path, args, message):
    out = subprocess.run(
        [sys.executable, "-m", "softarm_gym", "train", "--runs", str(tmp_path / "runs"), "--timesteps", "64", *args],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 2, out.stderr[-2000:]
    assert out.stderr.count("\n") == 1 and message in out.stderr, out.stderr
    assert not (tmp_path / "runs").exists()  # no empty run folder for a later glob to pick up


def test_every_learner_has_hyperparameters_for_every_env_config():
    """``--algo X --env Y`` for any listed algorithm and any id with a config (the README's line with the
    algorithm swapped): each config file has a table per algorithm (the goal env trains through rl-zoo's HER)."""
    from softarm_gym.training.algorithms import ALGORITHMS
    from softarm_gym.training.runs import CONFIG_DIR, MissingTable, load_config

    for path in sorted(CONFIG_DIR.glob("*.toml")):
        if "Goal" in path.stem:
            continue
        for algo in ALGORITHMS:
            assert load_config(path.stem, algo)["total_timesteps"] > 0, (path.stem, algo)
    with pytest.raises(MissingTable, match=r"SoftArm-ReachGoal-v1.toml has no \[ppo\] table.*its tables: sac"):
        load_config("SoftArm-ReachGoal-Medium-v1", "ppo")


def test_sac_jax_trains_on_the_readme_env(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "softarm_gym", "train", "--algo", "sac_jax", "--env", "SoftArm-Reach-v0",
         "--runs", str(tmp_path), *TINY, "--timesteps", "200", "--hp", "learning_starts=100"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    run = Path(out.stdout.split("run directory: ")[1].split()[0])
    assert json.loads((run / "config.json").read_text())["algo"] == "sac_jax" and (run / "last_policy.json").is_file()


def test_ctrl_c_saves_at_the_interrupt_and_says_how_to_go_on(tmp_path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) saves the checkpoint at the step it came, exits
    130 and prints the resume command; resuming starts from that step, not from the last periodic checkpoint."""
    cmd = [sys.executable, "-m", "softarm_gym", "train", "--runs", str(tmp_path), *TINY, "--run-name", "run",
           "--timesteps", "200000", "--checkpoint-freq", "1000000000", "--eval-freq", "1000000000"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    monitor, deadline = tmp_path / "run" / "monitor" / "train.monitor.csv", time.monotonic() + 300
    # wait on the event (an episode done: training is under way), with a generous bound; no clock is raced
    while (not monitor.is_file() or len(monitor.read_text().splitlines()) < 3) and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err[-3000:]
    steps = int(err.split("interrupted at ")[1].split()[0])
    assert f"softarm-gym train --algo ppo --resume {tmp_path / 'run'}" in err
    assert (
        steps_in(tmp_path / "run" / "last.zip") == steps > 0
    )  # no periodic checkpoint was due: this is the interrupt's
    assert (tmp_path / "run" / "last_policy.json").is_file()
    resumed = subprocess.run(
        [sys.executable, "-m", "softarm_gym", "train", "--resume", str(tmp_path / "run"), *TINY,
         "--timesteps", str(steps + 512)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"resuming at {steps} of {steps + 512} steps" in resumed.stdout


def test_a_run_name_taken_already_is_one_line_and_the_run_there_is_kept(tmp_path):
    (tmp_path / "runs" / "mine").mkdir(parents=True)
    (tmp_path / "runs" / "mine" / "config.json").write_text("{}")
    out = subprocess.run(
        [sys.executable, "-m", "softarm_gym", "train", "--runs", str(tmp_path / "runs"), "--run-name", "mine",
         "--timesteps", "64"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "File exists" in out.stderr, out.stderr
    assert (tmp_path / "runs" / "mine" / "config.json").read_text() == "{}"
