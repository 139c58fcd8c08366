"""RecurrentPPO (sb3-contrib) from scratch on the env's curvature set-points: PPO with an LSTM, whose state
carries what the episode has shown so far (``MlpLstmPolicy``; the pickle-free file keeps its weights)."""

from softarm_gym.training.learners.sb3 import SB3Learner


class RecurrentPPOLearner(SB3Learner):
    name = "recurrent_ppo"
    algorithm = "recurrent_ppo"
    config_table = "recurrent_ppo"
    summary = "RecurrentPPO from scratch (an LSTM policy; curvature set-points)"
    default_budget = 1_000_000
