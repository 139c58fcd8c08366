"""Pickle-free policy files: what loading a model from elsewhere may safely read.

A Stable-Baselines3 ``.zip`` keeps cloudpickled objects in its ``data`` file and
a ``VecNormalize`` ``.pkl`` is a pickle: loading either runs whatever code the
file's author put in it. This package ships and loads policies as

==========================  =====================================================
``<stem>.safetensors``      the policy network's weights (safetensors: tensors only)
``<stem>.json``             format, algorithm, policy kwargs (net_arch,
                            log_std_init, activation; an LSTM's sizes), the
                            observation and action spaces, and the observation
                            normalization (mean, var, count, clip, epsilon) as
                            plain numbers
==========================  =====================================================

Three network families: SB3's PPO and SAC ``MlpPolicy`` and sb3-contrib's RecurrentPPO
``MlpLstmPolicy`` (``recurrent_ppo``), whose loaded policy keeps its LSTM state from step to step
and starts it afresh at each episode's first step.

:func:`export_policy` writes them from a trained model (the training scripts do
it next to every checkpoint); :func:`load_policy` rebuilds the SB3 policy
network from the JSON and loads the weights, without unpickling anything.
A legacy SB3 zip or ``.pkl`` loads only through :func:`load_legacy` with
``trust_pickle=True``, which warns and names the file.
"""

from __future__ import annotations

import itertools
import json
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from softarm_gym._files import parse_json_object, read_json_object

__all__ = [
    "FORMAT",
    "Normalization",
    "LoadedPolicy",
    "export_policy",
    "load_policy",
    "load_legacy",
    "UntrustedFileError",
]

FORMAT = "softarm-gym-policy/1"
_ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU")
_SCALAR_KWARGS = (
    "log_std_init",
    "use_sde",
    "use_expln",
    "clip_mean",
    "n_critics",
    "share_features_extractor",
    "ortho_init",
    "squash_output",
    "full_std",
)
"""Policy kwargs that are plain numbers or flags (SAC adds use_sde itself)."""
_LSTM_KWARGS = ("lstm_hidden_size", "n_lstm_layers", "shared_lstm", "enable_critic_lstm")
"""RecurrentPPO's LSTM kwargs (sizes and flags), only in a ``recurrent_ppo`` file."""
_LSTM_DEFAULTS = {"lstm_hidden_size": 256, "n_lstm_layers": 1, "shared_lstm": False, "enable_critic_lstm": True}
_MAX_LSTM = {"lstm_hidden_size": 4096, "n_lstm_layers": 8}
NETWORKS = ("ppo", "sac", "recurrent_ppo")
"""The network families a policy file may hold."""


class UntrustedFileError(PermissionError):
    """Loading this file would unpickle it: pass ``trust_pickle=True`` only for files you made."""


@dataclass(frozen=True)
class Normalization:
    """Observation normalization as VecNormalize applies it: ``clip((obs - mean) / sqrt(var + eps), +-clip)``."""

    mean: np.ndarray
    var: np.ndarray
    clip: float
    epsilon: float

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip, self.clip)


_NUMPY_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "Tanh": np.tanh,
    "ReLU": lambda x: np.maximum(x, 0.0),
    "ELU": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
    "LeakyReLU": lambda x: np.where(x > 0, x, 0.01 * x),
    "SiLU": lambda x: x / (1.0 + np.exp(-x)),
}
"""The activations the numpy forward computes (GELU needs erf: that network keeps the torch forward)."""


