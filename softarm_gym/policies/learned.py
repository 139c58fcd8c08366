"""A trained policy as a benchmark policy: find it (run directory, pickle-free files, or a trusted SB3 zip),
check it fits the env, and run it, adding the classical half for residual models."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from softarm_gym._files import read_json_object

__all__ = [
    "SHIPPED_POLICY",
    "POLICY_ENV_KWARGS",
    "LearnedPolicy",
    "ModelMismatch",
    "check_model_matches",
    "check_env_options",
    "find_model",
    "policy_env_kwargs",
]

SHIPPED_POLICY = Path(__file__).resolve().parent / "reach_residual_rig"
"""The residual PPO policy trained on SoftArm-Reach-Medium-Rig-v1 that ships with the package (its README is
the model card: how it was made and how it scores)."""


POLICY_ENV_KWARGS = ("error_integral", "error_integral_leak", "privileged_obs", "segment_control", "calibration")
"""Env options a policy was trained (or its data recorded) under, which it is scored with: the observation's
options and the control stack beneath the policy."""


def policy_env_kwargs(config: dict) -> dict:
    """The env options of a run's config that its policy runs with (:data:`POLICY_ENV_KWARGS`)."""
    env_kwargs = config.get("env_kwargs", {})
    return {key: env_kwargs[key] for key in POLICY_ENV_KWARGS if key in env_kwargs}


class ModelMismatch(ValueError):
    """A saved model does not fit the env it is used with."""


def check_model_matches(model, env: gym.Env | Any, config: dict | None = None, control_mode: str | None = None) -> None:
    """Raise :class:`ModelMismatch` with a clear message when a model cannot drive ``env``."""
    problems = []
    if model.observation_space.shape != env.observation_space.shape:
        problems.append(f"observation shape {model.observation_space.shape} vs env {env.observation_space.shape}")
    if model.action_space.shape != env.action_space.shape:
        problems.append(f"action shape {model.action_space.shape} vs env {env.action_space.shape}")
    if config is not None and control_mode is not None:
        saved = config.get("env_kwargs", {}).get("control_mode")
        if saved is not None and saved != control_mode:
            problems.append(f"trained in control_mode={saved!r}, env uses {control_mode!r}")
    if problems:
        raise ModelMismatch("model does not match the env: " + "; ".join(problems))


_CHECKED_ENV_KWARGS = tuple(key for key in POLICY_ENV_KWARGS if key != "calibration")
"""The policy options an env must have as the policy was trained (``calibration`` is the baseline's to set)."""


def check_env_options(env: gym.Env | Any, config: dict) -> None:
    """Raise :class:`ModelMismatch` when ``env`` lacks an option its policy was trained under (its observation
    or the control stack beneath it): an env of another stack would run silently, and worse."""
    base = env.unwrapped
    options, control = getattr(base, "options", None), getattr(base, "control", None)
    have = {
        "error_integral": getattr(options, "error_integral", False),
        "error_integral_leak": getattr(options, "error_integral_leak", 0.0),
        "privileged_obs": getattr(options, "privileged_obs", False),
        "segment_control": getattr(control, "mode", None),
    }
    wanted = policy_env_kwargs(config)
    problems = [
        f"{key}={wanted[key]!r} (the env has {have[key]!r})"
        for key in _CHECKED_ENV_KWARGS
        if key in wanted and have[key] != wanted[key]
    ]
    if problems:
        raise ModelMismatch(
            "the policy was trained with " + ", ".join(problems) + ": make its env with these options "
            "(softarm_gym.policies.learned.policy_env_kwargs of its config.json)"
        )


