"""Compare policies on the fixed benchmark suite: the classical baseline, learned models, random.

    softarm-gym compare                      # classical, the paper's stack, the shipped residual PPO, random
    softarm-gym compare --quick              # reduced counts, about a minute
    softarm-gym compare --policies classical runs/SoftArm-Reach-v0__ppo__0__... random
    softarm-gym compare --rerun              # also one rerun recording (.rrd) per policy

(``python baselines/compare.py`` runs the same.)

Policies: ``classical`` (the tuned classical stack, the strongest classical controller: curvature mode),
``classical-piston`` (it runs the outer PI itself), ``paper`` (the paper's stack as published: Alg. 1 and a
pure PI), ``classical-default`` (the env's default stack, the classical controller before the tuned one),
``random``, ``shipped`` (the packaged Reach policy: ``residual_memory_ppo_20s``, a residual on the tuned stack
with the error's integral in its observation, trained on rig-grade and ideal arms in 20 s episodes), or a path
to a run directory / model zip made by ``softarm-gym train``, ``softarm-gym bc`` or the leaderboard. A learned
policy runs the parts of its task, whatever tier or model it was trained on (Reach: point to point on the ideal
and the rig-grade model, the random targets and the shifted rigs). Writes ``<out>/<policy>.json``,
``<out>/all_trials.csv``, ``<out>/comparison.md`` and the paper-style plots; prints the table, with a last
column naming the best policy of each row. ``<out>`` is ``results/compare`` (``-quick`` / ``-full`` with those
counts) unless ``--out`` says otherwise.

Columns: ``classical-tuned-curvature`` (the tuned stack), ``classical-paper-curvature`` (the paper's stack),
``shipped-residual-ppo``, ``random-curvature``, and a learned policy by its run directory's name (a name met
twice gets ``-2``).
"""

from __future__ import annotations

import csv
import dataclasses
import os
import time
from pathlib import Path

import gymnasium as gym

from softarm_gym._cli import command_parser
from softarm_gym.evaluation.report import comparison_table, output_folder, table_iv
from softarm_gym.evaluation.suite import (
    PARTS,
    SIZES,
    BenchmarkResult,
    PolicySpec,
    classical_spec,
    learned_spec,
    oracle_spec,
    random_spec,
    run_suite,
    target_pose,
)
from softarm_gym.policies.learned import SHIPPED_POLICY

__all__ = ["make_spec", "record", "compare", "main"]


def make_spec(name: str, trust_pickle: bool = False) -> PolicySpec:
    """The policy named on the command line (see the module docstring)."""
    if name == "classical":
        return classical_spec("curvature")
    if name == "classical-piston":
        return classical_spec("piston")
    if name == "paper":
        return classical_spec("curvature", segment_control="paper")
    if name == "classical-default":
        return classical_spec("curvature", segment_control="default")
    if name == "random":
        return random_spec("curvature")
    if name == "oracle-step":  # a reference limit (it knows the target's curvatures), never a competitor
        return oracle_spec()
    if name == "shipped":
        return learned_spec(SHIPPED_POLICY, "shipped-residual-ppo")
    if Path(name).exists():
        return learned_spec(name, trust_pickle=trust_pickle)
    if _looks_like_path(name):
        raise FileNotFoundError(f"policy {name!r}: no such run directory or model file")
    raise ValueError(
        f"unknown policy {name!r}: use classical, classical-piston, paper, classical-default, random, shipped "
        "or the path of a run directory or model"
    )


def _looks_like_path(name: str) -> bool:
    return "/" in name or os.sep in name or name.endswith((".json", ".zip", ".safetensors")) or name.startswith(".")


def unique_names(specs: list[PolicySpec]) -> list[PolicySpec]:
    """The specs with distinct names, so that no result file overwrites another: a name met again gets ``-2``,
    ``-3``, ... in the order given (two runs of one directory name from different folders, say)."""
    seen: dict[str, int] = {}
    out = []
    for spec in specs:
        count = seen.get(spec.name, 0) + 1
        seen[spec.name] = count
        out.append(spec if count == 1 else dataclasses.replace(spec, name=f"{spec.name}-{count}"))
    return out


