"""SAC from scratch with its update compiled by JAX (``sbx``): the fast off-policy learner."""

from softarm_gym.training.learners.sb3 import SB3Learner


class SACJaxLearner(SB3Learner):
    name = "sac_jax"
    algorithm = "sac_jax"
    config_table = "sac_jax"
    summary = "SAC from scratch (curvature set-points), its update compiled by JAX (sbx-rl), UTD 0.25"
    default_budget = 300_000
