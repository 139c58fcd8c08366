"""Record and compare reference trajectories: the proof that a refactor changed no number.

    python -m softarm_gym.evaluation.trajectories record before.npz     # on the old commit
    python -m softarm_gym.evaluation.trajectories record after.npz      # on the new one
    python -m softarm_gym.evaluation.trajectories compare before.npz after.npz

The recording holds, for the classical baseline on the three tasks and for
seeded random actions in every control mode of every task, each step's
observation, reward and every numeric info value, all in float64. The classical
runs use the design-nominal calibration (``ArmCalibration.nominal``), the map the
baseline assumed before it calibrated itself, so they also prove that the
controller machinery is unchanged; the last runs are on the ``-Rig-v0`` ids, the
classical one calibrating itself through the backend; then every tiered id and its rig
twin, the paper's stack (``segment_control="paper"``) on both models, a rig pool, the tuned
stack (``ClassicalPolicy(env)``'s) on both models, and the native vector env (4 arms in 2 processes,
random actions and the classical controller over all arms at once). The other classical runs keep the
id's own stack.
``compare`` demands exact equality (bit-identical, NaN equal to NaN) and
names the first difference. The set of runs is fixed here; changing it
invalidates older recordings, so add runs only at the end.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import softarm_gym  # registers the ids
from softarm_gym._cli import command_parser

__all__ = ["RUNS", "record", "compare", "main"]

RUNS: tuple[tuple[str, str, str, int, dict], ...] = (
    # (name, env id, policy, steps, env kwargs)
    ("classical-reach", "SoftArm-Reach-v0", "classical", 120, {}),
    ("classical-path", "SoftArm-PathTrack-v0", "classical", 200, {"path": "L"}),
    ("classical-curvature", "SoftArm-Curvature-v0", "classical", 120, {"control_mode": "curvature"}),
    ("classical-piston-reach", "SoftArm-Reach-v0", "classical", 80, {"control_mode": "piston"}),
    *(
        (f"random-{mode}-{env_id}", env_id, "random", 130, {"control_mode": mode})
        for env_id in ("SoftArm-Reach-v0", "SoftArm-PathTrack-v0", "SoftArm-Curvature-v0")
        for mode in ("curvature", "piston", "voltage")
    ),
    # rig-grade physics: friction, hysteresis, creep, marker effects; the baseline calibrating itself
    *(
        (f"random-rig-{env_id}", env_id, "random", 100, {})
        for env_id in ("SoftArm-Reach-Rig-v0", "SoftArm-PathTrack-Rig-v0", "SoftArm-Curvature-Rig-v0")
    ),
    ("classical-auto-reach-rig", "SoftArm-Reach-Rig-v0", "classical-auto", 120, {}),
    # the difficulty tiers (v1)
    ("classical-auto-reach-medium-rig", "SoftArm-Reach-Medium-Rig-v1", "classical-auto", 60, {}),
    ("random-path-hard", "SoftArm-PathTrack-Hard-v1", "random", 60, {}),
    # every tiered id and its rig twin; the paper's stack on both models; a rig pool
    *(
        (f"random-{env_id}", env_id, "random", 25, {})
        for tiered in softarm_gym.TIERED_ENV_IDS
        for env_id in (tiered, tiered.replace("-v1", "-Rig-v1"))
    ),
    ("classical-paper-reach", "SoftArm-Reach-v0", "classical", 100, {"segment_control": "paper"}),
    ("classical-paper-reach-rig", "SoftArm-Reach-Rig-v0", "classical", 100, {"segment_control": "paper"}),
    ("classical-auto-reach-pool", "SoftArm-Reach-Rig-v0", "classical-auto", 60, {"rig_pool": 2}),
    # the tuned classical stack (what ClassicalPolicy(env) runs), ideal and rig-grade
    ("classical-tuned-reach", "SoftArm-Reach-v0", "classical-tuned", 100, {}),
    ("classical-tuned-reach-rig", "SoftArm-Reach-Rig-v0", "classical-tuned", 100, {}),
    # The native vector env (4 arms, 2 processes, same-step autoreset) and the classical controller over
    # all its arms at once (one IK batch).
    ("vector-random-reach-rig", "SoftArm-Reach-Medium-Rig-v1", "vector-random", 150, {}),
    ("vector-classical-reach", "SoftArm-Reach-Medium-v1", "vector-classical", 150, {}),
    ("vector-classical-reach-rig", "SoftArm-Reach-Medium-Rig-v1", "vector-classical", 150, {}),
    ("vector-classical-path", "SoftArm-PathTrack-Medium-v1", "vector-classical", 100, {}),
)


def _numeric_items(prefix: str, value) -> Iterator[tuple[str, np.ndarray]]:
    if isinstance(value, dict):
        for key in sorted(value):
            yield from _numeric_items(f"{prefix}.{key}", value[key])
        return
    array = np.asarray(value)
    if array.dtype.kind in "biuf":
        yield prefix, array.astype(np.float64).ravel()


def _run(env_id: str, policy_name: str, steps: int, kwargs: dict, seed: int = 0) -> dict[str, np.ndarray]:
    from softarm_gym.control.calibration import ArmCalibration
    from softarm_gym.control.classical import ClassicalPolicy, RandomPolicy

    env = gym.make(env_id, **kwargs)
    base: Any = env.unwrapped
    b = base.backend
    nominal = ArmCalibration.nominal(b.n_segments, b.segment_length, b.stroke)
    if policy_name == "random":
        policy: Any = RandomPolicy(env, seed=seed)
    else:
        stack = "tuned" if policy_name == "classical-tuned" else "env"  # "env": the stack of the id
        policy = ClassicalPolicy(env, nominal if policy_name == "classical" else None, stack=stack)
    columns: dict[str, list[np.ndarray]] = {}
    obs, info = env.reset(seed=seed)
    for step in range(steps):
        flat = obs["observation"] if isinstance(obs, dict) else obs  # a goal env's Dict (random actions only)
        action, _ = policy.predict(flat, episode_start=np.array([step == 0]))
        obs, reward, terminated, truncated, info = env.step(action)
        row = {"obs": obs, "reward": reward, "terminated": terminated, "info": info}
        for key, values in _numeric_items("", row):
            columns.setdefault(key, []).append(values)
        if terminated or truncated:
            obs, info = env.reset()
    env.close()
    return {key: np.concatenate(values) for key, values in columns.items()}


def _run_vector(env_id: str, policy_name: str, steps: int, kwargs: dict, seed: int = 0) -> dict[str, np.ndarray]:
    """:func:`_run` on 4 arms of the native vector env: observations, rewards, ends and final observations."""
    from gymnasium.vector import AutoresetMode

    from softarm_gym.control.classical import ClassicalPolicy, RandomPolicy

    venv = gym.make_vec(env_id, num_envs=4, workers=2, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    base = venv.envs[0]  # type: ignore[attr-defined]
    policy: Any = RandomPolicy(base, seed=seed)
    if policy_name == "vector-classical":  # every arm keeps its own (nominal) calibration
        policy = ClassicalPolicy(base, calibration="env", stack="env")
    columns: dict[str, list[np.ndarray]] = {}
    obs, _ = venv.reset(seed=seed)
    starts = np.ones(4, dtype=bool)
    for _ in range(steps):
        actions, _ = policy.predict(obs, episode_start=starts)
        obs, rewards, terminated, truncated, info = venv.step(actions)
        starts = terminated | truncated
        ended = [np.asarray(o, dtype=np.float64) for o in info.get("final_obs", ()) if o is not None]
        final = np.concatenate(ended) if ended else np.zeros(0)
        row = {"obs": obs, "reward": rewards, "terminated": terminated, "final_obs": final}
        for key, values in _numeric_items("", row):
            columns.setdefault(key, []).append(values)
    venv.close()
    return {key: np.concatenate(values) for key, values in columns.items()}


def record(path: Path | str) -> int:
    """Run every entry of :data:`RUNS` and save the columns to ``path`` (npz); returns the value count."""
    arrays = {}
    for name, env_id, policy, steps, kwargs in RUNS:
        run = _run_vector if policy.startswith("vector-") else _run
        for key, values in run(env_id, policy, steps, kwargs).items():
            arrays[f"{name}/{key}"] = values
    np.savez_compressed(path, allow_pickle=False, **arrays)
    return sum(a.size for a in arrays.values())


def compare(before: Path | str, after: Path | str) -> list[str]:
    """Differences between two recordings (empty: bit-identical)."""
    a, b = np.load(before, allow_pickle=False), np.load(after, allow_pickle=False)
    problems = [f"{key}: only in {before}" for key in sorted(set(a.files) - set(b.files))]
    problems += [f"{key}: only in {after}" for key in sorted(set(b.files) - set(a.files))]
    for key in sorted(set(a.files) & set(b.files)):
        x, y = a[key], b[key]
        if x.shape != y.shape:
            problems.append(f"{key}: {x.size} values against {y.size}")
        elif not np.array_equal(x.view(np.uint64), y.view(np.uint64)):
            i = int(np.flatnonzero(x.view(np.uint64) != y.view(np.uint64))[0])
            problems.append(f"{key}: first difference at value {i}: {x[i]!r} against {y[i]!r}")
    return problems


def main(argv: list[str] | None = None) -> None:
    parser = command_parser("python -m softarm_gym.evaluation.trajectories", __doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("record").add_argument("out")
    p = sub.add_parser("compare")
    p.add_argument("before")
    p.add_argument("after")
    args = parser.parse_args(argv)
    if args.command == "record":
        print(f"recorded {record(args.out)} values to {args.out}")
        return
    problems = compare(args.before, args.after)
    if problems:
        print("\n".join(problems))
        sys.exit(1)
    total = sum(v.size for v in np.load(args.before).values())
    print(f"bit-identical: {total} values in {len(np.load(args.before).files)} columns")


if __name__ == "__main__":
    main()
