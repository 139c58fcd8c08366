"""The real rig: jrk serial protocol, bus, marker sources, calibration, rig backend, emulator.

Needs the ``hardware`` extra (pyserial): ``pip install "softarm-gym[hardware]"``.
See docs/hardware.md for wiring, jrk settings, calibration and the bring-up checklist.
"""

from softarm_gym.hardware.calibration import Calibration, calibrate
from softarm_gym.hardware.rig import RigBackend, RigConfig, RigFault, make_rig_env

__all__ = ["Calibration", "calibrate", "RigBackend", "RigConfig", "RigFault", "make_rig_env"]
