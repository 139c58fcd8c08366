"""softarm-gym: Gymnasium environments, MuJoCo model and classical baseline for the
six-segment planar soft arm of Marchese, Komorowski, Onal and Rus (ICRA 2014).

Importing the package registers the environments::

    import gymnasium as gym
    import softarm_gym  # noqa: F401
    env = gym.make("SoftArm-Reach-v0")
    envs = gym.make_vec("SoftArm-Reach-v0", num_envs=8)  # native vector env

``gym.make("softarm_gym:SoftArm-Reach-v0")`` imports and registers in one go.
"""

from __future__ import annotations

import importlib
from typing import Any

from gymnasium.envs.registration import registry

from softarm_gym import _compat, _gl  # noqa: F401 (_gl: a headless GL backend before mujoco loads)
from softarm_gym.envs.registration import register_task

__version__ = "0.1.0"

ENV_IDS = ("SoftArm-Curvature-v0", "SoftArm-Reach-v0", "SoftArm-PathTrack-v0")
RIG_ENV_IDS = ("SoftArm-Curvature-Rig-v0", "SoftArm-Reach-Rig-v0", "SoftArm-PathTrack-Rig-v0")
"""The same envs with ``realism="rig"``: the real arm's non-idealities, a new rig instance every reset."""
TIERS = ("easy", "medium", "hard")
TIERED_ENV_IDS = tuple(
    f"SoftArm-{task}-{tier.title()}-v1" for task in ("Reach", "PathTrack", "ReachGoal") for tier in TIERS
)
"""The difficulty tiers (softarm_gym.tasks.tiers), the ids to cite; each also has a ``-Rig-v1`` twin."""

# gym.make(id) gives the single env; gym.make_vec(id, num_envs=N) the native vector env
# (softarm_gym.envs.vector: N arms, their physics in one mujoco.rollout call on a thread pool).
# Strings, so that the envs' modules load on first use.
for _id, _task, _env in (
    ("SoftArm-Curvature-v0", "softarm_gym.tasks.curvature:CurvatureTask", "softarm_gym.envs.core:CurvatureEnv"),
    ("SoftArm-Reach-v0", "softarm_gym.tasks.reach:ReachTask", "softarm_gym.envs.core:ReachEnv"),
    ("SoftArm-PathTrack-v0", "softarm_gym.tasks.path:PathTask", "softarm_gym.envs.core:PathTrackEnv"),
):
    if _id not in registry:
        register_task(_id, _task, env_class=_env)
for _tier in TIERS:
    for _name, _task, _env in (
        ("Reach", "softarm_gym.tasks.reach:ReachTask", "softarm_gym.envs.core:ReachEnv"),
        ("PathTrack", "softarm_gym.tasks.path:PathTask", "softarm_gym.envs.core:PathTrackEnv"),
        ("ReachGoal", "softarm_gym.tasks.reach:ReachTask", "softarm_gym.envs.goal:GoalReachEnv"),
    ):
        _id = f"SoftArm-{_name}-{_tier.title()}-v1"
        if _id not in registry:
            _goal = _name == "ReachGoal"  # compute_reward outermost (SB3's check_env, HER): envs.goal.GoalAccess
            _wrappers = ("softarm_gym.envs.goal:GoalAccess",) if _goal else ()
            register_task(_id, _task, env_class=_env, vector=not _goal, wrappers=_wrappers, difficulty=_tier)

_compat.install()

_PUBLIC = {
    # name: module (imported on first use: ``import softarm_gym`` stays light)
    "SoftArmEnv": "envs.core",
    "CurvatureEnv": "envs.core",
    "ReachEnv": "envs.core",
    "PathTrackEnv": "envs.core",
    "SoftArmVectorEnv": "envs.vector",
    "ResidualWrapper": "envs.wrappers",
    "RerunRecorder": "envs.recording",
    "Backend": "backend",
    "Measurement": "backend",
    "BackendFault": "backend",
    "SystemParams": "params",
    "SensorParams": "params",
    "SimBackend": "physics.sim",
    "RigInstance": "realism",
    "RealismRanges": "realism",
    "Task": "tasks.base",
    "ArmState": "tasks.base",
    "ArmGeometry": "tasks.base",
    "ClassicalPolicy": "control.classical",
    "RandomPolicy": "control.classical",
    "IKSettings": "control.classical",
    "ArmCalibration": "control.calibration",
    "calibrate": "control.calibration",
    "run_suite": "evaluation.suite",
    "classical_spec": "evaluation.suite",
    "random_spec": "evaluation.suite",
    "target_pose": "evaluation.suite",
    "PolicySpec": "evaluation.suite",
    "BenchmarkResult": "evaluation.suite",
    "learned_spec": "evaluation.suite",
    "LearnedPolicy": "policies.learned",
    "SHIPPED_POLICY": "policies.learned",
    "make_rig_env": "envs.rig",
    "Goal": "tasks.base",
    "GoalReachEnv": "envs.goal",
    "Tier": "tasks.tiers",
}


def __getattr__(name: str) -> Any:
    if name in _PUBLIC:
        value = getattr(importlib.import_module(f"softarm_gym.{_PUBLIC[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'softarm_gym' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_PUBLIC])


__all__ = ["ENV_IDS", "RIG_ENV_IDS", "TIERS", "TIERED_ENV_IDS", "__version__", "register_task", *_PUBLIC]