def find_model(path: Path) -> tuple[str, Path, Path | None, dict]:
    """Accept a run directory, a pickle-free policy (``.json`` / ``.safetensors``) or a model ``.zip``;
    returns ``(kind, model, vecnormalize or None, config)``, kind ``"safe"`` or ``"pickle"``. In a run
    directory the pickle-free files come first (best, then last, then ``policy``)."""
    path = Path(path)
    if path.is_dir():
        for stem in ("best_policy", "last_policy", "policy"):
            if (path / f"{stem}.json").is_file():
                model_path, kind = path / f"{stem}.json", "safe"
                break
        else:
            for stem in ("best", "last"):
                if (path / f"{stem}.zip").is_file():
                    model_path, kind = path / f"{stem}.zip", "pickle"
                    break
            else:
                raise FileNotFoundError(
                    f"{path} holds no policy (best_policy.json, last_policy.json, best.zip, last.zip)"
                )
    elif path.is_file():
        model_path = path
        kind = "safe" if path.suffix in (".json", ".safetensors") else "pickle"
    else:
        raise FileNotFoundError(f"no model at {path}")
    norm = model_path.with_name(model_path.stem + "_vecnormalize.pkl") if kind == "pickle" else None
    config_path = model_path.parent / "config.json"
    config = read_json_object(config_path, "run config") if config_path.is_file() else {}
    return kind, model_path, (norm if norm is not None and norm.is_file() else None), config


class LearnedPolicy:
    """A trained policy as a benchmark policy: normalizes observations with the saved
    statistics and, for residual models, adds the correction to the classical baseline
    (which calibrates the env itself unless given ``calibration``, as ClassicalPolicy).

    Loads the pickle-free format (:mod:`softarm_gym.policies.format`) by default; an SB3 zip or a
    VecNormalize pickle runs code when loaded, so it needs ``trust_pickle=True`` (and warns).
    """

    def __init__(
        self, env: gym.Env, path: Path | str, name: str | None = None, calibration=None, trust_pickle: bool = False
    ) -> None:
        from softarm_gym.control.classical import single_env
        from softarm_gym.policies.format import load_legacy, load_policy

        single_env(env, "LearnedPolicy")
        kind, model_path, norm_path, config = find_model(Path(path))
        if kind == "safe":
            self.model = load_policy(model_path)
            config = config or self.model.config
        else:
            self.model = load_legacy(model_path, norm_path, config.get("algo", "ppo"), trust_pickle)
        self.config = config
        self.residual = config.get("residual")
        from softarm_gym.control.classical import ClassicalPolicy
        from softarm_gym.control.residual import Residual

        base: Any = env.unwrapped  # a SoftArmEnv: Box spaces
        self._rule = (
            Residual(
                ClassicalPolicy(env, calibration, stack=config.get("classical_stack", "env")),
                self.residual,
                base.action_space.shape[0],
            )
            if self.residual
            else None
        )
        space = self._rule.observation_space(base.observation_space) if self._rule else env.observation_space
        check_env_options(env, config)
        check_model_matches(self.model.policy, _Spaces(space, env.action_space), config, base.control_mode)
        label = ("residual-" if self.residual else "") + config.get("algo", "model")
        self.name = name or label

    @staticmethod
    def make_env(path: Path | str, env_id: str | None = None, **kwargs: Any) -> gym.Env:
        """``gym.make`` of an env this policy can drive: ``env_id`` (default: the id it was trained on) with the
        options it was trained under (:func:`policy_env_kwargs` of its config: the observation's memory, the
        stack beneath it), ``kwargs`` on top (``render_mode``, ``target``, ...)."""
        import softarm_gym  # noqa: F401 (registers the ids)

        config = find_model(Path(path))[3]
        if not config:
            raise FileNotFoundError(f"{path}: no config.json beside the model (it names the env and its options)")
        return gym.make(env_id or config["env_id"], **{**policy_env_kwargs(config), **kwargs})

    def reset(self) -> None:
        self.model.reset()
        if self._rule is not None:
            self._rule.reset()

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        if obs.ndim != 1:
            raise ValueError("LearnedPolicy drives one env at a time (a residual policy keeps per-episode state)")
        start = bool(np.asarray(episode_start).reshape(-1)[0]) if episode_start is not None else False
        if self._rule is not None:
            obs = self._rule.augment(obs[None], [start])[0]
        action = self.model.predict(obs, deterministic=deterministic, episode_start=start)
        if self._rule is not None:
            action = self._rule.compose(np.asarray(action)[None])[0]
        return np.asarray(action, dtype=np.float32), state


class _Spaces:
    def __init__(self, observation_space, action_space) -> None:
        self.observation_space, self.action_space = observation_space, action_space
