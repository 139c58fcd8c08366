"""``residual_memory_ppo_20s`` with an LSTM: the same residual on the tuned classical stack (the same observation,
leaky error integral included, gate, reward, 20 s episodes and arm pools), learned by RecurrentPPO, so that the
correction may also act on what the episode has shown so far (how the arm has answered its set-points), which
a fixed-leak integral of the error cannot hold."""

from __future__ import annotations

from softarm_gym.training.learners.residual_memory_ppo import IDEAL_ARMS
from softarm_gym.training.learners.residual_memory_ppo_20s import ResidualMemoryPPO20sLearner
from softarm_gym.training.learners.residual_ppo import RESIDUAL_SCALE, RIG_POOL


class ResidualLSTMPPOLearner(ResidualMemoryPPO20sLearner):
    name = "residual_lstm_ppo"
    algorithm = "recurrent_ppo"
    config_table = "recurrent_ppo"
    summary = (
        f"A **recurrent residual**: RecurrentPPO (an LSTM of 64) learned corrections (at most {RESIDUAL_SCALE} of "
        f"the action range, fading below 2 cm of error) to the tuned classical stack's set-points, seeing what "
        f"`residual_memory_ppo_20s` sees (the leaky error integral too) on 20 s episodes; rig-grade runs train on "
        f"{RIG_POOL} rig instances and {IDEAL_ARMS} ideal arms"
    )
