"""Train PPO or SAC (Stable-Baselines3, or SAC on JAX) on a softarm env: ``softarm-gym train``.

    softarm-gym train --algo ppo --env SoftArm-Reach-v0 --timesteps 300000 --n-envs 2 --seed 0
    softarm-gym train --algo ppo --residual 0.1 ...          # learn corrections to the baseline
    softarm-gym train --algo sac --resume runs/SoftArm-Reach-v0__sac__0__20261213-101500

Hyperparameters: ``softarm_gym/training/configs/<env>.toml`` (package data), table
``[ppo]``, ``[sac]`` or ``[sac_jax]`` (:mod:`softarm_gym.training.algorithms`).
A run directory holds everything needed to reproduce or resume it
(:mod:`softarm_gym.training.runs`): config.json, the pickle-free policy, last.zip
(atomic checkpoint), best.zip, their VecNormalize statistics, TensorBoard logs (tb/)
and the evaluation history (eval/). A resumed SAC run also restores its replay buffer
(replay_buffer.pkl, saved at the end of every run). ``train/ppo.py`` and
``train/sac.py`` are this command with the algorithm fixed.
"""

from __future__ import annotations

import contextlib
import difflib
import inspect
import os
import sys
from pathlib import Path
from typing import Any

from softarm_gym import _progress
from softarm_gym._extras import require
from softarm_gym.training.algorithms import ALGORITHMS, algorithm

__all__ = ["ALGOS", "build_model", "check_settings", "train", "main"]

ALGOS = tuple(ALGORITHMS)
"""The model classes this trainer builds (:mod:`softarm_gym.training.algorithms`; the learners that use them:
:mod:`softarm_gym.learning`)."""


def build_model(algo: str, run_dir: Path, config: dict, train_env: Any, resume: bool) -> tuple[Any, Any]:
    """The model of a run and its (normalized) training env, new or resumed from ``run_dir``."""
    from stable_baselines3.common.vec_env import VecNormalize

    from softarm_gym.policies.learned import check_model_matches

    spec = algorithm(algo)
    cls = spec.model_class()
    if resume:
        _warn_unpickling(run_dir, algo)
        train_env = VecNormalize.load(str(run_dir / "last_vecnormalize.pkl"), train_env)
        model = cls.load(run_dir / "last.zip", env=train_env, device="cpu")
        check_model_matches(model, train_env, config, config["env_kwargs"].get("control_mode"))
        if spec.off_policy and (run_dir / "replay_buffer.pkl").is_file():
            model.load_replay_buffer(run_dir / "replay_buffer.pkl")
        print(f"resuming at {model.num_timesteps} of {config['total_timesteps']} steps")
        return model, train_env
    hp = dict(config["hyperparameters"])
    policy_kwargs = hp.pop("policy_kwargs", {})
    # Observations mix metres, 1/m and radians: normalize them (statistics saved with the model).
    # SAC's entropy tuning expects raw reward scales, so only PPO normalizes rewards.
    train_env = VecNormalize(train_env, norm_obs=True, norm_reward=not spec.off_policy, gamma=hp.get("gamma", 0.99))
    model = cls(
        spec.policy,
        train_env,
        seed=config["seed"],
        device="cpu",
        verbose=0,
        tensorboard_log=str(run_dir / "tb"),
        policy_kwargs=policy_kwargs,
        **hp,
    )
    return model, train_env


def _warn_unpickling(run_dir: Path, algo: str) -> None:
    """``--resume`` is the opt-in to unpickle a run's checkpoint: say so, naming each file."""
    import warnings

    names = ["last.zip", "last_vecnormalize.pkl", *(["replay_buffer.pkl"] if algorithm(algo).off_policy else [])]
    for name in names:
        if (run_dir / name).is_file():
            warnings.warn(f"unpickling {run_dir / name} (--resume): only do this for runs you made", stacklevel=3)


def train(
    algo: str,
    argv: list[str] | None = None,
    prog: str | None = None,
    algos: list[str] | None = None,
    learner: str | None = None,
) -> Path:
    """Run (or resume) one training run from command-line arguments; returns its run directory.
    ``prog`` and ``algos`` (the ``--algo`` choices) are for the help of ``softarm-gym train``; ``learner``, the
    ``--algo`` name the user gave (the resume hint after an interrupt names it)."""
    algorithm(algo)  # a clear error for an unknown name, before anything is made
    from softarm_gym.training.runs import (
        make_run_dir,
        make_train_eval_envs,
        resumed_run,
        run_config,
        standard_callbacks,
        train_parser,
    )

    args = train_parser(__doc__, prog=prog or f"softarm-gym train --algo {algo}", algos=algos).parse_args(argv)
    _check_env_id(args.env)
    require("stable_baselines3", "train")  # after --help and bad arguments: they need no SB3
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)  # the env workers use the cores; a small MLP gains nothing from threads
    if args.resume:
        run_dir, config = resumed_run(args, algo)
    else:  # every setting checked before the run directory exists: a mistake leaves nothing behind
        config = run_config(args, algo)
        check_settings(algo, config)
        run_dir = make_run_dir(args, config)
    print(f"run directory: {run_dir}")
    train_env, eval_env = make_train_eval_envs(config, run_dir)
    model, train_env = build_model(algo, run_dir, config, train_env, bool(args.resume))
    eval_env = VecNormalize(eval_env, norm_obs=True, norm_reward=False, training=False)
    remaining = config["total_timesteps"] - model.num_timesteps
    if remaining > 0:
        bar = contextlib.nullcontext() if args.no_progress else _progress.progress(remaining, f"train {algo}", "step")
        try:
            with bar:  # the package's one progress style (tqdm), as the suite's, not SB3's rich bar
                model.learn(
                    remaining,
                    callback=standard_callbacks(args, run_dir, eval_env, config["n_envs"], total_timesteps=remaining),
                    progress_bar=False,
                    reset_num_timesteps=not args.resume,
                    tb_log_name=algo,
                )
        except KeyboardInterrupt:  # Ctrl-C: keep what was learned, as SB3's checkpoint callbacks would
            _save_interrupted(model, algo, run_dir, learner or algo)
            raise
    if algorithm(algo).off_policy:
        model.save_replay_buffer(run_dir / "replay_buffer.pkl")
    print(f"done: {model.num_timesteps} steps; checkpoint {run_dir / 'last.zip'}")
    train_env.close()
    eval_env.close()
    return run_dir


