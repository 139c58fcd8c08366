"""PPO learning a bounded correction to the self-calibrated classical controller's set-points; on the
rig-grade model it trains on a pool of rig instances, each calibrated once, as a lab with several arms."""

from __future__ import annotations

from softarm_gym.learning import TrainRequest
from softarm_gym.training.learners.sb3 import SB3Learner

RESIDUAL_SCALE = 0.2
"""The correction's bound, as a fraction of the action range."""
RIG_POOL = 8
"""Rig instances a rig-grade run draws from."""


class ResidualPPOLearner(SB3Learner):
    name = "residual_ppo"
    algorithm = "ppo"
    config_table = "ppo"
    summary = (
        f"A **residual** policy: PPO learned corrections (at most {RESIDUAL_SCALE} of the action range) on top of "
        "the self-calibrated classical controller's curvature set-points (`softarm_gym.control.residual.Residual`)"
    )
    default_budget = 300_000
    calibrates = True

    def arguments(self) -> list[str]:
        return ["--residual", str(RESIDUAL_SCALE)]

    def extra_arguments(self, request: TrainRequest) -> list[str]:
        argv = self.arguments()
        if request.realism == "rig":
            argv += ["--hp", f'env_kwargs={{control_mode = "curvature", rig_pool = {RIG_POOL}}}']
        return argv