class NumpyActor:
    """The deterministic action of an SB3 ``MlpPolicy`` (PPO's mean, SAC's squashed mean) in float32
    numpy, from the same weights: what evaluation runs per step, with no torch in the loop."""

    def __init__(self, algo: str, state: dict[str, np.ndarray], activation: str, action_space: spaces.Box) -> None:
        trunk, head = ("mlp_extractor.policy_net", "action_net") if algo == "ppo" else ("actor.latent_pi", "actor.mu")
        indices = sorted({int(k.split(".")[-2]) for k in state if k.startswith(trunk + ".")})
        self.layers = [(state[f"{trunk}.{i}.weight"].T.copy(), state[f"{trunk}.{i}.bias"]) for i in indices]
        self.head = (state[f"{head}.weight"].T.copy(), state[f"{head}.bias"])
        self.activation = _NUMPY_ACTIVATIONS[activation]
        self.squash = algo == "sac"
        self.low = action_space.low.astype(np.float32)
        self.high = action_space.high.astype(np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        for weight, bias in self.layers:
            x = self.activation(x @ weight + bias)
        action = x @ self.head[0] + self.head[1]
        if self.squash:  # SAC: tanh into [-1, 1], then onto the action space (SB3's unscale_action)
            return self.low + 0.5 * (np.tanh(action) + 1.0) * (self.high - self.low)
        return np.clip(action, self.low, self.high)  # PPO: SB3 clips the Gaussian's mean to the space


@dataclass
class LoadedPolicy:
    """A policy network with its normalization: ``predict(obs)`` as an SB3 model's. Deterministic actions
    come from :class:`NumpyActor` where the network allows (``actor``), else from the torch policy. A
    recurrent network (``recurrent``) keeps its LSTM state between calls for one env: ``episode_start``
    (or :meth:`reset`) starts it afresh."""

    policy: Any
    normalization: Normalization | None
    config: dict[str, Any]
    actor: NumpyActor | None = None
    recurrent: bool = False
    state: Any = None
    """The LSTM's (hidden, cell) arrays of a recurrent network between steps; None at an episode's start."""

    def reset(self) -> None:
        self.state = None

    def predict(self, obs: np.ndarray, deterministic: bool = True, episode_start: bool = False) -> np.ndarray:
        x = self.normalization(obs) if self.normalization is not None else obs
        if self.recurrent:
            if episode_start:
                self.state = None
            start = np.array([self.state is None])
            action, self.state = self.policy.predict(x, self.state, start, deterministic=deterministic)
            return np.asarray(action)
        if deterministic and self.actor is not None:
            return self.actor(x)
        action, _ = self.policy.predict(x, deterministic=deterministic)
        return np.asarray(action)


def _box(space: spaces.Box) -> dict[str, Any]:
    return {"low": space.low.tolist(), "high": space.high.tolist(), "dtype": str(space.dtype)}


def _read_box(data: Any, name: str, path: Path) -> spaces.Box:
    try:
        low = np.asarray(data["low"], dtype=np.float64)
        high = np.asarray(data["high"], dtype=np.float64)
        dtype = np.dtype(data["dtype"])
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path}: {name} is not a Box description: {err}") from err
    if low.shape != high.shape or low.ndim != 1 or dtype.kind != "f":
        raise ValueError(f"{path}: {name} must be a 1-D float Box")
    return spaces.Box(low.astype(dtype), high.astype(dtype), dtype=dtype)


def _is_layer_sizes(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in value)


def _is_net_arch(value: Any) -> bool:
    """``[64, 64]`` or ``{"pi": [...], "vf": [...]}``."""
    return _is_layer_sizes(value) or (
        isinstance(value, dict) and all(isinstance(k, str) and _is_layer_sizes(v) for k, v in value.items())
    )


def _policy_kwargs(kwargs: dict[str, Any], algo: str) -> dict[str, Any]:
    """JSON form of the policy kwargs: net_arch, the activation's name and plain scalars only (and a recurrent
    network's LSTM sizes, all of them: the loader then needs no defaults of its own)."""
    out: dict[str, Any] = {}
    if algo == "recurrent_ppo":
        kwargs = {**_LSTM_DEFAULTS, **kwargs}
    scalars = _SCALAR_KWARGS + (_LSTM_KWARGS if algo == "recurrent_ppo" else ())
    for key, value in kwargs.items():
        if key == "activation_fn":
            out[key] = value.__name__
        elif key == "net_arch" or (key in scalars and isinstance(value, (bool, int, float))):
            out[key] = value
        else:
            raise ValueError(f"policy kwarg {key!r} has no pickle-free form")
    return out


