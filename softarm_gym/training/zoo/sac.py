"""rl-zoo sac hyperparameters (``--conf-file softarm_gym.training.zoo.sac``); see :mod:`softarm_gym.training.zoo`."""

from softarm_gym.training.zoo import hyperparams_for

hyperparams = hyperparams_for("sac")
