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
``<out>/all_trials.csv``, ``<out>/comparison.md`` and the paper-style plots; prints the table.
"""

from __future__ import annotations

import csv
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
    if name == "shipped":
        return learned_spec(SHIPPED_POLICY, "shipped-residual-ppo")
    if Path(name).exists():
        return learned_spec(name, trust_pickle=trust_pickle)
    raise ValueError(
        f"unknown policy {name!r}: use classical, classical-piston, paper, classical-default, random, shipped "
        "or the path of a run directory or model"
    )


def _run_part(name: str, part: str, size: str, trust_pickle: bool) -> BenchmarkResult:
    """One policy on one part, in a worker process (the spec is rebuilt there: factories do not pickle)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    return run_suite(make_spec(name, trust_pickle), parts=(part,), size=size)


def _run_parts(
    tasks: list[tuple[str, str]], size: str, trust_pickle: bool, workers: int
) -> dict[tuple[str, str], BenchmarkResult]:
    """Every (policy, part), longest first over ``workers`` processes (in this process when 1)."""
    cost = {"shifted": 6, "p2p_rig": 4, "random_path": 4, "p2p": 3, "random_reach": 2, "lpath": 2, "curvature": 1}
    order = sorted(tasks, key=lambda t: -cost.get(t[1], 1))
    if workers <= 1 or len(tasks) == 1:
        return {t: _run_part(*t, size, trust_pickle) for t in order}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    print(f"running {len(tasks)} (policy, part) runs on {min(workers, len(tasks))} processes ...", flush=True)
    context = multiprocessing.get_context("spawn")  # no forked MuJoCo, numba or rendering state
    with ProcessPoolExecutor(min(workers, len(tasks)), mp_context=context) as pool:
        futures = {t: pool.submit(_run_part, *t, size, trust_pickle) for t in order}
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
    p.add_argument("--out", default="results/compare")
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
    compare(
        args.policies, args.parts, Path(args.out), size=size, rerun=args.rerun, trust_pickle=args.trust_pickle,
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
    specs = [make_spec(name, trust_pickle) for name in policies]  # every name checked before hours of work
    tasks = [(name, part) for name, spec in zip(policies, specs, strict=True) for part in parts if spec.supports(part)]
    done = _run_parts(tasks, size, trust_pickle, workers or os.cpu_count() or 1)
    results = []
    for name, spec in zip(policies, specs, strict=True):
        result = _merge(spec, [done[(n, part)] for n, part in tasks if n == name], size)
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
