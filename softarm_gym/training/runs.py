"""Shared machinery of the training scripts in ``train/`` and of loading what they produce.

Run directory layout (``runs/<env>__<algo>__<seed>__<timestamp>/``):

==========================  =====================================================
``config.json``             the exact settings: env id and kwargs, algorithm,
                            hyperparameters, seed, total timesteps, residual scale
``last_policy.json``        the latest checkpoint, pickle-free (with ``last_policy.safetensors``;
                            :mod:`softarm_gym.policies.format`): what loaders read by default
``last.zip``                the same checkpoint for resuming (SB3 zip, written atomically)
``last_vecnormalize.pkl``   its observation-normalization statistics (a pickle)
``best_policy.json``        the best model by evaluation (and ``best.zip``, ``best_vecnormalize.pkl``)
``eval/evaluations.npz``    EvalCallback's history; ``tb/`` TensorBoard logs
``curve/<steps>_policy.json``  the pickle-free policy at each of ``--curve-points`` evenly spaced points of
                            the budget (learning curves: :mod:`softarm_gym.leaderboard.protocol` scores them)
``monitor/``                per-episode monitor files
==========================  =====================================================
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym._files import read_json_object
from softarm_gym.control.residual import RULE_KEYS

__all__ = [
    "train_parser",
    "prepare_run",
    "run_config",
    "make_run_dir",
    "load_config",
    "MissingTable",
    "run_name",
    "make_vec_env",
    "AtomicCheckpoint",  # noqa: F822 (the three callbacks are made on first use: __getattr__ below)
    "TaskMetrics",  # noqa: F822
    "CurvePoints",  # noqa: F822
    "curve_points",
    "save_checkpoint",
]

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
"""The hyperparameter configs, one TOML per env id (package data)."""


def config_path(env_id: str, folder: Path | str | None = None) -> Path:
    """The config file of ``env_id``: ``<env_id>.toml``, else that of the id without its ``-Rig``
    twin suffix and difficulty tier (``SoftArm-Reach-Medium-Rig-v1`` -> ``SoftArm-Reach-v1.toml``)."""
    from softarm_gym.envs.registration import EnvId

    folder = Path(folder or CONFIG_DIR)
    parts = EnvId.parse(env_id)
    for candidate in (env_id, parts.format(rig=False), parts.format(tier="", rig=False)):
        if (folder / f"{candidate}.toml").is_file():
            return folder / f"{candidate}.toml"
    raise FileNotFoundError(f"no training config for {env_id}: expected {folder / (env_id + '.toml')}")


class MissingTable(ValueError):
    """A config file has no table for the algorithm asked for."""


def load_config(env_id: str, algo: str, folder: Path | str | None = None) -> dict[str, Any]:
    """Hyperparameters of ``algo`` for ``env_id`` from its TOML (:func:`config_path`; default folder
    the package's ``softarm_gym/training/configs``); :class:`MissingTable` names the file and its tables."""
    path = config_path(env_id, folder)
    with open(path, "rb") as f:
        table = tomllib.load(f)
    if algo not in table:
        raise MissingTable(
            f"{path.name} has no [{algo}] table, so --algo {algo} has no hyperparameters for --env {env_id} "
            f"(its tables: {', '.join(sorted(table))}); add one to a copy of the file, or pick one of those"
        )
    return table[algo]


def train_parser(doc: str, prog: str | None = None, algos: list[str] | None = None) -> argparse.ArgumentParser:
    """The command line of ``softarm-gym train`` (and ``train/ppo.py``, ``train/sac.py``); ``algos``: list
    ``--algo`` and its choices in the help (``softarm-gym train`` reads it before this parser)."""
    from softarm_gym._cli import command_parser

    p = command_parser(prog, doc)
    if algos:
        p.add_argument("--algo", choices=algos, default="ppo", help="the learner (default: ppo)")
    p.add_argument("--env", default="SoftArm-Reach-v0")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: the config's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=None, help="arms of the vector env (default: the config's)")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes stepping the arms (default: the config's, else 1; 2 on 2 cores is faster)",
    )
    p.add_argument("--control-mode", default=None, help="curvature / piston / voltage (default: the config's)")
    p.add_argument("--residual", type=float, default=None, help="learn a correction of this scale to the baseline")
    p.add_argument("--runs", default="runs", help="parent folder of run directories")
    p.add_argument(
        "--resume",
        default=None,
        help="a run directory of your own to continue: resuming unpickles its last.zip, last_vecnormalize.pkl "
        "(and SAC's replay_buffer.pkl), which runs any code their author put there; a warning names each file",
    )
    p.add_argument("--eval-freq", type=int, default=10_000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--checkpoint-freq", type=int, default=10_000, help="env steps between checkpoints")
    p.add_argument(
        "--curve-points",
        type=int,
        default=0,
        help="also save the pickle-free policy at this many evenly spaced points of the budget, into <run>/curve/",
    )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument(
        "--hp",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        type=parse_override,
        help="override a hyperparameter of the config (TOML value), e.g. --hp learning_rate=1e-3",
    )
    p.add_argument("--run-name", default=None, help="run directory name (default: <env>__<algo>__<seed>__<time>)")
    return p


def parse_override(text: str) -> tuple[str, Any]:
    """``"key=value"`` -> ``(key, value)`` with the value read as TOML (``1e-3``, ``[64, 64]``,
    ``"auto"``); a bare word that is not TOML is taken as a string."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    return key.strip(), parsed


def prepare_run(args, algo: str) -> tuple[Path, dict]:
    """A new run directory with its ``config.json``, or the one ``--resume`` names."""
    if args.resume:
        return resumed_run(args, algo)
    config = run_config(args, algo)
    return make_run_dir(args, config), config


def resumed_run(args, algo: str) -> tuple[Path, dict]:
    """The run directory ``--resume`` names and its config (``--timesteps`` raises its budget)."""
    run_dir = Path(args.resume)
    if not (run_dir / "config.json").is_file() or not (run_dir / "last.zip").is_file():
        raise FileNotFoundError(f"--resume {run_dir}: no config.json and last.zip there")
    config = read_json_object(run_dir / "config.json", "run config")
    if config["algo"] != algo:
        raise ValueError(f"--resume {run_dir}: that run is {config['algo']}, not {algo}")
    if args.timesteps:
        config["total_timesteps"] = args.timesteps
        (run_dir / "config.json").write_text(json.dumps(config, indent=2))
    return run_dir, config


def run_config(args, algo: str) -> dict[str, Any]:
    """A new run's settings from the command line and the env's config table; makes nothing on disk, so that a
    bad argument found while checking them leaves no run directory behind."""
    hp = load_config(args.env, algo)
    command_line = dict(getattr(args, "hp", []))
    residual = command_line.get("residual", hp.get("residual"))
    residual = args.residual if args.residual is not None else residual
    if residual:
        hp.update(hp.get("residual_overrides", {}))
    hp.update(command_line)  # --hp wins over the config and its residual overrides
    rule = {key: hp.pop(f"residual_{key}") for key in RULE_KEYS[1:] if f"residual_{key}" in hp}
    if residual and rule:
        residual = {"scale": residual, **rule}  # the rule's file form (softarm_gym.control.residual)
    hp.pop("residual", None)
    hp.pop("residual_overrides", None)
    env_kwargs = dict(hp.pop("env_kwargs", {}))
    if args.control_mode:
        env_kwargs["control_mode"] = args.control_mode
    config = {
        "algo": algo,
        "env_id": args.env,
        "env_kwargs": env_kwargs,
        "seed": args.seed,
        "residual": residual,
        "n_envs": args.n_envs or hp.pop("n_envs", 2),
        "workers": args.workers or hp.pop("workers", 1),
        "total_timesteps": args.timesteps or hp.pop("total_timesteps", 100_000),
        "hyperparameters": hp,
    }
    hp.pop("n_envs", None)
    hp.pop("workers", None)
    hp.pop("total_timesteps", None)
    return config


def make_run_dir(args, config: dict[str, Any]) -> Path:
    """The new run's directory (``--run-name``, else :func:`run_name`) with its ``config.json``."""
    run_dir = Path(args.runs) / (getattr(args, "run_name", None) or run_name(args.env, config["algo"], args.seed))
    run_dir.mkdir(parents=True, exist_ok=False)
    (run_dir / "config.json").write_text(json.dumps(config, indent=2))
    return run_dir


def make_train_eval_envs(config: dict, run_dir: Path):
    """Training envs (the native vector env, n_envs arms, monitored) and one evaluation env, unnormalized."""
    env_args = (config["env_id"], config["env_kwargs"])
    train_env = make_vec_env(
        *env_args,
        config["n_envs"],
        config["seed"],
        config["residual"],
        str(run_dir / "monitor"),
        workers=config.get("workers", 1),
    )
    eval_env = make_vec_env(*env_args, 1, config["seed"] + 10_000, config["residual"])
    return train_env, eval_env


def standard_callbacks(
    args, run_dir: Path, eval_env, n_envs: int, eval_seed: int = 10_000, total_timesteps: int | None = None
):
    """Atomic checkpoints, task metrics, evaluation that saves the best model atomically, and the learning
    curve's policies (``--curve-points`` of ``total_timesteps``).

    Every evaluation replays the same ``eval_episodes`` seeded episodes (the same
    targets), so successive evaluations and "best" are comparable.
    """
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback

    class FixedSeedEval(EvalCallback):
        def _on_step(self) -> bool:
            due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
            if due:
                self.eval_env.seed(eval_seed)
            go_on = super()._on_step()
            if due:  # one line above the progress bar (SB3's verbose lines would break it)
                from softarm_gym import _progress

                success = f", success {np.mean(self._is_success_buffer):.0%}" if self._is_success_buffer else ""
                _progress.write(
                    f"eval at {self.num_timesteps} steps: mean reward {self.last_mean_reward:.2f} over "
                    f"{self.n_eval_episodes} episodes{success}"
                )
            return go_on

    points = int(getattr(args, "curve_points", 0) or 0)
    AtomicCheckpoint, TaskMetrics, CurvePoints, ProgressTicks = _callback_classes()
    curve = [CurvePoints(run_dir, total_timesteps, points)] if points and total_timesteps else []
    ticks = [] if getattr(args, "no_progress", True) else [ProgressTicks()]
    return CallbackList(
        [
            *curve,
            *ticks,
            AtomicCheckpoint(run_dir, every=args.checkpoint_freq),
            TaskMetrics(),
            FixedSeedEval(
                eval_env,
                n_eval_episodes=args.eval_episodes,
                eval_freq=max(args.eval_freq // n_envs, 1),
                log_path=str(run_dir / "eval"),
                deterministic=True,
                verbose=0,
                callback_on_new_best=AtomicCheckpoint(run_dir, stem="best"),
            ),
        ]
    )


def run_name(env_id: str, algo: str, seed: int) -> str:
    """``<env>__<algo>__<seed>__<timestamp>``."""
    return f"{env_id}__{algo}__{seed}__{time.strftime('%Y%m%d-%H%M%S')}"


def make_vec_env(
    env_id: str,
    env_kwargs: dict,
    n_envs: int,
    seed: int,
    residual: float | dict[str, float] | None = None,
    monitor_dir: str | None = None,
    workers: int = 1,
):
    """``n_envs`` arms of the native vector env (:mod:`softarm_gym.envs.vector`, ``workers`` processes)
    as a Stable-Baselines3 ``VecEnv``: seeded ``seed + i``, optionally residual, monitored."""
    from stable_baselines3.common.vec_env import VecMonitor

    from softarm_gym.training.sb3 import make_sb3_vec_env

    # A residual's classical half runs inside the vector env, each process for its own arms (the numbers
    # of VecResidual, which runs it here for all of them).
    venv: Any = make_sb3_vec_env(env_id, n_envs, workers=min(workers, n_envs), residual=residual or None, **env_kwargs)
    venv.seed(seed)
    if monitor_dir:
        os.makedirs(monitor_dir, exist_ok=True)
    info_keys = venv.get_attr("task", [0])[0].info_keys  # what the task says summarizes an episode
    return VecMonitor(venv, monitor_dir and os.path.join(monitor_dir, "train"), info_keywords=info_keys)


def curve_points(run_dir: Path) -> list[tuple[int, Path]]:
    """A run's learning-curve policies, ``(env steps, policy file)`` in order of steps."""
    folder = Path(run_dir) / "curve"
    found = [(int(p.name.split("_")[0]), p) for p in folder.glob("*_policy.json") if p.name.split("_")[0].isdigit()]
    return sorted(found)


def _export(model, vecnormalize, folder: Path, stem: str) -> None:
    """The pickle-free ``stem_policy.json`` / ``.safetensors`` in ``folder``, written via temporary files."""
    from softarm_gym.policies.format import export_policy
    from softarm_gym.training.algorithms import export_view

    config_path = folder / "config.json"
    if not config_path.is_file():
        config_path = folder.parent / "config.json"
    config = read_json_object(config_path, "run config") if config_path.is_file() else {}
    view, network = export_view(model)
    tmp = export_policy(view, vecnormalize, folder / f".{stem}_policy.tmp", config, network)
    os.replace(tmp.with_suffix(".safetensors"), folder / f"{stem}_policy.safetensors")
    os.replace(tmp, folder / f"{stem}_policy.json")


def save_checkpoint(model: Any, folder: Path, stem: str = "last") -> None:
    """``model``'s checkpoint set ``stem`` in ``folder`` (:func:`_atomic_save`, with its normalization)."""
    _atomic_save(model, model.get_vec_normalize_env(), Path(folder), stem)


def _atomic_save(model, vecnormalize, folder: Path, stem: str) -> None:
    """Write ``stem.zip`` and ``stem_vecnormalize.pkl`` (for resuming) and the pickle-free
    ``stem_policy.safetensors`` / ``.json`` (for loading) via temporary files and rename:
    a run killed at any moment leaves the previous complete set."""
    tmp_model = folder / f".{stem}.tmp.zip"
    model.save(tmp_model)
    if vecnormalize is not None:
        tmp_norm = folder / f".{stem}_vecnormalize.tmp.pkl"
        vecnormalize.save(tmp_norm)
        os.replace(tmp_norm, folder / f"{stem}_vecnormalize.pkl")
    os.replace(tmp_model, folder / f"{stem}.zip")
    _export(model, vecnormalize, folder, stem)


@functools.cache
def _callback_classes() -> tuple[Any, Any, Any, Any]:
    """The SB3 callbacks, made on first use: importing this module (``train --help``) imports no SB3."""
    from stable_baselines3.common.callbacks import BaseCallback

    class AtomicCheckpoint(BaseCallback):
        """Save ``last`` every ``every`` steps (and at the end), atomically; ``stem="best"`` for EvalCallback."""

        def __init__(self, folder: Path, every: int = 0, stem: str = "last") -> None:
            super().__init__()
            self.folder, self.every, self.stem = Path(folder), int(every), stem
            self._last = 0

        def _save(self) -> None:
            save_checkpoint(self.model, self.folder, self.stem)

        def _on_step(self) -> bool:
            if self.every and self.num_timesteps - self._last >= self.every:
                self._last = self.num_timesteps
                self._save()
            elif not self.every:  # used as EvalCallback's callback_on_new_best
                self._save()
            return True

        def _on_training_end(self) -> None:
            if self.every:
                self._save()

    class TaskMetrics(BaseCallback):
        """Log the task's episode metrics (its ``info_keys``, Monitor's info keywords) at every rollout end."""

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            buffer = self.model.ep_info_buffer or ()
            # the task's info keys (Monitor's info keywords) beside its own return, length and time
            for key in sorted({k for ep in buffer for k in ep} - {"r", "l", "t"}):
                values = [ep[key] for ep in buffer if key in ep]
                if values:
                    self.logger.record(f"rollout/{key}", float(np.mean(values)))

    class ProgressTicks(BaseCallback):
        """Advance the package's progress bar (:mod:`softarm_gym._progress`) by the env steps of each call:
        one progress style for training and for the suite."""

        def _on_step(self) -> bool:
            from softarm_gym import _progress

            _progress.tick(self.training_env.num_envs)
            return True

    class CurvePoints(BaseCallback):
        """Export the pickle-free policy to ``curve/<steps>_policy.json`` at ``points`` evenly spaced points of
        ``total`` env steps (the first step past each; the last at the end of training)."""

        def __init__(self, run_dir: Path, total: int, points: int) -> None:
            super().__init__()
            if points < 1:
                raise ValueError(f"curve points must be >= 1, got {points}")
            self.folder = Path(run_dir) / "curve"
            self.marks = [round(total * k / points) for k in range(1, points + 1)]

        def _save(self) -> None:
            self.folder.mkdir(exist_ok=True)
            _export(self.model, self.model.get_vec_normalize_env(), self.folder, f"{self.num_timesteps:09d}")

        def _on_step(self) -> bool:
            if len(self.marks) > 1 and self.num_timesteps >= self.marks[0]:
                while len(self.marks) > 1 and self.num_timesteps >= self.marks[0]:
                    self.marks.pop(0)
                self._save()
            return True

        def _on_training_end(self) -> None:
            self._save()

    return AtomicCheckpoint, TaskMetrics, CurvePoints, ProgressTicks


_CALLBACKS = ("AtomicCheckpoint", "TaskMetrics", "CurvePoints", "ProgressTicks")


def __getattr__(name: str) -> Any:
    if name in _CALLBACKS:
        return _callback_classes()[_CALLBACKS.index(name)]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
