"""Behaviour cloning from a Minari dataset: ``softarm-gym bc``.

    softarm-gym bc --dataset softarm/reach-medium/noisy-expert-v0 --seed 0 --out runs/bc-medium

The policy is Stable-Baselines3 PPO's actor network (``MlpPolicy``, the net_arch of the
task's training config) trained by regression of its mean action on the dataset's
actions (mean squared error, Adam, observations normalized by the dataset's statistics).
So it saves in the package's pickle-free policy format and loads wherever a trained
policy does (:class:`~softarm_gym.policies.learned.LearnedPolicy`, the comparison, the
leaderboard, the rig), and PPO can fine-tune it. A tenth of the episodes (at least
one) is held out; the run directory gets ``policy.json`` / ``policy.safetensors``,
``config.json`` and ``bc_log.json`` (training and held-out loss per epoch).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from softarm_gym._cli import command_parser
from softarm_gym._extras import require

__all__ = ["BCSettings", "load_transitions", "fit_epoch", "train_bc", "main"]

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class BCSettings:
    """Behaviour-cloning hyperparameters."""

    epochs: int = 40
    batch_size: int = 256
    learning_rate: float = 1e-3
    net_arch: tuple[int, ...] = (128, 128)
    log_std_init: float = -2.0
    """The saved policy's exploration s.d. (log), for fine-tuning with PPO; unused by BC itself."""

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if not (np.isfinite(self.learning_rate) and self.learning_rate > 0):
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate!r}")


