"""Learned policies: the pickle-free file format (:mod:`~softarm_gym.policies.format`), and
:class:`~softarm_gym.policies.learned.LearnedPolicy`, which runs one as a benchmark policy. The policies the
package ships are this folder's data (``reach_residual_rig/``, its README the model card).

Loading needs torch and Stable-Baselines3 (the ``train`` extra); names load on first use."""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["SHIPPED_POLICY", "LearnedPolicy", "ModelMismatch", "check_model_matches"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("softarm_gym.policies.learned"), name)
    raise AttributeError(f"module 'softarm_gym.policies' has no attribute {name!r}")
