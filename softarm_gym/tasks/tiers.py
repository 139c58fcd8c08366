"""Difficulty tiers of the pose tasks (reach, path): success tolerances and the rotation weight that balances them.

========  ===============  ===============  ===================================
tier      position         rotation         rotation reward weight (pos w = 1)
========  ===============  ===============  ===================================
easy      2 cm             not scored       0 (position only)
medium    1 cm             5 deg            2.0
hard      5 mm             3 deg            5/3 (the v0 tolerances)
========  ===============  ===============  ===================================

The rotation weight makes a tier's two tolerances cost the same in the reward:
``w_rot * tol_rot / 10 deg == w_pos * tol_pos / 1 cm`` (the reward counts centimetres
and tens of degrees). v0 weighed 3 deg at 0.15 against 0.5 for 5 mm (SPEC 10), so a
policy could ignore orientation; the tiered ids (``-v1``) use these weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Tier", "TIERS", "tier", "POSITION_SCALE", "ROTATION_SCALE"]

POSITION_SCALE = 0.01
"""m: the position reward term counts centimetres."""
ROTATION_SCALE = math.radians(10.0)
"""rad: the rotation reward term counts tens of degrees."""


@dataclass(frozen=True)
class Tier:
    """Success tolerances of one tier; ``rotation=None`` scores position only."""

    name: str
    position: float
    """Position tolerance, m."""
    rotation: float | None
    """Rotation tolerance, rad, or None (not scored)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.position) and self.position > 0):
            raise ValueError(f"tier {self.name!r}: position tolerance must be > 0 m, got {self.position!r}")
        if self.rotation is not None and not (math.isfinite(self.rotation) and self.rotation > 0):
            raise ValueError(f"tier {self.name!r}: rotation tolerance must be > 0 rad or None, got {self.rotation!r}")

    def rotation_weight(self, position_weight: float = 1.0) -> float:
        """The rotation weight that makes the two tolerances cost the same (0 when rotation is not scored)."""
        if self.rotation is None:
            return 0.0
        return position_weight * (self.position / POSITION_SCALE) / (self.rotation / ROTATION_SCALE)

    def success(self, position_error: float, rotation_error: float) -> bool:
        """Within the tolerances (position in m, |rotation| in rad)."""
        return position_error < self.position and (self.rotation is None or rotation_error < self.rotation)


TIERS: dict[str, Tier] = {
    "easy": Tier("easy", 0.02, None),
    "medium": Tier("medium", 0.01, math.radians(5.0)),
    "hard": Tier("hard", 0.005, math.radians(3.0)),
}


def tier(name: str) -> Tier:
    """The tier called ``name``, with a clear error for any other."""
    if name not in TIERS:
        raise ValueError(f"difficulty must be one of {sorted(TIERS)}, got {name!r}")
    return TIERS[name]
