"""Speed benchmark: env steps per second, physics-only cost, env overhead, vector throughput, memory.

    python -m softarm_gym.evaluation.speed                    # every env and control mode; about 3 minutes
    python -m softarm_gym.evaluation.speed --quick            # fewer steps and repeats
    softarm-gym bench --out results/bench.json

For each env id and control mode, in one process on one core:

* ``env_steps_per_cpu_s``: env steps per second of CPU time (``time.process_time``)
  with random actions, through ``gym.make`` (the wrappers users get);
* ``physics_steps_per_cpu_s``: the same number of control periods of raw
  ``mj_step(model, data, nstep)`` on the same model (what the physics alone costs);
* ``overhead``: env time / physics time, the two interleaved in chunks of 50
  steps and the ratio taken per chunk (:func:`env_and_physics`), because these
  machines are shared and noisy: compare ratios measured in one run, not
  absolute numbers across runs. Each figure is the median of ``--repeats`` runs.

The rig-grade step (``realism="rig"``: friction actuators, the elastomer, marker
effects, an instance drawn at every reset) against the ideal one, for each env in
curvature mode, interleaved in chunks (:func:`rig_vs_ideal`): ``rig_step_ratio``.

Then, for SoftArm-Reach-v0 in curvature mode, total env steps per wall second of
the native vector env (``gym.make_vec``, 16 arms) with 1, 2, 4 worker processes,
with one process and 2 physics threads, with 8 arms and 2 workers, and of
Gymnasium's ``AsyncVectorEnv`` with 2 processes, each as a multiple of a single
env run interleaved with it in chunks (:func:`vector_vs_single`); and the
resident memory one env adds.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, TypeVar

import gymnasium as gym
import mujoco
import numpy as np

import softarm_gym
from softarm_gym import _progress
from softarm_gym._cli import command_parser

T = TypeVar("T")

__all__ = [
    "env_speed",
    "env_and_physics",
    "rig_vs_ideal",
    "vector_speed",
    "vector_vs_single",
    "memory_per_env",
    "run",
    "main",
]

MODES = ("curvature", "piston", "voltage")


def _shape(space: gym.Space) -> tuple[int, ...]:
    assert space.shape is not None, "the envs' spaces are Boxes"
    return space.shape


VECTOR_ID = "SoftArm-Reach-v0"


def env_speed(env_id: str, mode: str, steps: int, seed: int = 0, clock=time.process_time) -> float:
    """Env steps per second (CPU time by default) with random actions (resets included at episode ends)."""
    env = gym.make(env_id, control_mode=mode)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, *_shape(env.action_space))).astype(np.float32)
    env.reset(seed=seed)
    env.step(actions[0])  # warm-up (numba kernel load, first allocations)
    start = clock()
    _run_env(env, actions)
    elapsed = clock() - start
    env.close()
    return steps / elapsed


def _run_env(env: gym.Env, actions: np.ndarray) -> None:
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()


def env_and_physics(env_id: str, mode: str, steps: int, chunk: int = 50, seed: int = 0) -> tuple[float, float, float]:
    """``(env steps per CPU s, physics-only periods per CPU s, overhead)`` measured interleaved.

    The env (through ``gym.make``, random actions) and raw ``mj_step(model, data, nstep)``
    on a second ``MjData`` of the same model alternate in chunks of ``chunk`` steps, so
    both see the same machine conditions; the overhead is the median over chunks of
    env time / physics time (on a shared VM the speed drifts by tens of percent within
    seconds, so ratios of separate runs are much noisier).
    """
    env = gym.make(env_id, control_mode=mode)
    backend = env.unwrapped.backend  # type: ignore[attr-defined]
    model = backend.model
    data = mujoco.MjData(model)
    ids = [model.actuator(f"seg{i}_moment").id for i in range(backend.n_segments)]
    nstep = backend.physics_steps
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, *_shape(env.action_space))).astype(np.float32)
    moments = rng.uniform(-0.05, 0.05, (steps, len(ids)))
    env.reset(seed=seed)
    _run_env(env, actions[:chunk])  # warm-up (numba kernel load, first allocations)
    env_time = physics_time = 0.0
    ratios = []
    for start in range(0, steps - chunk + 1, chunk):
        t0 = time.process_time()
        _run_env(env, actions[start : start + chunk])
        t1 = time.process_time()
        for k in range(start, start + chunk):
            data.ctrl[ids] = moments[k]
            mujoco.mj_step(model, data, nstep)
        t2 = time.process_time()
        env_time += t1 - t0
        physics_time += t2 - t1
        if t2 > t1:
            ratios.append((t1 - t0) / (t2 - t1))
    env.close()
    n = len(ratios) * chunk
    return n / env_time, n / physics_time, statistics.median(ratios)


def rig_vs_ideal(env_id: str, steps: int, chunk: int = 50, seed: int = 0) -> float:
    """CPU time of a rig-grade env step over an ideal one (``gym.make``, curvature mode, random
    actions, resets included), the two run interleaved in chunks; the median of the chunk ratios."""
    envs = [gym.make(env_id, control_mode="curvature", realism=r) for r in ("ideal", "rig")]
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, *_shape(envs[0].action_space))).astype(np.float32)
    for env in envs:
        env.reset(seed=seed)
        _run_env(env, actions[:chunk])  # warm-up
    ratios = []
    for start in range(0, steps - chunk + 1, chunk):
        times = []
        for env in envs:
            t0 = time.process_time()
            _run_env(env, actions[start : start + chunk])
            times.append(time.process_time() - t0)
        if times[0] > 0:
            ratios.append(times[1] / times[0])
    for env in envs:
        env.close()
    return statistics.median(ratios)


def _make_vector(num_envs: int, workers: int, threads: int, processes: int | None, env_id: str) -> gym.vector.VectorEnv:
    if processes is not None:
        return gym.make_vec(env_id, num_envs=processes, vectorization_mode="async")
    return gym.make_vec(env_id, num_envs=num_envs, workers=workers, num_threads=threads)


def vector_speed(
    steps: int,
    num_envs: int = 16,
    workers: int = 1,
    threads: int = 1,
    processes: int | None = None,
    env_id: str = VECTOR_ID,
) -> float:
    """Total env steps per wall second: the native vector env (``workers`` processes with
    ``threads`` physics threads each), or (``processes`` given) Gymnasium's ``AsyncVectorEnv``
    with that many worker processes, one env each."""
    envs = _make_vector(num_envs, workers, threads, processes, env_id)
    envs.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, *_shape(envs.action_space))).astype(np.float32)
    envs.step(actions[0])
    start = time.perf_counter()
    for a in actions:
        envs.step(a)
    elapsed = time.perf_counter() - start
    envs.close()
    return envs.num_envs * steps / elapsed


def vector_vs_single(
    single_steps: int,
    num_envs: int = 16,
    workers: int = 1,
    threads: int = 1,
    processes: int | None = None,
    chunk: int = 100,
    env_id: str = VECTOR_ID,
) -> tuple[float, float, float]:
    """``(vector env steps per wall s, single env steps per wall s, vector / single)``, interleaved.

    A single env (curvature mode, ``gym.make``) and the vector env (as in
    :func:`vector_speed`) alternate: ``chunk`` single-env steps, then about as
    many arm-steps of the vector env; the ratio is the median over chunk pairs
    (as :func:`env_and_physics`: both see the same machine conditions).
    """
    single = gym.make(env_id, control_mode="curvature")
    envs = _make_vector(num_envs, workers, threads, processes, env_id)
    rng = np.random.default_rng(0)
    chunks = max(single_steps // chunk, 1)
    vector_chunk = max(chunk // envs.num_envs, 2)
    actions = rng.uniform(-1, 1, (chunks * chunk, *_shape(single.action_space))).astype(np.float32)
    vector_actions = rng.uniform(-1, 1, (chunks * vector_chunk, *_shape(envs.action_space))).astype(np.float32)
    single.reset(seed=0)
    envs.reset(seed=0)
    _run_env(single, actions[:chunk])  # warm-up
    for a in vector_actions[:vector_chunk]:
        envs.step(a)
    single_time = vector_time = 0.0
    ratios = []
    for c in range(chunks):
        t0 = time.perf_counter()
        _run_env(single, actions[c * chunk : (c + 1) * chunk])
        t1 = time.perf_counter()
        for a in vector_actions[c * vector_chunk : (c + 1) * vector_chunk]:
            envs.step(a)
        t2 = time.perf_counter()
        single_time += t1 - t0
        vector_time += t2 - t1
        ratios.append((envs.num_envs * vector_chunk / (t2 - t1)) / (chunk / (t1 - t0)))
    envs.close()
    single.close()
    return envs.num_envs * vector_chunk * chunks / vector_time, chunk * chunks / single_time, statistics.median(ratios)


def _resident_mib() -> float:
    """Current resident set size, MiB (Linux ``/proc/self/statm``; else the peak from getrusage)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


