"""Learning: Stable-Baselines3 glue (vector env, residual learning), run directories,
hyperparameter configs (package data), the training and sweep commands, and the
pickle-free policy format."""

from softarm_gym.training.runs import (
    SHIPPED_POLICY,
    LearnedPolicy,
    ModelMismatch,
    check_model_matches,
    learned_spec,
    load_config,
)

__all__ = ["SHIPPED_POLICY", "LearnedPolicy", "ModelMismatch", "check_model_matches", "learned_spec", "load_config"]
