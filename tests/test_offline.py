"""Minari datasets of the classical controller and behaviour cloning from them (tiny budgets)."""

import json

import gymnasium as gym
import minari  # the offline extra (in the test extra)
import numpy as np
import pytest

import softarm_gym  # noqa: F401  (registers the ids)


@pytest.fixture
def datasets(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    return tmp_path / "datasets"


def test_the_command_writes_datasets_that_minari_loads(datasets):
    from softarm_gym.cli import main

    main(["datasets", "--tiers", "easy", "--realism", "ideal", "rig", "--episodes", "2", "--root", str(datasets)])
    expert = minari.load_dataset("softarm/reach-easy/expert-v0")
    noisy = minari.load_dataset("softarm/reach-easy-rig/noisy-expert-v0")
    assert expert.total_episodes == 2 and expert.total_steps == 240
    assert expert.spec.env_spec.id == "SoftArm-Reach-Easy-v1"
    assert noisy.spec.env_spec.id == "SoftArm-Reach-Easy-Rig-v1"
    episode = next(expert.iterate_episodes())
    assert episode.observations.shape == (121, 43) and episode.actions.shape == (120, 6)
    assert np.all(np.abs(episode.actions) <= 1)
    # the same seeds: the noisy expert's first observation is the expert's on the same model
    assert "softarm/reach-easy/noisy-expert-v0" in minari.list_local_datasets()
    first = next(minari.load_dataset("softarm/reach-easy/noisy-expert-v0").iterate_episodes())
    assert np.array_equal(first.observations[0], episode.observations[0])
    assert not np.array_equal(first.actions, episode.actions)  # the noise


def test_recover_environment_replays_the_first_episode_bit_identically(datasets):
    """The dataset's env spec is the env as it was used (the tuned stack, self-calibrating): replaying the
    recorded actions from the recorded seed gives the recorded observations exactly, ideal and rig-grade."""
    from softarm_gym.offline.datasets import AUTHOR_EMAIL, DatasetSpec, collect

    for realism in ("ideal", "rig"):
        data = collect(DatasetSpec("reach", "medium", realism, "noisy-expert"), 2)
        episode = next(data.iterate_episodes())
        env = data.recover_environment()
        assert env.spec.kwargs["segment_control"] == "tuned" and env.spec.kwargs["calibration"] == "auto"
        obs, _ = env.reset(seed=0)  # episode 0 is seeded --seed + 0
        replayed = [obs] + [env.step(action)[0] for action in episode.actions]
        assert np.array_equal(np.stack(replayed), episode.observations), realism
        meta = data.storage.metadata
        assert meta["ref_min_score"] < meta["ref_max_score"]  # random below the classical controller
        assert meta["requirements"][0].startswith("softarm-gym") and AUTHOR_EMAIL in meta["author_email"]


def test_bad_dataset_requests_fail_clearly(datasets):
    from softarm_gym.offline.datasets import DatasetSpec, collect

    with pytest.raises(ValueError, match="difficulty must be one of"):
        DatasetSpec("reach", "trivial")
    with pytest.raises(ValueError, match="task must be one of"):
        DatasetSpec("curvature")
    with pytest.raises(ValueError, match="episodes must be a positive int"):
        collect(DatasetSpec(), 0)


def test_bc_trains_on_a_dataset_and_loads_as_a_policy(datasets, tmp_path):
    from softarm_gym.evaluation.suite import learned_spec
    from softarm_gym.offline.bc import BCSettings, train_bc
    from softarm_gym.offline.datasets import DatasetSpec, collect
    from softarm_gym.policies.learned import LearnedPolicy, ModelMismatch

    data = collect(DatasetSpec("reach", "medium", "ideal", "noisy-expert"), 3)
    run = train_bc(data, tmp_path / "bc", BCSettings(epochs=30), seed=0)
    config = json.loads((run / "config.json").read_text())
    # scored on the env its data came from: the stack the dataset was recorded under
    assert learned_spec(run).env_kwargs == {"segment_control": "tuned", "calibration": "auto"}
    assert config["env_kwargs"]["segment_control"] == "tuned"
    log = json.loads((run / "bc_log.json").read_text())
    assert [e["epoch"] for e in log] == list(range(1, 31))  # (how well it fits is the leaderboard's business)
    assert all(np.isfinite(e["train_mse"]) and np.isfinite(e["heldout_mse"]) for e in log)
    with pytest.raises(ModelMismatch, match="segment_control='tuned'"):
        LearnedPolicy(gym.make("SoftArm-Reach-Medium-v1"), run)  # another stack beneath it: refused
    env = gym.make("SoftArm-Reach-Medium-v1", **learned_spec(run).env_kwargs)
    policy = LearnedPolicy(env, run)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    assert action.shape == (6,) and np.all(np.abs(action) <= 1)
    assert learned_spec(run).supports("shifted") and not learned_spec(run).supports("lpath")
    assert not list(run.glob("*.pkl")) and not list(run.glob("*.zip"))  # pickle-free
    with pytest.raises(FileExistsError):
        train_bc(data, run)  # never overwrites a run


def test_a_dataset_spec_cannot_hand_bc_a_file_or_an_unknown_stack():
    from types import SimpleNamespace

    from softarm_gym.offline.bc import _recorded_kwargs

    ours = SimpleNamespace(kwargs={"segment_control": "tuned", "calibration": "auto", "noise": "default"})
    assert _recorded_kwargs(ours) == {"segment_control": "tuned", "calibration": "auto"}
    for bad in ({"calibration": "/elsewhere/cal.json"}, {"segment_control": "mine"}):
        with pytest.raises(ValueError, match="dataset env spec"):
            _recorded_kwargs(SimpleNamespace(kwargs=bad))
