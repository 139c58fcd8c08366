"""Residual PPO with a memory, on the strongest classical stack: the correction also sees a leaky integral of
the tip's pose error, fades at the target, and a rig-grade run trains on rig instances and ideal arms together.

What each choice is for (chosen on the classical tuning's training arms, ``headline --splits tuning
tuning_ideal``; docs/leaderboard.md has the figures):

* the classical half is the tuned stack (``segment_control="tuned"``, what ``ClassicalPolicy(env)`` runs), not
  the env's default stack: the correction starts from the strongest classical controller;
* the env's ``error_integral`` with ``error_integral_leak`` 0.5 1/s: the residual sees what the error has been
  over the last 2 s (a stateless residual sees only the error now); a pure integral keeps the first
  second's transient in it and cost 0.1-0.2 cm at the 10th second;
* a gate of 1 cm (:mod:`softarm_gym.control.residual`): the correction fades below 1 cm of error, so the
  network's small offsets cannot hold the arm off the target (0.26 cm on the ideal arm without it, 0.04 with);
* a precision reward term (``reward_precision_weight``: -log(1 + error / 1 mm)), which still pays near the target;
* 200-step episodes (10 s: the scoring's later window is trained on too) on 8 rig instances and 4 ideal arms;
  a path-tracking run keeps its task's own episodes (a path lasts 30 s).
"""

from __future__ import annotations

from typing import ClassVar

from softarm_gym.envs.registration import EnvId
from softarm_gym.learning import TrainRequest
from softarm_gym.training.learners.residual_ppo import RESIDUAL_SCALE, RIG_POOL, ResidualPPOLearner

GATE_M = 0.01
"""m: below this position error the correction fades in proportion (``Residual``'s gate)."""
LEAK = 0.5
"""1/s: the error integral's leak (its memory: about 2 s)."""
PRECISION_WEIGHT = 1.0
"""The weight of the precision reward term."""
IDEAL_ARMS = 4
"""Ideal arms added to a rig-grade run's pool of ``RIG_POOL`` rig instances: a third of its episodes."""
EPISODE_STEPS = 200
"""Training episode length, control periods (10 s: the scoring's later window)."""


class ResidualMemoryPPOLearner(ResidualPPOLearner):
    name = "residual_memory_ppo"
    summary = (
        f"A **residual with memory**: PPO learned corrections (at most {RESIDUAL_SCALE} of the action range, fading "
        f"below {100 * GATE_M:.0f} cm of error) to the tuned classical stack's set-points, seeing a leaky integral "
        f"of the tip's pose error (`error_integral`); rig-grade runs train on {RIG_POOL} rig instances and "
        f"{IDEAL_ARMS} ideal arms"
    )
    default_budget = 1_000_000
    gate_m: ClassVar[float] = GATE_M
    """m: the correction's gate (``residual_gate``)."""
    episode_steps: ClassVar[int] = EPISODE_STEPS
    """A reach run's training episode length, control periods (a path run keeps its task's own)."""

    def env_kwargs(self, request: TrainRequest | None = None) -> str:
        """The run's env kwargs as a TOML inline table (the pool only for a rig-grade request, the episode length
        only for a reach)."""
        kwargs = (
            f'control_mode = "curvature", segment_control = "tuned", error_integral = true, '
            f"error_integral_leak = {LEAK}, reward_precision_weight = {PRECISION_WEIGHT}"
        )
        if request is None or EnvId.parse(request.env_id).task.endswith("-Reach"):
            kwargs += f", max_episode_steps = {self.episode_steps}"
        if request is not None and request.realism == "rig":
            kwargs += f", rig_pool = {RIG_POOL}, rig_pool_ideal = {IDEAL_ARMS}"
        return f"env_kwargs={{{kwargs}}}"

    def arguments(self, request: TrainRequest | None = None) -> list[str]:
        gate = f"residual_gate={self.gate_m}"
        return ["--residual", str(RESIDUAL_SCALE), "--hp", gate, "--hp", self.env_kwargs(request)]

    def extra_arguments(self, request: TrainRequest) -> list[str]:
        return self.arguments(request)
