"""Gymnasium envs: the env core (backend + task + control stack), the registered task envs,
their registration, the native vector env, wrappers, rendering and rerun recording.

The env classes load on first use, so that ``import softarm_gym`` (which registers the
ids through :mod:`softarm_gym.envs.registration`) stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["SoftArmEnv", "CurvatureEnv", "ReachEnv", "PathTrackEnv", "CONTROL_MODES", "SEGMENT_CONTROLS"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("softarm_gym.envs.core"), name)
    raise AttributeError(f"module 'softarm_gym.envs' has no attribute {name!r}")
