"""The env's scalar arguments, checked in one place (the defaults are in
:class:`~softarm_gym.envs.core.SoftArmEnv`'s signature, its manual)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from softarm_gym.params import MAX_CURVATURE
from softarm_gym.realism import REALISM_PRESETS

__all__ = ["CONTROL_MODES", "RENDER_MODES", "MAX_FRAME", "EnvOptions", "reward_weights"]

CONTROL_MODES = ("curvature", "piston", "voltage")
RENDER_MODES = ("rgb_array", "human")
MAX_FRAME = 640
"""px: the scene's offscreen framebuffer (assets/scene.xml)."""
MAX_CONTROL_PERIOD = 1.0
"""s: the longest control period (20 of the paper's); a longer one makes one step a long simulation."""


def _number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


@dataclass(frozen=True)
class EnvOptions:
    """Validated on construction; every error names its argument."""

    control_mode: str
    realism: str
    randomize: float
    control_period: float
    curvature_limit: float
    privileged_obs: bool
    divergence_penalty: float
    render_mode: str | None
    width: int
    height: int

    def __post_init__(self) -> None:
        if self.control_mode not in CONTROL_MODES:
            raise ValueError(f"control_mode must be one of {CONTROL_MODES}, got {self.control_mode!r}")
        if self.realism not in REALISM_PRESETS:
            raise ValueError(f"realism must be one of {REALISM_PRESETS}, got {self.realism!r}")
        if not (_number(self.randomize) and 0.0 <= self.randomize <= 1.0):
            raise ValueError(
                f"randomize must be a width in [0, 1] (a fraction of the realism ranges), got {self.randomize!r}"
            )
        if not (_number(self.control_period) and 0 < self.control_period <= MAX_CONTROL_PERIOD):
            raise ValueError(
                f"control_period must be a number of seconds in (0, {MAX_CONTROL_PERIOD}], got {self.control_period!r}"
            )
        if not (_number(self.curvature_limit) and 0 < self.curvature_limit <= MAX_CURVATURE):
            raise ValueError(f"curvature_limit must be in (0, {MAX_CURVATURE}] 1/m, got {self.curvature_limit!r}")
        if not isinstance(self.privileged_obs, bool):
            raise TypeError(f"privileged_obs must be True or False, got {self.privileged_obs!r}")
        if not (_number(self.divergence_penalty) and self.divergence_penalty >= 0):
            raise ValueError(f"divergence_penalty must be a finite number >= 0, got {self.divergence_penalty!r}")
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {list(RENDER_MODES)} or None, got {self.render_mode!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_FRAME:
                raise ValueError(
                    f"{name} must be an int in 1..{MAX_FRAME} pixels (the scene's offscreen framebuffer), got {value!r}"
                )

    @staticmethod
    def default_randomize(randomize: float | None, realism: str) -> float:
        """``randomize`` unless None: then 1 under ``"rig"`` (the whole ranges), 0 under ``"ideal"``."""
        if randomize is None:
            return 1.0 if realism == "rig" else 0.0
        return randomize


def reward_weights(kwargs: dict[str, Any]) -> dict[str, float]:
    """``{"reward_pos_weight": 2.0}`` -> ``{"pos": 2.0}``; anything else is an unexpected keyword."""
    weights = {}
    for key, value in kwargs.items():
        if not (key.startswith("reward_") and key.endswith("_weight")):
            raise TypeError(f"unexpected keyword argument {key!r}")
        if not _number(value):
            raise ValueError(f"{key} must be a finite number, got {value!r}")
        weights[key[len("reward_") : -len("_weight")]] = float(value)
    return weights
