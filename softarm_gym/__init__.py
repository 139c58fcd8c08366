"""softarm-gym: Gymnasium environments, MuJoCo model and classical baseline for the
six-segment planar soft arm of Marchese, Komorowski, Onal and Rus (ICRA 2014).

Importing the package registers the environments::

    import gymnasium as gym
    import softarm_gym  # noqa: F401
    env = gym.make("SoftArm-Reach-v0")
    envs = gym.make_vec("SoftArm-Reach-v0", num_envs=8)  # native vector env

``gym.make("softarm_gym:SoftArm-Reach-v0")`` imports and registers in one go.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

ENV_IDS = ("SoftArm-Curvature-v0", "SoftArm-Reach-v0", "SoftArm-PathTrack-v0")
RIG_ENV_IDS = ("SoftArm-Curvature-Rig-v0", "SoftArm-Reach-Rig-v0", "SoftArm-PathTrack-Rig-v0")
"""The same envs with ``realism="rig"``: the real arm's non-idealities, a new rig instance every reset."""

_ENTRY_POINTS = {
    "SoftArm-Curvature-v0": ("CurvatureEnv", 360),
    "SoftArm-Reach-v0": ("ReachEnv", 120),
    "SoftArm-PathTrack-v0": ("PathTrackEnv", 600),
}

# gym.make(id) gives the single env; gym.make_vec(id, num_envs=N) the native vector env
# (softarm_gym.vector: N arms, their physics in one mujoco.rollout call on a thread pool).
for _id, (_name, _steps) in _ENTRY_POINTS.items():
    for _variant, _kwargs in ((_id, {}), (_id.replace("-v0", "-Rig-v0"), {"realism": "rig"})):
        if _variant not in registry:
            register(id=_variant, entry_point=f"softarm_gym.envs:{_name}", max_episode_steps=_steps,
                     vector_entry_point=f"softarm_gym.vector:{_name.replace('Env', 'VectorEnv')}", kwargs=_kwargs)

__all__ = ["ENV_IDS", "RIG_ENV_IDS", "__version__"]
