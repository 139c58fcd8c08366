"""Training throughput against the env's own: ``softarm-gym speed --training``.

    softarm-gym speed --training                 # both reach ids, every learner; about 6 minutes
    softarm-gym speed --training --quick         # one pair of chunks a learner; under 3 minutes
    softarm-gym speed --training --off-policy    # the off-policy candidates at one UTD (how sac_jax was chosen)

For each env id and each learner, the learner's own training setup (its config table, arms, workers,
residual, rig pool: what ``softarm-gym train`` builds) is timed in chunks of env steps, interleaved with
chunks of random actions through a twin of the same vector env (same id, arms, workers), after a warm-up
(the first rollout, the off-policy learner's ``learning_starts`` and its first updates, a residual's
calibration of its arms: each ideal arm at its first episode, each rig-pool arm once for all). ``ratio``
is training steps/s over env-only steps/s, the median over the interleaved pairs: these machines are
shared and noisy, so compare ratios measured in one run. The profile splits the training chunks' wall
time into the env (the vector env's steps and resets), the residual's classical half (it runs inside the
vector env, each process for its own arms: this process's share, the worker's running beside it), the
policy forward while collecting, the updates, and the rest (SB3's Python: buffers, normalization,
callbacks).

Behaviour cloning has no env in its loop: its row is samples/s of ``fit_epoch`` on a dataset of the
env's shapes and of 200 episodes' size (its cost does not depend on the values).
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym._cli import command_parser

__all__ = ["learner_throughput", "bc_throughput", "off_policy_comparison", "run", "main"]

ENV_IDS = ("SoftArm-Reach-Medium-v1", "SoftArm-Reach-Medium-Rig-v1")
LEARNERS = ("ppo", "residual_ppo", "sac_jax")
PARTS = ("env", "classical", "policy", "update", "glue")


class _Clock:
    """Wall seconds spent in each instrumented part."""

    def __init__(self) -> None:
        self.spent = dict.fromkeys(PARTS, 0.0)

    def wrap(self, owner: Any, method: str, part: str) -> None:
        """Time every call of ``owner.method`` (an instance attribute shadows the bound method)."""
        inner = getattr(owner, method)

        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.spent[part] += time.perf_counter() - start

        setattr(owner, method, timed)

    def reset(self) -> None:
        self.spent = dict.fromkeys(PARTS, 0.0)


def _setup(learner_name: str, env_id: str, runs: Path) -> tuple[Any, dict[str, Any]]:
    """The learner's model on its training env, built as ``softarm-gym train`` builds it."""
    from softarm_gym.learning import TrainRequest, learner
    from softarm_gym.training.learners.sb3 import SB3Learner
    from softarm_gym.training.runs import make_vec_env, prepare_run, train_parser
    from softarm_gym.training.train import build_model

    method = learner(learner_name)
    if not isinstance(method, SB3Learner):
        raise ValueError(f"{learner_name} does not train through softarm-gym train")
    realism = "rig" if "-Rig-" in env_id else "ideal"
    request = TrainRequest(env_id, 0, 0, runs / learner_name, realism=realism)
    argv = ["--env", env_id, "--runs", str(runs), "--run-name", f"{learner_name}-{env_id}"]
    args = train_parser("").parse_args(argv + method.extra_arguments(request))
    run_dir, config = prepare_run(args, method.algorithm)
    train_env = make_vec_env(
        config["env_id"], config["env_kwargs"], config["n_envs"], 0, config["residual"], None, config["workers"]
    )
    model, _ = build_model(method.algorithm, run_dir, config, train_env, resume=False)
    return model, config


def _twin(config: dict[str, Any]) -> Any:
    """The vector env the learner trains on, without the learner or a residual's classical half: same id,
    arms and workers. It keeps the nominal static map: a calibrated one costs nothing per step, and a
    residual's arms are calibrated at their first episodes only, in the warm-up."""
    from softarm_gym.training.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(
        config["env_id"], config["n_envs"], workers=min(config["workers"], config["n_envs"]), **config["env_kwargs"]
    )
    venv.seed(1)
    venv.reset()
    return venv