def load_transitions(dataset: Any) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per episode, the observations each action was taken in and the actions."""
    observations, actions = [], []
    for episode in dataset.iterate_episodes():
        obs = np.asarray(episode.observations, dtype=np.float64)
        act = np.asarray(episode.actions, dtype=np.float64)
        if obs.ndim != 2 or act.ndim != 2 or len(obs) != len(act) + 1:
            raise ValueError(f"episode {episode.id}: expected flat observations (T+1, O) and actions (T, A)")
        observations.append(obs[:-1])
        actions.append(act)
    if not observations:
        raise ValueError("the dataset holds no episodes")
    return observations, actions


def train_bc(dataset: Any, out_dir: str | Path, settings: BCSettings | None = None, seed: int = 0) -> Path:
    """Clone the dataset's behaviour into ``out_dir`` (created); returns it."""
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    from softarm_gym.policies.format import export_policy

    cfg = settings or BCSettings()
    out = Path(out_dir)
    if out.exists():
        raise FileExistsError(f"--out {out}: already there (a BC run writes a new folder)")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    obs_eps, act_eps = load_transitions(dataset)
    out.mkdir(parents=True, exist_ok=False)  # after the dataset is read: a bad one leaves no empty run folder
    order = rng.permutation(len(obs_eps))
    n_val = max(1, len(obs_eps) // 10) if len(obs_eps) > 1 else 0
    val, train = order[:n_val], order[n_val:]
    x_train = np.concatenate([obs_eps[i] for i in train])
    y_train = np.concatenate([act_eps[i] for i in train])
    mean, var = x_train.mean(axis=0), x_train.var(axis=0)
    norm = SimpleNamespace(
        norm_obs=True, obs_rms=SimpleNamespace(mean=mean, var=var, count=len(x_train)), clip_obs=10.0, epsilon=1e-8
    )

    def normalize(x: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.clip((x - mean) / np.sqrt(var + 1e-8), -10, 10), dtype=torch.float32)

    obs_space, act_space = dataset.observation_space, dataset.action_space
    if not (isinstance(obs_space, spaces.Box) and isinstance(act_space, spaces.Box)):
        raise ValueError("behaviour cloning here needs Box observations and actions (the flat envs' datasets)")
    kwargs: dict[str, Any] = {"net_arch": list(cfg.net_arch), "log_std_init": cfg.log_std_init}
    policy = ActorCriticPolicy(obs_space, act_space, lambda _: cfg.learning_rate, **kwargs)
    optimizer = torch.optim.Adam(policy.parameters(), lr=cfg.learning_rate)
    xt, yt = normalize(x_train), torch.as_tensor(y_train, dtype=torch.float32)
    xv = normalize(np.concatenate([obs_eps[i] for i in val])) if n_val else None
    yv = torch.as_tensor(np.concatenate([act_eps[i] for i in val]), dtype=torch.float32) if n_val else None
    log = []
    for epoch in range(cfg.epochs):
        entry = {"epoch": epoch + 1, "train_mse": fit_epoch(policy, optimizer, xt, yt, cfg.batch_size, rng)}
        if xv is not None and yv is not None:
            with torch.no_grad():
                entry["heldout_mse"] = float(torch.mean((_mean_action(policy, xv) - yv) ** 2))
        log.append(entry)
    policy.set_training_mode(False)
    env_spec = dataset.spec.env_spec
    config = {
        "algo": "bc",
        "env_id": env_spec.id if env_spec is not None else None,
        "env_kwargs": {"control_mode": "curvature", **_recorded_kwargs(env_spec)},
        "seed": seed,
        "residual": None,
        "dataset": dataset.spec.dataset_id,
        "transitions": len(xt),
        "bc": asdict(cfg),
    }
    (out / "config.json").write_text(json.dumps(config, indent=2))
    (out / "bc_log.json").write_text(json.dumps(log, indent=1))
    model = SimpleNamespace(policy=policy, policy_kwargs=kwargs, observation_space=obs_space, action_space=act_space)
    export_policy(model, norm, out / "policy", config, network="ppo")
    return out


def _recorded_kwargs(env_spec: Any) -> dict[str, Any]:
    """The env options the dataset was recorded under that its policy runs with (the stack beneath it)."""
    from softarm_gym.policies.learned import POLICY_ENV_KWARGS

    kwargs = dict(env_spec.kwargs) if env_spec is not None else {}
    recorded = {key: kwargs[key] for key in POLICY_ENV_KWARGS if key in kwargs}
    # a dataset is from elsewhere: only the stack names a dataset can carry, never a file path or an object
    allowed = {"segment_control": ("default", "paper", "tuned"), "calibration": ("nominal", "auto")}
    for key, value in recorded.items():
        if key in allowed and value not in allowed[key]:
            raise ValueError(f"dataset env spec: {key}={value!r} is not one of {allowed[key]}")
    return recorded


def fit_epoch(policy: Any, optimizer: Any, x: Any, y: Any, batch_size: int, rng: np.random.Generator) -> float:
    """One pass over the samples ``(x, y)`` (tensors) in shuffled minibatches; the mean squared error."""
    import torch

    perm = torch.as_tensor(rng.permutation(len(x)))
    total = 0.0
    for start in range(0, len(x), batch_size):
        idx = perm[start : start + batch_size]
        loss = torch.mean((_mean_action(policy, x[idx]) - y[idx]) ** 2)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        total += loss.item() * len(idx)
    return total / len(x)


def _mean_action(policy: Any, x: Any) -> Any:
    """The actor's mean action (what ``predict(deterministic=True)`` returns before clipping)."""
    return policy.get_distribution(x).distribution.mean


def main(argv: list[str] | None = None) -> int:
    p = command_parser("softarm-gym bc", __doc__)
    p.add_argument("--dataset", required=True, help="a Minari dataset id (softarm-gym datasets writes them)")
    p.add_argument("--root", default=None, help="datasets folder (default: Minari's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--epochs", type=int, default=BCSettings.epochs)
    p.add_argument("--out", default=None, help="run directory (default: runs/bc__<dataset>__<seed>__<time>)")
    args = p.parse_args(argv)
    require("minari", "offline")
    require("torch", "train")
    if args.root:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(args.root).expanduser().resolve())
    from softarm_gym.offline.datasets import open_dataset

    try:
        dataset = open_dataset(args.dataset)
    except FileNotFoundError as err:
        raise SystemExit(f"{err}; make it with `softarm-gym datasets`") from None
    out = args.out or f"runs/bc__{args.dataset.replace('/', '_')}__{args.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run = train_bc(dataset, out, BCSettings(epochs=args.epochs), args.seed)
    final = json.loads((run / "bc_log.json").read_text())[-1]
    print(f"{run}: train MSE {final['train_mse']:.4g}, held-out MSE {final.get('heldout_mse', float('nan')):.4g}")
    return 0
