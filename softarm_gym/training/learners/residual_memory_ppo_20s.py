"""``residual_memory_ppo`` trained on 20 s reach episodes with a 2 cm gate.

Chosen on the classical tuning's training arms (``python train/residual_variants.py --only episode20s
episode20s_gate20``; docs/leaderboard.md has the figures):

* 400-step episodes (20 s): the second half of every episode is an arm that has had 10 s to settle, where 10 s
  episodes had none, and ``residual_memory_ppo`` settled slower than the tuned stack (it lost the 10th second);
* a 2 cm gate (the correction fades in proportion below 2 cm of error instead of 1 cm).

At 1M env steps (seed 0, the shipped policy) it had 1 of the 40 tuning cases more than 0.3 cm behind the
classical controller at the 10th second, where ``residual_memory_ppo`` (1M, seed 0: the policy shipped before) had 7.
"""

from __future__ import annotations

from softarm_gym.training.learners.residual_memory_ppo import IDEAL_ARMS, ResidualMemoryPPOLearner
from softarm_gym.training.learners.residual_ppo import RESIDUAL_SCALE, RIG_POOL


class ResidualMemoryPPO20sLearner(ResidualMemoryPPOLearner):
    name = "residual_memory_ppo_20s"
    gate_m = 0.02
    episode_steps = 400
    summary = (
        f"A **residual with memory**, trained on 20 s episodes: PPO learned corrections (at most {RESIDUAL_SCALE} "
        f"of the action range, fading below 2 cm of error) to the tuned classical stack's set-points, seeing a "
        f"leaky integral of the tip's pose error (`error_integral`); rig-grade runs train on {RIG_POOL} rig "
        f"instances and {IDEAL_ARMS} ideal arms"
    )
