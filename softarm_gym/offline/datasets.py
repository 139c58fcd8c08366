"""Minari datasets of the classical controller: ``softarm-gym datasets``.

    softarm-gym datasets                                   # reach, every tier, ideal and rig-grade
    softarm-gym datasets --tasks reach path --tiers medium --episodes 50 --root ~/.minari/datasets

One dataset per task, tier, model and behaviour, with the id
``softarm/<task>-<tier>[-rig]/<expert|noisy-expert>-v0`` (``minari.load_dataset(id)``):

* ``expert``: the self-calibrated classical controller (:class:`~softarm_gym.control.classical.ClassicalPolicy`)
  on the tier's env, ``SoftArm-Reach-Medium-v1`` or its ``-Rig-v1`` twin (a new rig
  instance, and a new calibration, every episode), made with the options the controller runs it under
  (:data:`RECORDED_KWARGS`: the tuned stack, self-calibrating), so that the dataset's env spec is the env
  as it was used: ``dataset.recover_environment()`` replays an episode's actions to its observations;
* ``noisy-expert``: the same with Gaussian noise of s.d. ``--noise`` (default 0.1, in
  action units: 3.5 1/m of curvature) added to every action and clipped, which visits
  the states near the expert's path that behaviour cloning needs to recover from.

Episode ``i`` of every dataset is seeded ``--seed + i`` (the same targets across tiers and
behaviours). Datasets go to ``--root`` (default: Minari's, ``$MINARI_DATASETS_PATH`` or
``~/.minari/datasets``); an existing id is kept unless ``--overwrite``.
"""

from __future__ import annotations

import json
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from softarm_gym import _progress
from softarm_gym._cli import command_parser
from softarm_gym._extras import require
from softarm_gym._files import read_json_object

__all__ = ["DatasetSpec", "dataset_id", "collect", "open_dataset", "main"]

TASKS = {"reach": "Reach", "path": "PathTrack"}
BEHAVIOURS = ("expert", "noisy-expert")
RECORDED_KWARGS: dict[str, Any] = {"segment_control": "tuned", "calibration": "auto"}
"""The env options the classical controller sets on an env (``ClassicalPolicy(env)``), given at make time so
the dataset's env spec records them."""
AUTHOR_EMAIL = "softarm-gym@users.noreply.github.com"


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


_DATASET_ID = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*(/[A-Za-z0-9_][A-Za-z0-9_.\-]*)*-v\d+")
_MAX_METADATA_BYTES = 1 << 20


def open_dataset(dataset_id: str) -> Any:
    """``minari.load_dataset(dataset_id)`` for a dataset folder that may come from anyone.

    Minari rebuilds a dataset's spaces by ``gym.make`` of the ``env_spec`` in its
    ``data/metadata.json`` when the spaces are missing there, and an env spec names any
    importable callable (``os:system`` included). So the metadata is read first, as JSON
    only, and the dataset is opened only if it carries its own spaces and every env spec
    in it is one of this package's registered ids with that id's own entry point, as
    :func:`collect` writes them. Anything else is a ``ValueError`` naming the file and
    the field; nothing of the dataset runs."""
    require("minari", "offline")
    import minari
    from minari.storage.datasets_root_dir import get_dataset_path

    if not isinstance(dataset_id, str) or not _DATASET_ID.fullmatch(dataset_id) or ".." in dataset_id:
        raise ValueError(f"not a Minari dataset id: {dataset_id!r} (expected namespace/name-v0)")
    metadata_path = get_dataset_path(dataset_id) / "data" / "metadata.json"
    if not metadata_path.is_file():
        raise FileNotFoundError(f"dataset {dataset_id!r} not found: no {metadata_path}")
    metadata = read_json_object(metadata_path, "dataset metadata", _MAX_METADATA_BYTES, allow_nan=True)
    check_dataset_metadata(metadata, metadata_path)
    return minari.load_dataset(dataset_id)


