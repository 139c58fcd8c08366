"""rl-zoo ppo hyperparameters (``--conf-file softarm_gym.training.zoo.ppo``); see :mod:`softarm_gym.training.zoo`."""

from softarm_gym.training.zoo import hyperparams_for

hyperparams = hyperparams_for("ppo")
