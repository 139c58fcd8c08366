"""rl-baselines3-zoo hyperparameters for the softarm ids, read from the package's TOML configs (one source).

    python -m rl_zoo3.train --algo ppo --env SoftArm-Reach-Medium-v1 --gym-packages softarm_gym \\
        --conf-file softarm_gym.training.zoo.ppo
    python -m rl_zoo3.train --algo sac --env SoftArm-Reach-Medium-Rig-v1 --gym-packages softarm_gym \\
        --conf-file softarm_gym.training.zoo.sac

The zoo reads its own ``hyperparams/<algo>.yml`` unless ``--conf-file`` names another: here a
Python module whose ``hyperparams`` dict has an entry per registered softarm id (the zoo's
"python package" form). Each entry is the ``[ppo]`` or ``[sac]`` table of the id's config
(``softarm_gym/training/configs``) in the zoo's words: ``n_timesteps``, ``policy``,
``normalize`` (observations always; rewards for PPO only, as ``softarm-gym train`` does),
``env_kwargs``; the goal ids (``SoftArm-ReachGoal-*``) get ``MultiInputPolicy`` and their config's
hindsight replay (``HerReplayBuffer``)::

    python -m rl_zoo3.train --algo sac --env SoftArm-ReachGoal-Easy-v1 --gym-packages softarm_gym \\
        --conf-file softarm_gym.training.zoo.sac

Residual training has no zoo form (it needs the package's residual wrapper):
use ``softarm-gym train --residual``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["hyperparams_for"]

_DROP = ("residual_overrides", "residual", "workers", "env_kwargs", "total_timesteps")


def hyperparams_for(algo: str) -> dict[str, dict[str, Any]]:
    """The zoo's ``hyperparams`` dict of ``algo`` (``"ppo"`` or ``"sac"``) for every softarm id with a config."""
    from gymnasium.envs.registration import registry

    import softarm_gym  # noqa: F401  (registers the ids)
    from softarm_gym.training.runs import MissingTable, load_config

    out: dict[str, dict[str, Any]] = {}
    for env_id in sorted(k for k in registry if k.startswith("SoftArm-")):
        try:
            table = load_config(env_id, algo)
        except (FileNotFoundError, MissingTable):
            continue
        her = table.get("replay_buffer_class") == "HerReplayBuffer"  # a goal env: Dict observations
        entry: dict[str, Any] = {
            "policy": "MultiInputPolicy" if her else "MlpPolicy",
            "n_timesteps": int(table["total_timesteps"]),
            "normalize": str({"norm_obs": True, "norm_reward": algo == "ppo"}),
            "env_kwargs": dict(table.get("env_kwargs", {})),
        }
        entry.update({k: v for k, v in table.items() if k not in _DROP})
        out[env_id] = entry
    return out