def memory_per_env(count: int = 16) -> float:
    """Resident memory (MiB) added per env: the RSS before and after making and stepping ``count``."""
    gym.make(VECTOR_ID).reset(seed=0)  # import and first-use costs out of the way
    before = _resident_mib()
    envs = [gym.make(VECTOR_ID) for _ in range(count)]
    for e in envs:
        e.reset(seed=0)
        e.step(e.action_space.sample())
    return (_resident_mib() - before) / count


def run(steps: int = 2000, repeats: int = 5, workers: tuple[int, ...] = (1, 2, 4), num_envs: int = 16) -> dict:
    out: dict = {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
        },
        "settings": {"steps": steps, "repeats": repeats, "vector_envs": num_envs},
        "envs": {},
        "vector": {},
    }
    configs = {
        f"native, {num_envs} arms, {w} worker{'s' if w > 1 else ''}": (num_envs, {"workers": w}) for w in workers
    }
    configs[f"native, {num_envs} arms, 1 worker, 2 physics threads"] = (num_envs, {"threads": 2})
    configs["native, 8 arms, 2 workers"] = (8, {"workers": 2})
    configs["AsyncVectorEnv, 2 processes"] = (2, {"processes": 2})
    measurements = (len(softarm_gym.ENV_IDS) * (len(MODES) + 1) + len(configs)) * repeats
    with _progress.progress(measurements, "speed", unit="run"):
        _measure(out, steps, repeats, configs)
    out["memory_mib_per_env"] = round(memory_per_env(), 2)
    return out


