"""Rig calibration: jrk counts <-> piston millimetres, device numbers, mocap frame -> arm frame.

File format: JSON, e.g. ``rig.json``::

    {"devices": [11, 12, ...],             # jrk device number of each cylinder (cylinder order)
     "counts_at_rest": [102.0, ...],       # feedback counts with the piston at x = 0 (its stop)
     "counts_per_mm": [79.1, ...],         # feedback counts per mm of piston travel
     "stroke_mm": 50.0,                    # usable stroke, mm (targets are clamped to it)
     "mocap_to_arm": {"angle": 0.0, "offset": [0.0, 0.0]},   # arm = R(angle) @ mocap + offset
     "baudrate": 115200, "crc": false}

The jrk's own target uses the same counts as its feedback (its feedback mode is
the actuator potentiometer), so one linear map per actuator covers both.
:func:`calibrate_rig` measures all of it on a rig or the emulator.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from softarm_gym._files import load_json

__all__ = ["Calibration", "calibrate_rig", "BAUDRATE_RANGE", "MAX_MOCAP_OFFSET"]

BAUDRATE_RANGE = (300, 115_200)
"""bps: the rates a jrk 21v3's TTL serial port runs at (Pololu jrk user's guide, serial settings)."""
MAX_MOCAP_OFFSET = 10.0
"""m: no mocap volume is larger (the marker source refuses coordinates beyond it too)."""


@dataclass
class Calibration:
    devices: list[int]
    counts_at_rest: list[float]
    counts_per_mm: list[float]
    stroke_mm: float = 50.0
    mocap_to_arm: dict = field(default_factory=lambda: {"angle": 0.0, "offset": [0.0, 0.0]})
    baudrate: int = 115200
    crc: bool = False

    def __post_init__(self) -> None:
        def number(name: str, value, positive: bool = False) -> None:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            if not ok or (positive and value <= 0):
                kind = "a positive finite number" if positive else "a finite number"
                raise ValueError(f"calibration field {name} must be {kind}, got {value!r}")

        for name in ("devices", "counts_at_rest", "counts_per_mm"):
            if not isinstance(getattr(self, name), list):
                raise ValueError(f"calibration field {name} must be a list, got {getattr(self, name)!r}")
        n = len(self.devices)
        if n == 0 or len(self.counts_at_rest) != n or len(self.counts_per_mm) != n:
            raise ValueError(
                "calibration fields devices, counts_at_rest and counts_per_mm need the same, non-zero length"
            )
        for d in self.devices:
            if not (isinstance(d, int) and not isinstance(d, bool) and 0 <= d <= 127):
                raise ValueError(f"calibration field devices must hold ints in 0..127, got {d!r}")
        if len(set(self.devices)) != n:
            raise ValueError(f"calibration field devices must be distinct, got {self.devices}")
        for i, (c, g) in enumerate(zip(self.counts_at_rest, self.counts_per_mm, strict=True)):
            number(f"counts_at_rest[{i}]", c)
            number(f"counts_per_mm[{i}]", g, positive=True)
        number("stroke_mm", self.stroke_mm, positive=True)
        if not (isinstance(self.mocap_to_arm, dict) and set(self.mocap_to_arm) == {"angle", "offset"}):
            raise ValueError(
                f"calibration field mocap_to_arm must be {{'angle': .., 'offset': [x, y]}}, got {self.mocap_to_arm!r}"
            )
        number("mocap_to_arm.angle", self.mocap_to_arm["angle"])
        offset = self.mocap_to_arm["offset"]
        if not (isinstance(offset, (list, tuple)) and len(offset) == 2):
            raise ValueError(f"calibration field mocap_to_arm.offset must be [x, y], got {offset!r}")
        for v in offset:
            number("mocap_to_arm.offset", v)
            if abs(v) > MAX_MOCAP_OFFSET:
                raise ValueError(
                    f"calibration field mocap_to_arm.offset must be within {MAX_MOCAP_OFFSET} m, got {v!r}"
                )
        low, high = BAUDRATE_RANGE
        if not (
            isinstance(self.baudrate, int) and not isinstance(self.baudrate, bool) and low <= self.baudrate <= high
        ):
            raise ValueError(f"calibration field baudrate must be an int in {low}..{high}, got {self.baudrate!r}")
        if not isinstance(self.crc, bool):
            raise ValueError(f"calibration field crc must be true or false, got {self.crc!r}")
        top = [c + g * self.stroke_mm for c, g in zip(self.counts_at_rest, self.counts_per_mm, strict=True)]
        if min(self.counts_at_rest) < 0 or max(top) > 4095:
            raise ValueError(
                "calibration fields counts_at_rest, counts_per_mm and stroke_mm must map the stroke "
                "into the jrk's 0..4095 counts"
            )

    # ----------------------------------------------------------- mapping
    def counts(self, position_m: np.ndarray) -> np.ndarray:
        """Piston positions (m, clamped to the stroke) -> integer jrk targets."""
        mm = np.clip(np.asarray(position_m, dtype=float) * 1e3, 0.0, self.stroke_mm)
        return np.rint(np.asarray(self.counts_at_rest) + np.asarray(self.counts_per_mm) * mm).astype(int)

    def position(self, counts: np.ndarray) -> np.ndarray:
        """jrk feedback counts -> piston positions, m."""
        return (np.asarray(counts, dtype=float) - self.counts_at_rest) / np.asarray(self.counts_per_mm) * 1e-3

    def count_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest target each actuator may ever be sent (the calibrated stroke)."""
        return self.counts(np.zeros(len(self.devices))), self.counts(np.full(len(self.devices), self.stroke_mm * 1e-3))

    def to_arm(self, markers: np.ndarray) -> np.ndarray:
        """(m, 2) mocap-frame positions -> arm frame."""
        a = self.mocap_to_arm["angle"]
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        return np.asarray(markers) @ R.T + np.asarray(self.mocap_to_arm["offset"])

    # ----------------------------------------------------------- files
    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=2))

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        return load_json(path, "calibration file", lambda data: cls(**data))


