"""PPO from scratch on the env's curvature set-points."""

from softarm_gym.training.learners.sb3 import SB3Learner


class PPOLearner(SB3Learner):
    name = "ppo"
    algorithm = "ppo"
    config_table = "ppo"
    summary = "PPO from scratch (curvature set-points)"
    default_budget = 1_000_000
