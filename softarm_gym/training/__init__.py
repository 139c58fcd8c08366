"""Learning: Stable-Baselines3 glue (vector env, residual learning), run directories,
hyperparameter configs (package data), the training and sweep commands, and the
pickle-free policy format. Needs the ``train`` extra; names load on first use."""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["SHIPPED_POLICY", "LearnedPolicy", "ModelMismatch", "check_model_matches", "learned_spec", "load_config"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("softarm_gym.training.runs"), name)
    raise AttributeError(f"module 'softarm_gym.training' has no attribute {name!r}")