def _settle_all(bus, target: int, timeout: float = 6.0, tolerance: int = 2) -> np.ndarray:
    """Command ``target`` to every jrk and wait until no feedback moves; returns the feedbacks."""
    bus.set_targets([target] * len(bus.devices))
    last, still, deadline = None, 0, time.monotonic() + timeout
    while time.monotonic() < deadline:
        time.sleep(0.05)
        fb = np.array([bus.feedback(i) for i in range(len(bus.devices))])
        still = still + 1 if last is not None and np.all(np.abs(fb - last) <= tolerance) else 0
        last = fb
        if still >= 4:
            break
    assert last is not None  # the loop ran at least once (timeout > 0)
    return last


def calibrate_rig(bus, markers, stroke_mm: float = 50.0, base_angle: float = math.pi / 2) -> Calibration:
    """Measure a rig (or the emulator): stroke endpoints, feedback scaling, marker frame.

    All actuators are driven against their two hard stops together (targets 0
    and 4095: each jrk saturates at its stop; with both cylinders of a segment
    at the same stroke the arm stays straight), and the settled feedback there
    gives each actuator's counts at 0 and at ``stroke_mm``. Back at rest the arm
    is straight: the base marker gives the offset and the base-to-tip direction
    the rotation (the arm points along ``base_angle``). ``bus`` is a
    :class:`~softarm_gym.hardware.bus.JrkBus`, ``markers`` a marker source.
    """
    low = _settle_all(bus, 0)
    high = _settle_all(bus, 4095)
    _settle_all(bus, 0)
    bus.motor_off_all()
    frames = []
    for _ in range(10):
        time.sleep(0.06)
        frames.append(markers.latest(timeout=1.0).markers)
    m = np.nanmean(np.array(frames), axis=0)
    direction = m[-1] - m[0]
    angle = base_angle - math.atan2(direction[1], direction[0])
    R = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    offset = -(R @ m[0])
    return Calibration(
        devices=list(bus.devices),
        counts_at_rest=low.astype(float).tolist(),
        counts_per_mm=((high - low) / stroke_mm).tolist(),
        stroke_mm=stroke_mm,
        mocap_to_arm={"angle": angle, "offset": offset.tolist()},
        crc=bus.crc,
    )


def __getattr__(name: str) -> object:
    from softarm_gym import _compat  # calibrate is calibrate_rig (control.calibration.calibrate is the static map)

    return _compat.moved_name(__name__, name)
