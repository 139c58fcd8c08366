"""Behaviour cloning as a learning method: clone the classical controller's noisy-expert Minari dataset of
the tier (made if missing), at a budget counted in dataset episodes."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from softarm_gym.learning import Learner, TrainRequest


def bc_dataset(tier: str, realism: str, episodes: int) -> Any:
    """The noisy-expert reach dataset of a BC cell with exactly ``episodes`` episodes (made, or remade, if needed)."""
    from softarm_gym.offline.datasets import DatasetSpec, collect

    spec = DatasetSpec("reach", tier, realism, "noisy-expert")
    dataset = collect(spec, episodes)
    return dataset if dataset.total_episodes == episodes else collect(spec, episodes, overwrite=True)


class BCLearner(Learner):
    name = "bc"
    summary = "Behaviour cloning of the classical controller's noisy-expert Minari dataset (`softarm-gym bc`)"
    budget_unit = "dataset episodes"
    default_budget = 200
    calibrates = True  # scored on the env its data came from, which the classical controller set to calibrate

    def train(self, request: TrainRequest) -> Path:
        from softarm_gym.offline.bc import train_bc
        from softarm_gym.offline.datasets import open_dataset

        dataset = bc_dataset(request.tier, request.realism, request.budget)
        shutil.rmtree(request.run_dir, ignore_errors=True)
        return train_bc(open_dataset(dataset.spec.dataset_id), request.run_dir, seed=request.seed)

    def policy(self, env: Any, run_dir: Path, name: str) -> Any:
        from softarm_gym.policies.learned import LearnedPolicy

        return LearnedPolicy(env, run_dir, name)