def export_policy(
    model: Any, normalizer: Any, path: Path | str, config: dict[str, Any] | None = None, network: str | None = None
) -> Path:
    """Write ``model``'s policy (and a VecNormalize's statistics, or None) as ``<path>.safetensors`` and
    ``<path>.json``; returns the JSON path. ``config`` (the run's settings) is kept in the JSON.
    ``network``: the policy network's family (:data:`NETWORKS`) when ``model`` is not an SB3
    model but anything with its ``policy``, ``policy_kwargs`` and spaces (behaviour cloning)."""
    from safetensors.torch import save_file

    stem = Path(path)
    algo = network or type(model).__name__.lower()
    algo = "recurrent_ppo" if algo == "recurrentppo" else algo  # sb3-contrib's class name
    if algo not in NETWORKS:
        raise ValueError(f"only PPO, SAC and RecurrentPPO policies can be exported, got {type(model).__name__}")
    normalization = None
    if normalizer is not None:
        if not normalizer.norm_obs:
            raise ValueError("the normalizer does not normalize observations: export it as None")
        normalization = {
            "mean": normalizer.obs_rms.mean.tolist(),
            "var": normalizer.obs_rms.var.tolist(),
            "count": float(normalizer.obs_rms.count),
            "clip": float(normalizer.clip_obs),
            "epsilon": float(normalizer.epsilon),
        }
    meta = {
        "format": FORMAT,
        "algo": algo,
        "policy_kwargs": _policy_kwargs(dict(model.policy_kwargs), algo),
        "observation_space": _box(model.observation_space),
        "action_space": _box(model.action_space),
        "normalization": normalization,
        "config": config or {},
    }
    state = {k: v.detach().cpu().contiguous() for k, v in model.policy.state_dict().items()}
    save_file(state, str(stem.with_suffix(".safetensors")))
    stem.with_suffix(".json").write_text(json.dumps(meta, indent=1))
    return stem.with_suffix(".json")


def _normalization(data: Any, size: int, path: Path) -> Normalization | None:
    if data is None:
        return None
    try:
        mean = np.asarray(data["mean"], dtype=np.float64)
        var = np.asarray(data["var"], dtype=np.float64)
        clip, eps = float(data["clip"]), float(data["epsilon"])
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path}: bad normalization: {err}") from err
    if (
        mean.shape != (size,)
        or var.shape != (size,)
        or not (np.all(np.isfinite(mean)) and np.all(var >= 0) and math.isfinite(clip) and clip > 0 and eps > 0)
    ):
        raise ValueError(
            f"{path}: normalization must hold {size} finite means, non-negative variances, a positive clip and epsilon"
        )
    return Normalization(mean, var, clip, eps)


def load_policy(path: Path | str) -> LoadedPolicy:
    """Load ``<path>.json`` and ``<path>.safetensors`` (either name, or the stem) without unpickling."""
    import torch
    from safetensors.torch import load_file
    from stable_baselines3.ppo.policies import MlpPolicy as PPOPolicy
    from stable_baselines3.sac.policies import MlpPolicy as SACPolicy

    stem = Path(path).with_suffix("")
    meta_path, weights = stem.with_suffix(".json"), stem.with_suffix(".safetensors")
    for p in (meta_path, weights):
        if not p.is_file():
            raise FileNotFoundError(f"policy file not found: {p}")
    meta = read_json_object(meta_path, "policy file")
    if meta.get("format") != FORMAT:
        raise ValueError(f"{meta_path}: not a {FORMAT} file (format: {meta.get('format')!r})")
    algo = meta.get("algo")
    if algo not in NETWORKS:
        raise ValueError(f"{meta_path}: unknown algo {algo!r}")
    obs_space = _read_box(meta.get("observation_space"), "observation_space", meta_path)
    act_space = _read_box(meta.get("action_space"), "action_space", meta_path)
    kwargs = dict(meta.get("policy_kwargs") or {})
    scalars = _SCALAR_KWARGS + (_LSTM_KWARGS if algo == "recurrent_ppo" else ())
    unknown = set(kwargs) - {"net_arch", "activation_fn", *scalars}
    if unknown:
        raise ValueError(f"{meta_path}: unsupported policy kwargs {sorted(unknown)}")
    for key in scalars:
        if key in kwargs and not isinstance(kwargs[key], (bool, int, float)):
            raise ValueError(f"{meta_path}: policy kwarg {key} must be a number or a flag, got {kwargs[key]!r}")
    if algo == "recurrent_ppo":
        _check_lstm(kwargs, meta_path)
    if "net_arch" in kwargs and not _is_net_arch(kwargs["net_arch"]):
        raise ValueError(f"{meta_path}: net_arch must be a list of layer sizes (or a dict of such lists)")
    if "activation_fn" in kwargs:
        if kwargs["activation_fn"] not in _ACTIVATIONS:
            raise ValueError(f"{meta_path}: unknown activation {kwargs['activation_fn']!r}")
        kwargs["activation_fn"] = getattr(torch.nn, kwargs["activation_fn"])
    stored = _tensor_sizes(weights)
    try:
        needed = _weight_count(algo, obs_space.shape[0], act_space.shape[0], kwargs)
    except ValueError as err:
        raise ValueError(f"{meta_path}: {err}") from None
    if needed > sum(stored.values()):  # checked before the network is built: a tiny file cannot claim a huge one
        raise ValueError(
            f"{meta_path}: policy_kwargs describe a network of at least {needed} weights; "
            f"{weights} holds {sum(stored.values())}"
        )
    policy_class = _recurrent_policy_class() if algo == "recurrent_ppo" else PPOPolicy if algo == "ppo" else SACPolicy
    policy = policy_class(obs_space, act_space, lambda _: 0.0, **kwargs)
    try:
        policy.load_state_dict(load_file(str(weights)), strict=True)
    except (RuntimeError, ValueError, OSError) as err:
        raise ValueError(f"{weights} does not fit the network described in {meta_path}: {err}") from err
    bad = [name for name, tensor in policy.state_dict().items() if not bool(torch.isfinite(tensor).all())]
    if bad:
        raise ValueError(f"{weights}: non-finite weights in {bad[:3]}")
    policy.set_training_mode(False)
    normalization = _normalization(meta.get("normalization"), obs_space.shape[0], meta_path)
    config = dict(meta.get("config") or {})
    return LoadedPolicy(policy, normalization, config, _numpy_actor(algo, policy, meta), algo == "recurrent_ppo")


