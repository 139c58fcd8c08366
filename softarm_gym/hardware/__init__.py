"""The real rig: jrk serial protocol, bus, marker sources, calibration and the rig backend. It imports
only the root layer; the env on a rig is :func:`softarm_gym.envs.rig.make_rig_env`, the emulator
:mod:`softarm_gym.emulation`.

Needs the ``hardware`` extra (pyserial): ``pip install "softarm-gym[hardware]"``.
See docs/hardware.md for wiring, jrk settings, calibration and the bring-up checklist.
"""

from softarm_gym.hardware.calibration import Calibration, calibrate_rig
from softarm_gym.hardware.rig import RigBackend, RigConfig, RigFault

__all__ = ["Calibration", "calibrate_rig", "RigBackend", "RigConfig", "RigFault"]


def __getattr__(name: str) -> object:
    from softarm_gym import _compat  # names release 0.1 had here

    return _compat.moved_name(__name__, name)