def check_dataset_metadata(metadata: dict[str, Any], path: Path) -> None:
    """The checks of :func:`open_dataset` on a dataset's parsed ``metadata.json``."""
    from gymnasium.envs.registration import registry

    for field in ("observation_space", "action_space"):
        if not isinstance(metadata.get(field), str):
            raise ValueError(f"{path}: {field} is missing (Minari would rebuild it by running the env spec)")
    for field in ("env_spec", "eval_env_spec"):
        text = metadata.get(field)
        if text is None:
            continue
        try:
            spec = json.loads(text) if isinstance(text, str) else None
        except (json.JSONDecodeError, RecursionError):
            spec = None
        if not isinstance(spec, dict):
            raise ValueError(f"{path}: {field} is not an env spec in JSON")
        env_id, entry_point = spec.get("id"), spec.get("entry_point")
        known = registry.get(env_id) if isinstance(env_id, str) and env_id.startswith("SoftArm-") else None
        if known is None or entry_point != known.entry_point:
            raise ValueError(
                f"{path}: {field} names {env_id!r} with entry point {entry_point!r}, which is not a "
                "softarm-gym env: refusing to open a dataset whose env would run code from elsewhere"
            )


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
            return open_dataset(spec.id)
        minari.delete_dataset(spec.id)
    env = gym.make(spec.env_id, **RECORDED_KWARGS)
    policy = ClassicalPolicy(env, calibration="env")
    rng = np.random.default_rng([seed, 1])
    sd = noise if spec.behaviour == "noisy-expert" else 0.0
    with _progress.progress(episodes, spec.id):
        buffers = [_rollout(env, policy, i, seed + i, rng, sd) for i in range(episodes)]
    behaviour = f", action noise s.d. {sd}" if sd else ""
    random_score, expert_score = reference_scores(spec, min(episodes, REFERENCE_EPISODES))
    dataset = minari.create_dataset_from_buffers(
        dataset_id=spec.id,
        buffer=buffers,
        env=env,
        eval_env=env.spec,
        algorithm_name=f"classical (paper Sec. IV-D, self-calibrated){behaviour}",
        author="softarm-gym",
        author_email=AUTHOR_EMAIL,
        code_permalink="softarm_gym/offline/datasets.py",
        ref_min_score=random_score,
        ref_max_score=expert_score,
        requirements=_requirements(),
        description=(
            f"{spec.behaviour} episodes of the classical controller on {spec.env_id}; "
            f"episode i seeded {seed} + i; made with `softarm-gym datasets`."
        ),
        data_format="arrow",  # pyarrow: no HDF5 library needed
    )
    env.close()
    return dataset


REFERENCE_EPISODES = 10
"""Episodes of each reference score (fewer for a smaller dataset: as many as it has)."""
REFERENCE_SEED = 1_000_000
"""Reference scores run their own episodes (seeds from here), apart from the dataset's."""


def reference_scores(spec: DatasetSpec, episodes: int = REFERENCE_EPISODES) -> tuple[float, float]:
    """Mean return of uniform random actions and of the classical controller over the same ``episodes``
    episodes of the dataset's env (Minari's ``ref_min_score`` / ``ref_max_score``)."""
    from softarm_gym.control.classical import ClassicalPolicy, RandomPolicy

    scores = []
    for make_policy in (lambda env: RandomPolicy(env, seed=0), lambda env: ClassicalPolicy(env, calibration="env")):
        env = gym.make(spec.env_id, **RECORDED_KWARGS)
        policy, total = make_policy(env), 0.0
        for i in range(episodes):
            total += _episode_return(env, policy, REFERENCE_SEED + i)
        env.close()
        scores.append(total / episodes)
    return scores[0], scores[1]


def _episode_return(env: gym.Env, policy: Any, seed: int) -> float:
    obs, _ = env.reset(seed=seed)
    policy.reset()
    total, done, start = 0.0, False, True
    while not done:
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        obs, reward, terminated, truncated, _ = env.step(action)
        total, done = total + float(reward), terminated or truncated
    return total


def _requirements() -> list[str]:
    """What recovering the env needs: this package at the version that wrote the dataset."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return [f"softarm-gym=={version('softarm-gym')}"]
    except PackageNotFoundError:
        return ["softarm-gym"]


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
    p = command_parser("softarm-gym datasets", __doc__)
    p.add_argument("--tasks", nargs="+", default=["reach"], choices=sorted(TASKS))
    p.add_argument("--tiers", nargs="+", default=["easy", "medium", "hard"], choices=["easy", "medium", "hard"])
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
