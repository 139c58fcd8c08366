"""Learning: Stable-Baselines3 glue (vector env, residual learning), run directories,
hyperparameter configs (package data), and the training and sweep commands. Needs the
``train`` extra; names load on first use."""

from __future__ import annotations

import importlib
from typing import Any

from softarm_gym import _compat

__all__ = ["load_config"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("softarm_gym.training.runs"), name)
    return _compat.moved_name(__name__, name)
