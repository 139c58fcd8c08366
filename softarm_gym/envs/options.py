"""The env's scalar options and their defaults, checked in one place (:class:`EnvOptions`); the arm's
realism is :class:`~softarm_gym.realism.ArmSource`, the control stack's
:class:`~softarm_gym.control.stack.StackOptions`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from softarm_gym.envs.actions import MAPPINGS
from softarm_gym.params import MAX_CURVATURE

__all__ = ["CONTROL_MODES", "RENDER_MODES", "MAX_FRAME", "EnvOptions", "reward_weights"]

CONTROL_MODES = tuple(MAPPINGS)
"""``curvature``, ``piston``, ``voltage``: the action mappings of :mod:`softarm_gym.envs.actions`."""
RENDER_MODES = ("rgb_array", "human")
MAX_FRAME = 640
"""px: the scene's offscreen framebuffer (assets/scene.xml)."""
MAX_CONTROL_PERIOD = 1.0
"""s: the longest control period (20 of the paper's); a longer one makes one step a long simulation."""


def _number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


@dataclass(frozen=True)
class EnvOptions:
    """The env's scalar options, as one group (the env's ``options=``; each is also a keyword of the env and of
    ``gym.make``). The defaults here are the env's; validated on construction, every error naming its argument."""

    control_mode: str | None = None
    """``"curvature"``, ``"piston"`` or ``"voltage"``; None: the task's default."""
    control_period: float = 0.05
    curvature_limit: float = 35.0
    privileged_obs: bool = False
    error_integral: bool = False
    """Append the time integral of the task's tracking error since the reset (its ``error_features``: m s and
    rad s for a pose), a memory for policies that are otherwise stateless."""
    error_integral_leak: float = 0.0
    """1/s: the integral forgets at this rate (``dI/dt = e - leak I``; 0: a pure integral), so that an early
    transient does not stay in it."""
    divergence_penalty: float = 100.0
    render_mode: str | None = None
    width: int = 512
    height: int = 256

    def __post_init__(self) -> None:
        if self.control_mode is not None and self.control_mode not in CONTROL_MODES:
            raise ValueError(f"control_mode must be one of {CONTROL_MODES}, got {self.control_mode!r}")
        if not (_number(self.control_period) and 0 < self.control_period <= MAX_CONTROL_PERIOD):
            raise ValueError(
                f"control_period must be a number of seconds in (0, {MAX_CONTROL_PERIOD}], got {self.control_period!r}"
            )
        if not (_number(self.curvature_limit) and 0 < self.curvature_limit <= MAX_CURVATURE):
            raise ValueError(f"curvature_limit must be in (0, {MAX_CURVATURE}] 1/m, got {self.curvature_limit!r}")
        if not isinstance(self.privileged_obs, bool):
            raise TypeError(f"privileged_obs must be True or False, got {self.privileged_obs!r}")
        if not isinstance(self.error_integral, bool):
            raise TypeError(f"error_integral must be True or False, got {self.error_integral!r}")
        if not (_number(self.error_integral_leak) and 0 <= self.error_integral_leak <= 1 / self.control_period):
            raise ValueError(
                f"error_integral_leak must be a rate in [0, 1/control_period] 1/s, got {self.error_integral_leak!r}"
            )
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
