"""The model classes ``softarm-gym train --algo`` builds, by name: where each lives, which extra installs
it, and the network family its pickle-free policy file records (:mod:`softarm_gym.policies.format`).

====================  ==============================  =========  ==============================================
``--algo``            class                           extra      policy file
====================  ==============================  =========  ==============================================
``ppo``               ``stable_baselines3.PPO``       train      SB3's PPO ``MlpPolicy``
``sac``               ``stable_baselines3.SAC``       train      SB3's SAC ``MlpPolicy``
``sac_jax``           ``sbx.SAC`` (JAX)               jax        the same SAC layout (:func:`export_view`)
``recurrent_ppo``     ``sb3_contrib.RecurrentPPO``    train      sb3-contrib's ``MlpLstmPolicy`` (an LSTM)
====================  ==============================  =========  ==============================================

``sac_jax`` is SAC as SB3 defines it, its update compiled by JAX: every gradient step of a ``train()``
call runs in one compiled loop, where SB3's torch SAC pays 3-4 ms of Python and op dispatch per step on
these small networks (``softarm-gym speed --training``; docs/performance.md).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

from softarm_gym._extras import require

__all__ = ["Algorithm", "ALGORITHMS", "algorithm", "export_view"]


@dataclass(frozen=True)
class Algorithm:
    """One model class of ``softarm-gym train``."""

    name: str
    entry: str
    """``"module:Class"``."""
    extra: str
    """The extra that installs it (named when it is missing)."""
    network: str
    """The policy file's network family: ``"ppo"``, ``"sac"`` or ``"recurrent_ppo"``."""
    off_policy: bool
    policy: str = "MlpPolicy"
    """The SB3 policy alias the model is built with."""

    def model_class(self) -> Any:
        module, _, attr = self.entry.partition(":")
        require(module, self.extra)
        return getattr(importlib.import_module(module), attr)


ALGORITHMS: dict[str, Algorithm] = {
    a.name: a
    for a in (
        Algorithm("ppo", "stable_baselines3:PPO", "train", "ppo", off_policy=False),
        Algorithm("sac", "stable_baselines3:SAC", "train", "sac", off_policy=True),
        Algorithm("sac_jax", "sbx:SAC", "jax", "sac", off_policy=True),
        Algorithm("recurrent_ppo", "sb3_contrib:RecurrentPPO", "train", "recurrent_ppo", False, "MlpLstmPolicy"),
    )
}


def algorithm(name: str) -> Algorithm:
    if name not in ALGORITHMS:
        raise ValueError(f"algo must be one of {tuple(ALGORITHMS)}, got {name!r}")
    return ALGORITHMS[name]


def export_view(model: Any) -> tuple[Any, str]:
    """``model`` as :func:`~softarm_gym.policies.format.export_policy` reads it, with its network family:
    an SB3 model as it is, an ``sbx`` SAC as SB3's SAC ``MlpPolicy`` holding the same weights (flax
    ``Dense`` kernels are SB3's ``Linear`` weights transposed), so that one file format and one loader
    serve both."""
    policy: Any = getattr(model, "policy", None)
    if not hasattr(policy, "actor_state"):
        return model, type(model).__name__.lower()
    import numpy as np
    import torch
    from stable_baselines3.sac.policies import MlpPolicy

    kwargs = dict(model.policy_kwargs)
    if kwargs.get("use_sde") or kwargs.get("layer_norm") or kwargs.get("dropout_rate"):
        raise ValueError("only a plain sbx SAC (no gSDE, layer norm or dropout) has SB3's network")
    kwargs.pop("use_sde", None)
    sb3 = MlpPolicy(model.observation_space, model.action_space, lambda _: 0.0, **kwargs)
    state: dict[str, Any] = {}
    actor = policy.actor_state.params["params"]
    hidden = len(actor) - 2  # the trunk's Dense layers, then the mean and log-std heads
    for i in range(hidden):
        _put(state, f"actor.latent_pi.{2 * i}", actor[f"Dense_{i}"])
    _put(state, "actor.mu", actor[f"Dense_{hidden}"])
    _put(state, "actor.log_std", actor[f"Dense_{hidden + 1}"])
    for prefix, params in (("critic", policy.qf_state.params), ("critic_target", policy.qf_state.target_params)):
        critics = params["params"]["VmapContinuousCritic_0"]
        for q in range(sb3.critic.n_critics):
            for j in range(len(critics)):
                layer = {k: np.asarray(v)[q] for k, v in critics[f"Dense_{j}"].items()}
                _put(state, f"{prefix}.qf{q}.{2 * j}", layer)
    sb3.load_state_dict({k: torch.as_tensor(v) for k, v in state.items()}, strict=True)
    view = SimpleNamespace(
        policy=sb3, policy_kwargs=kwargs, observation_space=model.observation_space, action_space=model.action_space
    )
    return view, "sac"


def _put(state: dict[str, Any], name: str, dense: Any) -> None:
    import numpy as np

    # copies (np.array): jax's arrays are read-only, and torch wants tensors it may write
    state[f"{name}.weight"] = np.array(np.asarray(dense["kernel"]).T, dtype=np.float32, order="C")
    state[f"{name}.bias"] = np.array(dense["bias"], dtype=np.float32)
