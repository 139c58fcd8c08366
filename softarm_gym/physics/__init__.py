"""The simulated arm: drive units (motor, jrk PID, cylinder, tube), the MuJoCo model, the
simulator backend, the motion-capture sensor model and the rig's non-idealities."""

from softarm_gym.physics.realism import RealismRanges, RigInstance, draw_instance
from softarm_gym.physics.sim import SimBackend

__all__ = ["SimBackend", "RigInstance", "RealismRanges", "draw_instance"]