def _run_part(key: str, part: str, size: str, trust_pickle: bool, label: str | None = None) -> BenchmarkResult:
    """One policy (``key``: ``"<index>:<name>"``) on one part, in a worker process (the spec is rebuilt there:
    factories do not pickle); ``label``: its column's name, when :func:`unique_names` changed it."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    spec = make_spec(key.partition(":")[2], trust_pickle)
    return run_suite(spec if label is None else dataclasses.replace(spec, name=label), parts=(part,), size=size)


def _run_parts(
    tasks: list[tuple[str, str]], size: str, trust_pickle: bool, workers: int, labels: dict[str, str] | None = None
) -> dict[tuple[str, str], BenchmarkResult]:
    """Every (policy, part), longest first over ``workers`` processes (in this process when 1); ``labels``:
    each policy's column name."""
    cost = {"shifted": 6, "p2p_rig": 4, "random_path": 4, "p2p": 3, "random_reach": 2, "lpath": 2, "curvature": 1}
    order = sorted(tasks, key=lambda t: -cost.get(t[1], 1))
    names = labels or {}
    if workers <= 1 or len(tasks) == 1:
        return {t: _run_part(*t, size, trust_pickle, names.get(t[0])) for t in order}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    print(f"running {len(tasks)} (policy, part) runs on {min(workers, len(tasks))} processes ...", flush=True)
    context = multiprocessing.get_context("spawn")  # no forked MuJoCo, numba or rendering state
    with ProcessPoolExecutor(min(workers, len(tasks)), mp_context=context) as pool:
        futures = {t: pool.submit(_run_part, *t, size, trust_pickle, names.get(t[0])) for t in order}
        return {t: f.result() for t, f in futures.items()}


def _merge(spec: PolicySpec, parts: list[BenchmarkResult], size: str) -> BenchmarkResult:
    """One policy's result from its per-part runs, in the suite's part order; its wall time is their sum."""
    by_part = {next(iter(r.parts)): r for r in parts}
    ordered = [by_part[p] for p in PARTS if p in by_part]
    walls = {p: w for r in ordered for p, w in r.settings["part_wall_s"].items()}
    first = ordered[0]
    return BenchmarkResult(
        policy=spec.name,
        control_mode=spec.control_mode,
        env_kwargs=first.env_kwargs,
        parts={p: r.parts[p] for r in ordered for p in r.parts},
        settings={**first.settings, "part_wall_s": walls},
        wall_time_s=sum(r.wall_time_s for r in ordered),
    )


def _costs(results: list[BenchmarkResult], size: str) -> str:
    """What the run counted and what each part cost, per policy (wall seconds)."""
    n = SIZES[size]
    counts = (
        f"Counts (`{size}`{'' if size == 'full' else '; --full: the whole benchmark'}): point to point "
        f"{n['trials']} trials a target, rig-grade {n['rig_trials']}; L path {n['lpath']}; curvature {n['curv']} "
        f"a reference; {n['targets']} random targets; {n['paths']} random paths; {n['rigs']} shifted rigs x "
        f"(A-D + {n['rig_targets']} random)."
    )
    lines = [counts, "", "| wall time (s) | " + " | ".join(PARTS) + " | all |", "|---|" + "---|" * (len(PARTS) + 1)]
    for r in results:
        walls = r.settings.get("part_wall_s", {})
        cells = " | ".join(f"{walls[p]:.0f}" if p in walls else "" for p in PARTS)
        lines.append(f"| {r.policy} | {cells} | {r.wall_time_s:.0f} |")
    return "\n".join(lines)


def record(spec: PolicySpec, path: Path) -> None:
    """One point-to-point episode (target B) with the rerun recorder (the ``viz`` extra)."""
    from softarm_gym.envs.recording import RerunRecorder

    env = gym.make("SoftArm-Reach-v0", target=target_pose("B"), control_mode=spec.control_mode, **spec.env_kwargs)
    env = RerunRecorder(env, path=str(path))
    policy = spec.factory(env.unwrapped)
    obs, _ = env.reset(seed=0)
    if hasattr(policy, "reset"):
        policy.reset()
    done, start = False, True
    while not done:
        action, _ = policy.predict(obs, episode_start=[start])
        start = False
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    env.close()