def _save_interrupted(model: Any, algo: str, run_dir: Path, learner: str) -> None:
    """The checkpoint at an interrupt (``last.zip`` and the pickle-free ``last_policy``, atomically), and how to
    go on from it."""
    from softarm_gym.training.runs import save_checkpoint

    save_checkpoint(model, run_dir, "last")
    if algorithm(algo).off_policy:
        model.save_replay_buffer(run_dir / "replay_buffer.pkl")
    print(
        f"interrupted at {model.num_timesteps} steps: saved {run_dir / 'last.zip'}; go on with\n"
        f"  softarm-gym train --algo {learner} --resume {run_dir}",
        file=sys.stderr,
        flush=True,
    )


def check_settings(algo: str, config: dict[str, Any]) -> None:
    """A new run's env options and hyperparameters, checked before anything is made: each mistake is one
    ``ValueError`` naming the option (an unknown hyperparameter with the nearest names)."""
    import gymnasium as gym

    cls = algorithm(algo).model_class()  # a missing extra is named here
    hp = config["hyperparameters"]
    accepted = inspect.signature(cls.__init__).parameters
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in accepted.values()):
        names = sorted(
            set(accepted) - {"self", "policy", "env", *_SET_BY_TRAINER} - {n for n in accepted if n[0] == "_"}
        )
        for key in hp:
            if key in _SET_BY_TRAINER:
                raise ValueError(f"--hp {key}: set by the trainer (--seed, the run directory), not a hyperparameter")
            if key not in accepted:
                close = difflib.get_close_matches(key, names, 3)
                hint = f"did you mean {' or '.join(close)}?" if close else f"{cls.__name__} takes {', '.join(names)}"
                raise ValueError(f"--hp {key}: not a hyperparameter of {cls.__name__} (--algo {algo}); {hint}")
    env = gym.make(config["env_id"], **config["env_kwargs"])  # a bad control mode or env option, named
    env.close()


_SET_BY_TRAINER = ("seed", "device", "verbose", "tensorboard_log")
"""Model arguments :func:`build_model` sets itself."""


def _check_env_id(env_id: str) -> None:
    """An unknown id, or one without a training config, named as the option before anything is made."""
    import gymnasium as gym

    import softarm_gym  # noqa: F401 (registers the ids)
    from softarm_gym.training.runs import CONFIG_DIR, config_path

    if env_id not in gym.registry:
        close = difflib.get_close_matches(env_id, [k for k in gym.registry if k.startswith("SoftArm-")], 3)
        hint = f"did you mean {' or '.join(close)}?" if close else "see gymnasium.registry"
        raise ValueError(f"--env {env_id!r} is not a registered env id; {hint}")
    env = gym.make(env_id)
    goal = isinstance(env.observation_space, gym.spaces.Dict)
    env.close()
    if goal:  # the pickle-free policy format and the package's envs are Box observations
        raise ValueError(
            f"--env {env_id} has a goal (Dict) observation: train it with hindsight replay through rl-zoo3, "
            f"python -m rl_zoo3.train --algo sac --env {env_id} --gym-packages softarm_gym "
            "--conf-file softarm_gym.training.zoo.sac (docs/training.md)"
        )
    try:
        config_path(env_id)
    except FileNotFoundError:
        have = sorted(p.stem for p in CONFIG_DIR.glob("*.toml"))
        raise ValueError(
            f"--env {env_id}: no training config for it (configs: {', '.join(have)}; their tiers and -Rig twins "
            "share them); give another env, or train it from Python with your own config folder"
        ) from None


def main(argv: list[str] | None = None) -> None:
    """``softarm-gym train --algo NAME [training options]``: NAME is a registered Stable-Baselines3 learner
    (:mod:`softarm_gym.learning`: ``ppo``, ``sac``, ``residual_ppo`` = ``ppo --residual 0.2``, or one of yours)."""
    import argparse

    from softarm_gym.training.learners.sb3 import sb3_learners

    os.environ.setdefault("MUJOCO_GL", "egl")
    methods = sb3_learners()
    p = argparse.ArgumentParser(prog="softarm-gym train", add_help=False)
    p.add_argument("--algo", choices=sorted(methods), default="ppo")
    known, rest = p.parse_known_args(argv)
    method = methods[known.algo]
    train(method.algorithm, method.arguments() + rest, "softarm-gym train", sorted(methods), learner=known.algo)


if __name__ == "__main__":
    main()
