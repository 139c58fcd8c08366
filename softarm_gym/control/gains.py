"""The tuned classical stack's gains: what ``segment_control="tuned"`` runs, read from a validated file.

The file the package ships (``tuned_gains.json`` beside this module) is written by the tuning command
(``python -m softarm_gym.evaluation.tune_classical``), which searches the gains on a seeded pool of
training arms only, and records how it was made in ``provenance``. A gains file is for one arm design
(segments, segment length, stroke); loading checks every field and names the file and the field on error.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from softarm_gym._files import load_json
from softarm_gym.backend import Backend

__all__ = ["ClassicalGains", "DEFAULT_GAINS_FILE", "FORMAT"]

FORMAT = "softarm-gym-classical-gains/1"
DEFAULT_GAINS_FILE = Path(__file__).with_name("tuned_gains.json")


@dataclass(frozen=True)
class ClassicalGains:
    """The tuned stack: the fused estimator's mocap correction and the outer PI (with feedforward)."""

    n_segments: int
    segment_length: float
    """m."""
    stroke: float
    """m."""
    bias_time_constant: float
    """How fast the markers correct the static map's estimate, s (the shipped default stack: 3 s)."""
    settled_band: float
    """The correction learns while the lagged map is within this of its input, 1/m."""
    kp: float
    """Outer PI, m per (1/m)."""
    ki: float
    """Outer PI, m per (1/m) per s."""
    provenance: dict[str, Any] = field(default_factory=dict)
    """How the gains were found: command, training arms, objective, result, package version."""

    def __post_init__(self) -> None:
        if isinstance(self.n_segments, bool) or not isinstance(self.n_segments, int) or self.n_segments < 1:
            raise ValueError(f"n_segments must be a positive int, got {self.n_segments!r}")
        for name in ("segment_length", "stroke", "bias_time_constant", "settled_band", "kp", "ki"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not isinstance(self.provenance, dict):
            raise ValueError(f"provenance must be an object, got {type(self.provenance).__name__}")

    @classmethod
    def load(cls, path: str | Path = DEFAULT_GAINS_FILE) -> ClassicalGains:
        """The gains of a file; ``FileNotFoundError`` or ``ValueError`` naming the file (and the field)."""

        def build(data: dict[str, Any]) -> ClassicalGains:
            if data.pop("format", None) != FORMAT:
                raise ValueError(f"format must be {FORMAT!r}")
            unknown = sorted(set(data) - {f.name for f in fields(cls)})
            if unknown:
                raise ValueError(f"unknown field(s) {unknown}")
            return cls(**data)

        return load_json(path, "classical gains file", build)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps({"format": FORMAT, **asdict(self)}, indent=1) + "\n")

    def check_fits(self, backend: Backend, path: str | Path = "the gains") -> None:
        """Raise ``ValueError`` unless these gains are for an arm like ``backend``'s."""
        mine = (self.n_segments, self.segment_length, self.stroke)
        theirs = (backend.n_segments, backend.segment_length, backend.stroke)
        if mine[0] != theirs[0] or any(
            not math.isclose(a, b, rel_tol=1e-6) for a, b in zip(mine[1:], theirs[1:], strict=True)
        ):
            raise ValueError(
                f"{path} is for {mine[0]} segments of {mine[1]} m and a {mine[2]} m stroke; "
                f"this arm has {theirs[0]} segments of {theirs[1]} m and a {theirs[2]} m stroke"
            )