def _recurrent_policy_class() -> Any:
    from softarm_gym._extras import require

    require("sb3_contrib", "train")
    from sb3_contrib.ppo_recurrent.policies import MlpLstmPolicy

    return MlpLstmPolicy


def _check_lstm(kwargs: dict[str, Any], path: Path) -> None:
    """A recurrent file names every LSTM kwarg (:func:`_policy_kwargs` writes them all), sizes within bounds."""
    missing = [key for key in _LSTM_KWARGS if key not in kwargs]
    if missing:
        raise ValueError(f"{path}: a recurrent_ppo policy file must give {missing}")
    for key, most in _MAX_LSTM.items():
        value = kwargs[key]
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= most:
            raise ValueError(f"{path}: {key} must be an int in 1..{most}, got {value!r}")
    for key in ("shared_lstm", "enable_critic_lstm"):
        if not isinstance(kwargs[key], bool):
            raise ValueError(f"{path}: {key} must be a flag, got {kwargs[key]!r}")
    if kwargs["shared_lstm"] and kwargs["enable_critic_lstm"]:
        raise ValueError(f"{path}: a shared LSTM has no critic LSTM of its own (enable_critic_lstm must be false)")


def _numpy_actor(algo: str, policy: Any, meta: dict[str, Any]) -> NumpyActor | None:
    """The numpy forward of ``policy``, or None where it would not be SB3's (state-dependent noise, a
    squashed PPO, an activation numpy does not have, a shared features extractor of another kind, an LSTM)."""
    if algo == "recurrent_ppo":
        return None
    kwargs = meta.get("policy_kwargs") or {}
    activation = kwargs.get("activation_fn", "Tanh" if algo == "ppo" else "ReLU")
    if kwargs.get("use_sde") or kwargs.get("squash_output") or activation not in _NUMPY_ACTIVATIONS:
        return None
    state = {name: tensor.detach().cpu().numpy() for name, tensor in policy.state_dict().items()}
    return NumpyActor(algo, state, activation, policy.action_space)


_MAX_HEADER_BYTES = 1 << 20
_MAX_N_CRITICS = 16
_FLOAT_DTYPES = ("F16", "BF16", "F32", "F64")