def _measure(out: dict, steps: int, repeats: int, configs: dict[str, tuple[int, dict[str, Any]]]) -> None:
    for env_id in softarm_gym.ENV_IDS:
        for mode in MODES:
            runs = [_ticked(env_and_physics(env_id, mode, steps)) for _ in range(repeats)]
            out["envs"][f"{env_id}/{mode}"] = {
                "env_steps_per_cpu_s": round(statistics.median(r[0] for r in runs), 1),
                "physics_steps_per_cpu_s": round(statistics.median(r[1] for r in runs), 1),
                "overhead": round(statistics.median(r[2] for r in runs), 3),
            }
    out["rig_step_ratio"] = {
        env_id: round(statistics.median(_ticked(rig_vs_ideal(env_id, steps)) for _ in range(repeats)), 3)
        for env_id in softarm_gym.ENV_IDS
    }
    for name, (arms, kwargs) in configs.items():
        runs = [_ticked(vector_vs_single(steps // 2, arms, **kwargs)) for _ in range(repeats)]
        out["vector"][name] = {
            "env_steps_per_s": round(statistics.median(r[0] for r in runs), 1),
            "single_env_steps_per_s": round(statistics.median(r[1] for r in runs), 1),
            "vs_single_env": round(statistics.median(r[2] for r in runs), 2),
        }


def _ticked(value: T) -> T:
    _progress.tick()
    return value


_TIMER = """
import json, sys, time
import gymnasium as gym, numpy as np
import softarm_gym
env_id, mode, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
if mode == "vector":  # 8 arms of the native vector env in this process: steps counts arm-steps
    env = gym.make_vec(env_id, num_envs=8, control_mode="curvature")
    steps //= 8
else:
    env = gym.make(env_id, control_mode=mode)
actions = np.random.default_rng(0).uniform(-1, 1, (steps + 1, *env.action_space.shape)).astype(np.float32)
env.reset(seed=0)
env.step(actions[0])  # warm-up: kernel loading, first allocations
start = time.process_time()
for a in actions[1:]:
    _, _, terminated, truncated, _ = env.step(a)
    if mode != "vector" and (terminated or truncated):
        env.reset()
print(json.dumps({"file": softarm_gym.__file__, "cpu_s": time.process_time() - start}))
"""


def _time_tree(root: Path, env_id: str, mode: str, steps: int) -> float:
    """CPU seconds of ``steps`` env steps of the package in checkout ``root``, in a fresh process."""
    env = {**os.environ, "PYTHONPATH": str(root), "SOFTARM_GYM_PROGRESS": "0"}
    out = subprocess.run(
        [sys.executable, "-c", _TIMER, env_id, mode, str(steps)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=root,
    )
    reply = json.loads(out.stdout.strip().splitlines()[-1])
    if not Path(reply["file"]).resolve().is_relative_to(root.resolve()):
        raise RuntimeError(f"{root}: imported {reply['file']} instead (is the package importable from there?)")
    return float(reply["cpu_s"])


def against(other: Path | str, steps: int = 2000, repeats: int = 5) -> dict[str, dict[str, float]]:
    """Env step time of this checkout against another one (e.g. the previous commit in a
    ``git worktree``), every env id and control mode, and 8 arms of the native vector env (``vector``), the
    two interleaved run by run in one invocation; ``ratio`` = this / other CPU time per step (median of
    ``repeats``; above 1 is slower)."""
    this, other = Path(__file__).resolve().parents[2], Path(other).resolve()
    out: dict[str, dict[str, float]] = {}
    cases = [(env_id, mode) for env_id in softarm_gym.ENV_IDS for mode in MODES] + [(VECTOR_ID, "vector")]
    with _progress.progress(len(cases) * repeats, "speed against", unit="pair"):
        _against(out, this, other, steps, repeats, cases)
    return out


def _against(out: dict, this: Path, other: Path, steps: int, repeats: int, cases: list[tuple[str, str]]) -> None:
    for env_id, mode in cases:
        ratios, mine, theirs = [], [], []
        for _ in range(repeats):
            a, b = _time_tree(this, env_id, mode, steps), _ticked(_time_tree(other, env_id, mode, steps))
            ratios.append(a / b)
            mine.append(steps / a)
            theirs.append(steps / b)
        out[f"{env_id}/{mode}"] = {
            "steps_per_cpu_s": round(statistics.median(mine), 1),
            "other_steps_per_cpu_s": round(statistics.median(theirs), 1),
            "ratio": round(statistics.median(ratios), 3),
        }


INFERENCE_ID = "SoftArm-Reach-Medium-Rig-v1"


def inference(steps: int = 200, episodes: int = 3) -> dict[str, float]:
    """CPU time of one ``predict`` per step (the env's own step not counted), the classical controller against
    the shipped learned policy (its classical half included), interleaved episode by episode on the same arms:
    ``ratio`` = learned / classical."""
    import gymnasium as gym

    from softarm_gym.control.classical import ClassicalPolicy
    from softarm_gym.policies.learned import SHIPPED_POLICY, LearnedPolicy, find_model, policy_env_kwargs

    makers: dict[str, Any] = {"classical": ClassicalPolicy, "shipped": lambda env: LearnedPolicy(env, SHIPPED_POLICY)}
    options = {"classical": {}, "shipped": policy_env_kwargs(find_model(SHIPPED_POLICY)[3])}  # its stack and obs
    envs = {name: gym.make(INFERENCE_ID, control_mode="curvature", **options[name]) for name in makers}
    policies = {name: make(envs[name]) for name, make in makers.items()}
    spent = dict.fromkeys(makers, 0.0)
    for episode in range(episodes):
        for name, env in envs.items():
            obs, _ = env.reset(seed=episode)
            for step in range(steps):
                start = time.process_time()
                action, _ = policies[name].predict(obs, episode_start=np.array([step == 0]))
                spent[name] += time.process_time() - start
                obs, *_ = env.step(action)
    for env in envs.values():
        env.close()
    per_step = {f"{name}_ms_per_step": 1e3 * t / (steps * episodes) for name, t in spent.items()}
    return {**per_step, "ratio": spent["shipped"] / spent["classical"]}


def _table(result: dict) -> str:
    lines = ["| env / control mode | env steps/s (CPU) | physics-only steps/s | overhead (x) |", "|---|---|---|---|"]
    for key, r in result["envs"].items():
        lines.append(
            f"| {key} | {r['env_steps_per_cpu_s']:.0f} | {r['physics_steps_per_cpu_s']:.0f} | {r['overhead']:.2f} |"
        )
    lines += ["", "| env (curvature mode) | rig-grade step / ideal step |", "|---|---|"]
    lines += [f"| {env_id} | {ratio:.2f} |" for env_id, ratio in result["rig_step_ratio"].items()]
    lines += [
        "",
        f"| {VECTOR_ID} vector env | env steps/s (wall) | single env (wall) | x single env |",
        "|---|---|---|---|",
    ]
    for name, r in result["vector"].items():
        lines.append(
            f"| {name} | {r['env_steps_per_s']:.0f} | {r['single_env_steps_per_s']:.0f} | {r['vs_single_env']:.2f} |"
        )
    lines.append(f"\nmemory per env: {result['memory_mib_per_env']:.1f} MiB")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    p = command_parser("softarm-gym speed", __doc__)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4], help="processes of the vector env")
    p.add_argument("--num-envs", type=int, default=16, help="arms in the vector env")
    p.add_argument("--quick", action="store_true", help="500 steps, 1 repeat")
    p.add_argument("--out", default=None, help="write the JSON here")
    p.add_argument(
        "--against",
        default=None,
        metavar="CHECKOUT",
        help="time this checkout's env steps against another checkout's (a git worktree), interleaved",
    )
    p.add_argument("--inference", action="store_true", help="the shipped learned policy's per-step cost vs classical")
    p.add_argument(
        "--training",
        action="store_true",
        help="the learners' training steps/s against the env's own (softarm-gym speed --training --help)",
    )
    args = p.parse_args(argv)
    if args.training:  # the learners live above this module; the command line routes it
        p.error("--training runs as 'softarm-gym speed --training' (softarm_gym.leaderboard.throughput)")
    steps, repeats = (500, 1) if args.quick else (args.steps, args.repeats)
    result: dict
    if args.inference:
        result = inference(episodes=1 if args.quick else 3)
        print("| policy | predict, CPU ms per step |\n|---|---|")
        for name in ("classical", "shipped"):
            print(f"| {name} | {result[f'{name}_ms_per_step']:.3f} |")
        print(f"shipped / classical: {result['ratio']:.2f}")
    elif args.against:
        result = {
            "against": str(args.against),
            "steps": steps,
            "repeats": repeats,
            "envs": against(args.against, steps, repeats),
        }
        print("| env / control mode | this (steps/CPU s) | other (steps/CPU s) | time ratio this/other |")
        print("|---|---|---|---|")
        for key, r in result["envs"].items():
            print(f"| {key} | {r['steps_per_cpu_s']:.0f} | {r['other_steps_per_cpu_s']:.0f} | {r['ratio']:.3f} |")
    else:
        result = run(steps, repeats, tuple(args.workers), args.num_envs)
        print(_table(result))
    if args.out:
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
