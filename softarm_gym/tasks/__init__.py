"""Tasks: targets, reward terms and success, independent of the physics backend."""

from softarm_gym.tasks.base import ArmGeometry, ArmState, Task
from softarm_gym.tasks.curvature import CurvatureTask, CurvatureWeights, SineProfile, fig10_profile, fig11_profile
from softarm_gym.tasks.path import PathTask, PathWeights, PosePath, l_path, random_path
from softarm_gym.tasks.reach import ReachTask, ReachWeights

__all__ = [
    "ArmGeometry",
    "ArmState",
    "Task",
    "ReachTask",
    "ReachWeights",
    "PathTask",
    "PathWeights",
    "PosePath",
    "l_path",
    "random_path",
    "CurvatureTask",
    "CurvatureWeights",
    "SineProfile",
    "fig10_profile",
    "fig11_profile",
]
