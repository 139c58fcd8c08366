"""Files from elsewhere are untrusted: loading a run directory never unpickles by default."""

import json
import os
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from softarm_gym.policies.format import UntrustedFileError, export_policy, load_policy
from softarm_gym.policies.learned import SHIPPED_POLICY, LearnedPolicy, ModelMismatch, policy_env_kwargs

from _payloads import WritesAFile, poison_zip

REPO = Path(__file__).resolve().parent.parent


def _evil_run(tmp_path: Path, where: str) -> tuple[Path, Path]:
    """A run directory (a real SB3 model for SoftArm-Reach-v0) whose pickle in ``where`` runs code."""
    from stable_baselines3 import PPO

    run, marker = tmp_path / "run", tmp_path / f"pwned_{where}"
    run.mkdir()
    model = PPO("MlpPolicy", gym.make("SoftArm-Reach-v0"), n_steps=64, batch_size=64, device="cpu")
    model.save(run / "last.zip")
    (run / "config.json").write_text(
        json.dumps({"algo": "ppo", "env_id": "SoftArm-Reach-v0", "env_kwargs": {"control_mode": "curvature"}})
    )
    if where == "vecnormalize":
        (run / "last_vecnormalize.pkl").write_bytes(pickle.dumps(WritesAFile(marker)))
    else:  # a cloudpickled field of the zip's data file
        poison_zip(run / "last.zip", marker)
    return run, marker


@pytest.mark.parametrize("where", ["vecnormalize", "zip_data"])
def test_a_crafted_pickle_runs_nothing_through_the_loader(tmp_path, where):
    run, marker = _evil_run(tmp_path, where)
    env = gym.make("SoftArm-Reach-v0")
    with pytest.raises(UntrustedFileError, match="trust_pickle"):
        LearnedPolicy(env, run)
    assert not marker.exists()
    # The file is live: with the explicit opt-in it does run (and the loader warns, naming it).
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            LearnedPolicy(env, run, trust_pickle=True)
        except Exception:
            pass
    assert marker.exists()
    assert any(str(run) in str(w.message) for w in caught)


def test_a_crafted_run_directory_runs_nothing_through_the_comparison(tmp_path):
    run, marker = _evil_run(tmp_path, "vecnormalize")
    proc = subprocess.run(
        [
            sys.executable,
            str(REPO / "baselines" / "compare.py"),
            "--quick",
            "--parts",
            "p2p",
            "--policies",
            str(run),
            "--out",
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert proc.returncode != 0 and "trust_pickle" in proc.stderr
    assert not marker.exists()


def test_pickle_free_files_load_and_win_over_pickles_beside_them(tmp_path):
    run, marker = _evil_run(tmp_path, "vecnormalize")
    from stable_baselines3 import PPO

    model = PPO.load(run / "last.zip", device="cpu")  # the zip itself is clean here
    export_policy(model, None, run / "last_policy", json.loads((run / "config.json").read_text()))
    env = gym.make("SoftArm-Reach-v0")
    policy = LearnedPolicy(env, run)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    # the numpy forward of the pickle-free files: SB3's torch forward within float32 rounding
    np.testing.assert_allclose(action, model.predict(obs, deterministic=True)[0], rtol=0, atol=1e-6)
    assert not marker.exists()


def test_the_shipped_policy_is_pickle_free_and_loads():
    assert not list(SHIPPED_POLICY.glob("*.pkl")) and not list(SHIPPED_POLICY.glob("*.zip"))
    loaded = load_policy(SHIPPED_POLICY / "policy")
    assert loaded.normalization is not None and loaded.config["residual"] == {"scale": 0.2, "gate": 0.02}
    assert loaded.config["env_id"] == "SoftArm-Reach-Medium-Rig-v1"
    with pytest.raises(ModelMismatch, match="segment_control='tuned'"):  # an env of another stack is refused
        LearnedPolicy(gym.make("SoftArm-Reach-v0"), SHIPPED_POLICY)
    env = gym.make("SoftArm-Reach-v0", **policy_env_kwargs(loaded.config))
    policy = LearnedPolicy(env, SHIPPED_POLICY)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs, episode_start=np.array([True]))
    assert action.shape == (6,) and np.all(np.isfinite(action))


@pytest.mark.parametrize("damage", ["format", "activation", "shape", "json"])
def test_a_damaged_pickle_free_policy_gives_a_clear_error(tmp_path, damage):
    from safetensors.torch import load_file, save_file

    for name in ("policy.json", "policy.safetensors"):
        (tmp_path / name).write_bytes((SHIPPED_POLICY / name).read_bytes())
    meta = json.loads((tmp_path / "policy.json").read_text())
    if damage == "format":
        meta["format"] = "something-else/9"
    elif damage == "activation":
        meta["policy_kwargs"]["activation_fn"] = "os.system"
    elif damage == "shape":
        weights = load_file(str(tmp_path / "policy.safetensors"))
        key = next(iter(weights))
        weights[key] = weights[key][:1]
        save_file(weights, str(tmp_path / "policy.safetensors"))
    if damage == "json":
        (tmp_path / "policy.json").write_text("{not json")
    else:
        (tmp_path / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=str(tmp_path)):
        load_policy(tmp_path / "policy")