def _find(venv: Any, cls: type) -> Any:
    """The wrapper of class ``cls`` in a stack of SB3 VecEnv wrappers, or None."""
    while not isinstance(venv, cls):
        venv = getattr(venv, "venv", None)
        if venv is None:
            return None
    return venv


def _instrument(model: Any, clock: _Clock) -> Any:
    """Time the model's parts; returns the vector env, whose classical half (run inside its steps) is read
    from its own counter."""
    from softarm_gym.training.sb3 import SB3VecEnv

    env = _find(model.get_env(), SB3VecEnv)
    clock.wrap(env, "step_wait", "env")
    clock.wrap(env, "reset", "env")
    if hasattr(model, "_sample_action"):  # off-policy: the actor's forward and the action scaling
        clock.wrap(model, "_sample_action", "policy")
    else:
        clock.wrap(model.policy, "forward", "policy")
    clock.wrap(model, "train", "update")
    return env.venv


def _env_only(venv: Any, steps: int, rng: np.random.Generator) -> float:
    n, size = venv.num_envs, venv.action_space.shape[0]
    start = time.perf_counter()
    for _ in range(max(steps // n, 1)):
        venv.step(rng.uniform(-1, 1, (n, size)).astype(np.float32))
    return max(steps // n, 1) * n / (time.perf_counter() - start)


def _warmup_steps(model: Any, config: dict[str, Any]) -> int:
    n_envs = config["n_envs"]
    if hasattr(model, "learning_starts"):  # off-policy: past the random phase, into the updates
        return model.learning_starts + 8 * n_envs * max(int(getattr(model.train_freq, "frequency", 1)), 1)
    return model.n_steps * n_envs  # one rollout and its update


def learner_throughput(learner_name: str, env_id: str, chunk: int = 8192, repeats: int = 3) -> dict[str, Any]:
    """Training and env-only steps/s of ``learner_name`` on ``env_id``, interleaved, with the profile."""
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        model, config = _setup(learner_name, env_id, Path(tmp))
        twin = _twin(config)
        try:
            model.learn(_warmup_steps(model, config))
            _env_only(twin, chunk // 4, rng)
            clock = _Clock()
            venv = _instrument(model, clock)
            classical_before = venv.residual_seconds
            train_rates, env_rates, wall = [], [], 0.0
            for _ in range(repeats):
                env_rates.append(_env_only(twin, chunk, rng))
                before, start = model.num_timesteps, time.perf_counter()
                model.learn(chunk, reset_num_timesteps=False)
                elapsed = time.perf_counter() - start
                wall += elapsed
                train_rates.append((model.num_timesteps - before) / elapsed)
            classical = venv.residual_seconds - classical_before
        finally:
            twin.close()
            model.get_env().close()
    # The classical half runs inside the env's steps, each process for its arms: this process's share is
    # taken out of the env's time (the worker's runs beside it).
    clock.spent["classical"] = classical
    clock.spent["env"] -= clock.spent["classical"]
    clock.spent["glue"] = max(wall - sum(clock.spent.values()), 0.0)
    ratios = [t / e for t, e in zip(train_rates, env_rates, strict=True)]
    hp = config["hyperparameters"]
    return {
        "learner": learner_name,
        "env_id": env_id,
        "arms": config["n_envs"],
        "workers": config["workers"],
        "utd": _utd(hp, config["n_envs"]) if "gradient_steps" in hp else None,
        "env_only_steps_per_s": statistics.median(env_rates),
        "train_steps_per_s": statistics.median(train_rates),
        "ratio": statistics.median(ratios),
        "profile": {part: spent / wall for part, spent in clock.spent.items()},
    }


def _utd(hp: dict[str, Any], n_envs: int) -> float:
    """Gradient steps per env step."""
    train_freq = hp.get("train_freq", 1)
    return hp.get("gradient_steps", 1) / (n_envs * (train_freq if isinstance(train_freq, int) else 1))


def _size(space: Any) -> int:
    assert space.shape is not None and len(space.shape) == 1, "the envs' spaces are flat Boxes"
    return int(space.shape[0])


def bc_throughput(env_id: str, episodes: int = 200, epochs: int = 3) -> dict[str, Any]:
    """Samples/s of behaviour cloning's epochs (``fit_epoch``) on ``episodes`` episodes of ``env_id``'s shapes."""
    import gymnasium as gym
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    from softarm_gym.offline.bc import BCSettings, fit_epoch

    cfg = BCSettings()
    env = gym.make(env_id, control_mode="curvature")
    assert env.spec is not None and env.spec.max_episode_steps is not None, "a registered id with a time limit"
    steps = episodes * env.spec.max_episode_steps
    obs_size, act_size = _size(env.observation_space), _size(env.action_space)
    rng = np.random.default_rng(0)
    x = torch.as_tensor(rng.normal(size=(steps, obs_size)), dtype=torch.float32)
    y = torch.as_tensor(rng.uniform(-1, 1, (steps, act_size)), dtype=torch.float32)
    policy = ActorCriticPolicy(
        env.observation_space, env.action_space, lambda _: cfg.learning_rate, net_arch=list(cfg.net_arch)
    )
    env.close()
    optimizer = torch.optim.Adam(policy.parameters(), lr=cfg.learning_rate)
    start = time.perf_counter()
    for _ in range(epochs):
        fit_epoch(policy, optimizer, x, y, cfg.batch_size, rng)
    elapsed = time.perf_counter() - start
    return {
        "learner": "bc",
        "env_id": env_id,
        "samples": steps,
        "samples_per_s": epochs * steps / elapsed,
        "s_per_epoch": elapsed / epochs,
    }


OFF_POLICY = {
    "SB3 SAC (torch)": ("stable_baselines3", "SAC"),
    "sbx SAC (JAX)": ("sbx", "SAC"),
    "sbx TQC (JAX)": ("sbx", "TQC"),
    "sbx CrossQ (JAX)": ("sbx", "CrossQ"),
}
"""The off-policy candidates, each at the ``sac_jax`` table's hyperparameters (CrossQ: no target network)."""


def off_policy_comparison(env_id: str = ENV_IDS[0], chunk: int = 8192) -> list[dict[str, Any]]:
    """Training steps/s of each candidate of :data:`OFF_POLICY` at the ``sac_jax`` table's UTD, arms and
    workers, each against env-only steps/s of a twin of its vector env measured beside it."""
    import importlib

    from stable_baselines3.common.vec_env import VecNormalize

    from softarm_gym.training.runs import load_config, make_vec_env

    hp = load_config(env_id, "sac_jax")
    n_envs, workers = hp.pop("n_envs"), hp.pop("workers")
    hp.pop("total_timesteps")
    env_kwargs = hp.pop("env_kwargs")
    config = {"env_id": env_id, "env_kwargs": env_kwargs, "n_envs": n_envs, "workers": workers, "residual": None}
    rows: list[dict[str, Any]] = []
    rng = np.random.default_rng(0)
    for label, (module, name) in OFF_POLICY.items():
        try:
            cls = getattr(importlib.import_module(module), name)
        except ImportError:
            rows.append({"learner": label, "missing": module})
            continue
        kwargs = {**hp, "policy_kwargs": dict(hp.get("policy_kwargs", {}))}  # a model may add its own keys
        if name == "CrossQ":
            kwargs.pop("tau")
        train_env = VecNormalize(make_vec_env(env_id, env_kwargs, n_envs, 0, None, None, workers), norm_reward=False)
        model, twin = cls("MlpPolicy", train_env, seed=0, **kwargs), _twin(config)
        try:
            model.learn(model.learning_starts + 8 * n_envs * kwargs["train_freq"])
            env_rate = _env_only(twin, chunk, rng)
            start = time.perf_counter()
            model.learn(chunk, reset_num_timesteps=False)
            rate = chunk / (time.perf_counter() - start)
        finally:
            twin.close()
            train_env.close()
        rows.append(
            {
                "learner": label,
                "utd": _utd(kwargs, n_envs),
                "train_steps_per_s": rate,
                "env_only_steps_per_s": env_rate,
                "ratio": rate / env_rate,
            }
        )
    return rows


@contextmanager
def _quiet() -> Any:
    """SB3 and sbx print nothing at verbose=0; the env's progress bars are off while timing."""
    previous = os.environ.get("SOFTARM_GYM_PROGRESS")
    os.environ["SOFTARM_GYM_PROGRESS"] = "0"
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop("SOFTARM_GYM_PROGRESS")
        else:
            os.environ["SOFTARM_GYM_PROGRESS"] = previous


def run(
    env_ids: tuple[str, ...] = ENV_IDS,
    learners: tuple[str, ...] = LEARNERS,
    quick: bool = False,
    report: Callable[[str], None] = print,
    chunk: int | None = None,
) -> dict[str, Any]:
    """Every learner on every env id, then BC; ``report`` gets each row's line as it is measured."""
    repeats = 1 if quick else 3
    chunk = chunk or (2048 if quick else 8192)
    rows: list[dict[str, Any]] = []
    with _quiet():
        for env_id in env_ids:
            for name in learners:
                rows.append(learner_throughput(name, env_id, chunk, repeats))
                report(_row(rows[-1]))
            rows.append(bc_throughput(env_id, episodes=50 if quick else 200))
            report(_row(rows[-1]))
    return {"chunk": chunk, "repeats": repeats, "rows": rows}


HEADER = (
    "| env id | learner | arms x workers | UTD | env-only steps/s | training steps/s | ratio "
    "| env | classical half | policy | update | glue |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def _row(r: dict[str, Any]) -> str:
    if r["learner"] == "bc":
        return (
            f"| {r['env_id']} | bc | - | - | - | {r['samples_per_s']:.0f} samples/s "
            f"({r['s_per_epoch']:.2f} s an epoch of {r['samples']}) | - | | | | | |"
        )
    shares = " | ".join(f"{100 * r['profile'][p]:.0f} %" for p in PARTS)
    utd = "-" if r["utd"] is None else f"{r['utd']:.2f}"
    return (
        f"| {r['env_id']} | {r['learner']} | {r['arms']} x {r['workers']} | {utd} "
        f"| {r['env_only_steps_per_s']:.0f} | {r['train_steps_per_s']:.0f} | {r['ratio']:.2f} | {shares} |"
    )


def main(argv: list[str] | None = None) -> None:
    p = command_parser("softarm-gym speed --training", __doc__)
    p.add_argument("--quick", action="store_true", help="one pair of chunks per learner, not three")
    p.add_argument("--chunk", type=int, default=None, help="env steps per timed chunk (default 8192; quick 2048)")
    p.add_argument("--env", nargs="+", default=list(ENV_IDS), help="env ids (default: the ideal and rig reach ids)")
    p.add_argument("--learners", nargs="+", default=list(LEARNERS), help="registered learners that train via train")
    p.add_argument("--off-policy", action="store_true", help="time the off-policy candidates instead")
    p.add_argument("--out", default=None, help="write the JSON here")
    args = p.parse_args(argv)
    result: dict[str, Any]
    with _quiet():
        if args.off_policy:
            rows = off_policy_comparison(args.env[0])
            result = {"off_policy": rows}
            print("| learner | UTD | env-only steps/s | training steps/s | ratio |\n|---|---|---|---|---|")
            for r in rows:
                if "missing" in r:
                    print(f"| {r['learner']} | not installed ({r['missing']}) | | | |")
                else:
                    print(
                        f"| {r['learner']} | {r['utd']:.2f} | {r['env_only_steps_per_s']:.0f} "
                        f"| {r['train_steps_per_s']:.0f} | {r['ratio']:.2f} |"
                    )
        else:
            print(HEADER, flush=True)
            report = lambda line: print(line, flush=True)  # noqa: E731
            result = run(tuple(args.env), tuple(args.learners), args.quick, report, args.chunk)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=2))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
