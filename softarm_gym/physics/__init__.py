"""The simulated arm: drive units (motor, jrk PID, cylinder, tube), the MuJoCo model, the
simulator backend and the motion-capture sensor model; the rig's non-idealities are
:mod:`softarm_gym.realism` (the bottom layer: envs, sysid and evaluation use them without physics)."""

from softarm_gym.physics.sim import SimBackend
from softarm_gym.realism import RealismRanges, RigInstance, draw_instance

__all__ = ["SimBackend", "RigInstance", "RealismRanges", "draw_instance"]