def _tensor_sizes(path: Path) -> dict[str, int]:
    """The element count of each tensor in a safetensors file, from its header alone (nothing is
    allocated); ``ValueError`` naming the file for a damaged header or non-float tensors."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(8)
        length = int.from_bytes(head, "little") if len(head) == 8 else -1
        if not 0 < length <= min(_MAX_HEADER_BYTES, size - 8):
            raise ValueError(f"{path}: not a safetensors file (header length {length}, file {size} bytes)")
        header = parse_json_object(f.read(length).decode("utf-8", "replace"), str(path))
    sizes: dict[str, int] = {}
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        shape = entry.get("shape") if isinstance(entry, dict) else None
        if not (
            isinstance(shape, list) and all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape)
        ):
            raise ValueError(f"{path}: tensor {name!r} has no valid shape")
        if entry.get("dtype") not in _FLOAT_DTYPES:
            raise ValueError(f"{path}: tensor {name!r} is {entry.get('dtype')!r}; policy weights are floats")
        sizes[name] = math.prod(shape)
    return sizes


def _weight_count(algo: str, n_obs: int, n_act: int, kwargs: dict[str, Any]) -> int:
    """A lower bound on the weights of the policy network that ``kwargs`` describe (its linear
    layers' matrices), as SB3 builds it for ``algo``."""
    if algo == "recurrent_ppo":
        return _lstm_weight_count(n_obs, n_act, kwargs)
    arch = kwargs.get("net_arch", [64, 64] if algo == "ppo" else [256, 256])
    heads = ("pi", "vf") if algo == "ppo" else ("pi", "qf")
    layers = {h: arch.get(h, []) for h in heads} if isinstance(arch, dict) else dict.fromkeys(heads, arch)

    def chain(n_in: int, sizes: list[int], n_out: int) -> int:
        dims = [n_in, *sizes]
        return sum(a * b for a, b in itertools.pairwise(dims)) + dims[-1] * n_out

    if algo == "ppo":
        return chain(n_obs, layers["pi"], n_act) + chain(n_obs, layers["vf"], 1)
    n_critics = kwargs.get("n_critics", 2)
    if isinstance(n_critics, bool) or not isinstance(n_critics, int) or not 1 <= n_critics <= _MAX_N_CRITICS:
        raise ValueError(f"n_critics must be an int in 1..{_MAX_N_CRITICS}, got {n_critics!r}")
    return chain(n_obs, layers["pi"], 2 * n_act) + 2 * n_critics * chain(n_obs + n_act, layers["qf"], 1)


def _lstm_weight_count(n_obs: int, n_act: int, kwargs: dict[str, Any]) -> int:
    """A lower bound on a RecurrentPPO network's weights: the actor's LSTM (the critic's, if it has its own),
    then the MLP heads on the LSTM's output."""
    hidden, layers = kwargs["lstm_hidden_size"], kwargs["n_lstm_layers"]
    lstm = 4 * hidden * (n_obs + hidden) + (layers - 1) * 4 * hidden * 2 * hidden
    critic = lstm if kwargs["enable_critic_lstm"] and not kwargs["shared_lstm"] else 0
    arch = kwargs.get("net_arch", [64, 64])
    pi, vf = (arch.get("pi", []), arch.get("vf", [])) if isinstance(arch, dict) else (arch, arch)

    def chain(sizes: list[int], n_out: int) -> int:
        dims = [hidden, *sizes]
        return sum(a * b for a, b in itertools.pairwise(dims)) + dims[-1] * n_out

    return lstm + critic + chain(pi, n_act) + chain(vf, 1)


def load_legacy(model_path: Path, norm_path: Path | None, algo: str, trust_pickle: bool = False) -> LoadedPolicy:
    """An SB3 zip (and VecNormalize pickle): these unpickle, so only with ``trust_pickle=True``, which warns."""
    if not trust_pickle:
        raise UntrustedFileError(
            f"{model_path} is a Stable-Baselines3 zip{' with ' + str(norm_path) if norm_path else ''}: loading it "
            "unpickles its contents, which runs any code its author put there. Convert it once where you trust it "
            "(softarm_gym.policies.format.export_policy) or pass trust_pickle=True / --trust-pickle "
            "for files you made."
        )
    import pickle

    from stable_baselines3 import PPO, SAC

    algorithms: dict[str, Any] = {"ppo": PPO, "sac": SAC}
    if algo == "recurrent_ppo":
        from softarm_gym._extras import require

        require("sb3_contrib", "train")
        from sb3_contrib import RecurrentPPO

        algorithms[algo] = RecurrentPPO
    if algo not in algorithms:
        raise ValueError(f"{model_path}: no legacy loader for a {algo!r} zip; load its pickle-free policy files")
    for p in (model_path, norm_path):
        if p is not None:
            warnings.warn(f"unpickling {p} (trust_pickle=True): only do this for files you made", stacklevel=3)
    model = algorithms[algo].load(model_path, device="cpu")
    normalization = None
    if norm_path is not None:
        with open(norm_path, "rb") as f:
            vec = pickle.load(f)
        normalization = Normalization(vec.obs_rms.mean, vec.obs_rms.var, float(vec.clip_obs), float(vec.epsilon))
    return LoadedPolicy(model.policy, normalization, {}, recurrent=algo == "recurrent_ppo")
