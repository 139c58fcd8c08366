"""The package's Stable-Baselines3 learners, one file each (registered in :mod:`softarm_gym.learning`):
``ppo`` and ``sac`` from scratch, ``residual_ppo`` on top of the classical controller. They all train
through ``softarm-gym train`` (:mod:`softarm_gym.training.train`) and save the pickle-free format."""
