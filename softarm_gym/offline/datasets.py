"""Minari datasets of the classical controller: ``softarm-gym datasets``.

    softarm-gym datasets                                   # reach, every tier, ideal and rig-grade
    softarm-gym datasets --tasks reach path --tiers medium --episodes 50 --root ~/.minari/datasets

One dataset per task, tier, model and behaviour, with the id
``softarm/<task>-<tier>[-rig]/<expert|noisy-expert>-v0`` (``minari.load_dataset(id)``):

* ``expert``: the self-calibrated classical controller (:class:`~softarm_gym.control.classical.ClassicalPolicy`)
  on the tier's env, ``SoftArm-Reach-Medium-v1`` or its ``-Rig-v1`` twin (a new rig
  instance, and a new calibration, every episode);
* ``noisy-expert``: the same with Gaussian noise of s.d. ``--noise`` (default 0.1, in
  action units: 3.5 1/m of curvature) added to every action and clipped, which visits
  the states near the expert's path that behaviour cloning needs to recover from.

Episode ``i`` of every dataset is seeded ``--seed + i`` (the same targets across tiers and
behaviours). Datasets go to ``--root`` (default: Minari's, ``$MINARI_DATASETS_PATH`` or
``~/.minari/datasets``); an existing id is kept unless ``--overwrite``.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from softarm_gym import _progress
from softarm_gym._extras import require

__all__ = ["DatasetSpec", "dataset_id", "collect", "main"]

TASKS = {"reach": "Reach", "path": "PathTrack"}
BEHAVIOURS = ("expert", "noisy-expert")


@dataclass(frozen=True)
class DatasetSpec:
    """One dataset: task (``"reach"``/``"path"``), tier, model (``"ideal"``/``"rig"``) and behaviour."""

    task: str = "reach"
    tier: str = "medium"
    realism: str = "ideal"
    behaviour: str = "expert"

    def __post_init__(self) -> None:
        from softarm_gym.tasks.tiers import tier

        if self.task not in TASKS:
            raise ValueError(f"task must be one of {sorted(TASKS)}, got {self.task!r}")
        tier(self.tier)
        if self.realism not in ("ideal", "rig"):
            raise ValueError(f"realism must be 'ideal' or 'rig', got {self.realism!r}")
        if self.behaviour not in BEHAVIOURS:
            raise ValueError(f"behaviour must be one of {BEHAVIOURS}, got {self.behaviour!r}")

    @property
    def env_id(self) -> str:
        rig = "-Rig" if self.realism == "rig" else ""
        return f"SoftArm-{TASKS[self.task]}-{self.tier.title()}{rig}-v1"

    @property
    def id(self) -> str:
        return dataset_id(self)


def dataset_id(spec: DatasetSpec) -> str:
    """``softarm/<task>-<tier>[-rig]/<behaviour>-v0``."""
    rig = "-rig" if spec.realism == "rig" else ""
    return f"softarm/{spec.task}-{spec.tier}{rig}/{spec.behaviour}-v0"


def collect(
    spec: DatasetSpec,
    episodes: int,
    noise: float = 0.1,
    seed: int = 0,
    root: str | Path | None = None,
    overwrite: bool = False,
) -> Any:
    """Write the dataset of ``spec`` (``episodes`` episodes) and return it (a ``minari.MinariDataset``)."""
    require("minari", "offline")
    if root is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(root).expanduser().resolve())
    import minari

    from softarm_gym.control.classical import ClassicalPolicy

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive int, got {episodes!r}")
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be a finite s.d. >= 0, got {noise!r}")
    if spec.id in minari.list_local_datasets():
        if not overwrite:
            return minari.load_dataset(spec.id)
        minari.delete_dataset(spec.id)
    env = gym.make(spec.env_id)
    policy = ClassicalPolicy(env)
    rng = np.random.default_rng([seed, 1])
    sd = noise if spec.behaviour == "noisy-expert" else 0.0
    with _progress.progress(episodes, spec.id):
        buffers = [_rollout(env, policy, i, seed + i, rng, sd) for i in range(episodes)]
    behaviour = f", action noise s.d. {sd}" if sd else ""
    dataset = minari.create_dataset_from_buffers(
        dataset_id=spec.id,
        buffer=buffers,
        env=env,
        eval_env=spec.env_id,
        algorithm_name=f"classical (paper Sec. IV-D, self-calibrated){behaviour}",
        author="softarm-gym",
        code_permalink="softarm_gym/offline/datasets.py",
        description=(
            f"{spec.behaviour} episodes of the classical controller on {spec.env_id}; "
            f"episode i seeded {seed} + i; made with `softarm-gym datasets`."
        ),
        data_format="arrow",  # pyarrow: no HDF5 library needed
    )
    env.close()
    return dataset


def _rollout(env: gym.Env, policy: Any, index: int, seed: int, rng: np.random.Generator, sd: float) -> Any:
    """One episode as a Minari episode buffer (built whole: Minari's step-wise collector needs jax)."""
    from minari.data_collector import EpisodeBuffer

    obs, _ = env.reset(seed=seed)
    policy.reset()
    observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
    start, done = True, False
    while not done:
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        if sd:
            action = np.clip(action + rng.normal(0.0, sd, action.shape), -1.0, 1.0).astype(np.float32)
        obs, reward, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
        observations.append(obs)
        actions.append(np.asarray(action, np.float32))
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
    _progress.tick()
    return EpisodeBuffer(
        id=index,
        seed=seed,
        observations=observations,
        actions=actions,
        rewards=rewards,
        terminations=terminations,
        truncations=truncations,
        infos={},
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="softarm-gym datasets", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--tasks", nargs="+", default=["reach"], choices=sorted(TASKS))
    p.add_argument("--tiers", nargs="+", default=["easy", "medium", "hard"])
    p.add_argument("--realism", nargs="+", default=["ideal", "rig"], choices=["ideal", "rig"])
    p.add_argument("--behaviours", nargs="+", default=list(BEHAVIOURS), choices=BEHAVIOURS)
    p.add_argument("--episodes", type=int, default=50, help="episodes per reach dataset")
    p.add_argument("--path-episodes", type=int, default=10, help="episodes per path dataset (600 steps each)")
    p.add_argument("--noise", type=float, default=0.1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--root", default=None, help="datasets folder (default: Minari's)")
    p.add_argument("--overwrite", action="store_true")
    args = p.parse_args(argv)
    for task in args.tasks:
        for tier_name in args.tiers:
            for realism in args.realism:
                for behaviour in args.behaviours:
                    spec = DatasetSpec(task, tier_name, realism, behaviour)
                    start = time.perf_counter()
                    n = args.episodes if task == "reach" else args.path_episodes
                    data = collect(spec, n, args.noise, args.seed, args.root, args.overwrite)
                    took = time.perf_counter() - start
                    print(f"{spec.id}: {data.total_episodes} episodes, {data.total_steps} steps [{took:.0f} s]")
    return 0