def main(argv: list[str] | None = None) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    p = command_parser("softarm-gym compare", __doc__)
    p.add_argument("--policies", nargs="+", default=["classical", "paper", "shipped", "random"])
    p.add_argument("--parts", nargs="+", default=list(PARTS), choices=PARTS)
    p.add_argument("--quick", action="store_true", help="a smoke run: the smallest counts (about a minute)")
    p.add_argument(
        "--full", action="store_true", help="the benchmark's full counts (twice the default's work: about 5 minutes)"
    )
    p.add_argument(
        "--out",
        default=None,
        help="output folder (default: results/compare; with --quick results/compare-quick, with --full "
        "results/compare-full, so that a smoke run never overwrites the main job's results)",
    )
    p.add_argument("--rerun", action="store_true", help="write one rerun recording per policy")
    p.add_argument("--workers", type=int, default=None, help="processes for the (policy, part) runs (default: cores)")
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="allow loading SB3 zips / VecNormalize pickles (they run code when loaded: only your own)",
    )
    args = p.parse_args(argv)
    if args.quick and args.full:
        raise ValueError("--quick and --full: give one")
    size = "quick" if args.quick else "full" if args.full else "main"
    out = Path(args.out or ("results/compare" if size == "main" else f"results/compare-{size}"))
    compare(
        args.policies, args.parts, out, size=size, rerun=args.rerun, trust_pickle=args.trust_pickle,
        workers=args.workers,
    )  # fmt: skip


def compare(
    policies: list[str],
    parts: list[str],
    out: Path,
    quick: bool = False,
    rerun: bool = False,
    trust_pickle: bool = False,
    size: str | None = None,
    workers: int | None = None,
) -> list[BenchmarkResult]:
    """Run every policy on the parts it supports at ``size`` (``SIZES``: default ``"quick"`` if ``quick``, else
    ``"main"``); write and print the comparison, with the counts and what each part cost. The (policy, part)
    runs are spread over ``workers`` processes (default: one a core); every part is seeded on its own, so the
    figures are those of one process (``tests/test_compare.py`` checks them against an in-process run)."""
    size = size or ("quick" if quick else "main")
    from softarm_gym._extras import require

    require("matplotlib", "viz")
    from softarm_gym.evaluation.plots import plot_all

    if rerun:
        require("rerun", "viz")
    out = output_folder(out)
    start = time.perf_counter()
    specs = unique_names([make_spec(name, trust_pickle) for name in policies])  # checked before hours of work
    keys = [f"{i}:{name}" for i, name in enumerate(policies)]  # a policy named twice runs twice, apart
    tasks = [(key, part) for key, spec in zip(keys, specs, strict=True) for part in parts if spec.supports(part)]
    labels = {key: spec.name for key, spec in zip(keys, specs, strict=True)}
    done = _run_parts(tasks, size, trust_pickle, workers or os.cpu_count() or 1, labels)
    results = []
    for key, spec in zip(keys, specs, strict=True):
        result = _merge(spec, [done[(k, part)] for k, part in tasks if k == key], size)
        result.to_json(out / f"{spec.name}.json")
        results.append(result)
        if rerun:
            record(spec, out / f"{spec.name}.rrd")

    rows = [row for r in results for row in r.trial_rows()]
    keys = sorted({k for row in rows for k in row}, key=lambda k: (k not in ("policy", "part", "case", "seed"), k))
    with open(out / "all_trials.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    table = comparison_table(results)
    with_p2p = [r for r in results if "p2p" in r.parts]
    text = "## Benchmark comparison\n\n" + table + "\n\n" + _costs(results, size) + "\n"
    if with_p2p:
        text += "\n## Point to point (Table IV, simulation ground truth)\n\n" + table_iv(with_p2p) + "\n"
    (out / "comparison.md").write_text(text)
    figures = plot_all(with_p2p, out) if with_p2p else []
    print()
    print(text)
    print(
        f"wrote {out}/comparison.md, all_trials.csv, one JSON per policy"
        + (", .rrd recordings" if rerun else "")
        + f" and {len(figures)} plots "
        f"({', '.join(f.name for f in figures)}) in {time.perf_counter() - start:.0f} s"
    )
    return results


if __name__ == "__main__":
    main()
