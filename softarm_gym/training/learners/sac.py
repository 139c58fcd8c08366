"""SAC from scratch on the env's curvature set-points."""

from softarm_gym.training.learners.sb3 import SB3Learner


class SACLearner(SB3Learner):
    name = "sac"
    algorithm = "sac"
    config_table = "sac"
    summary = "SAC from scratch (curvature set-points)"
    default_budget = 300_000
