"""Compare policies on the fixed benchmark suite: the classical baseline, learned models, random.

    python baselines/compare.py                      # classical vs the shipped PPO policy vs random
    python baselines/compare.py --quick              # reduced counts, about a minute
    python baselines/compare.py --policies classical runs/SoftArm-Reach-v0__ppo__0__... random
    python baselines/compare.py --rerun              # also one rerun recording (.rrd) per policy

Policies: ``classical`` (the paper's controller, curvature mode), ``classical-piston``
(it runs the outer PI itself), ``random``, ``shipped`` (the packaged Reach policy), or
a path to a run directory / model zip made by train/ppo.py or train/sac.py. A learned
policy runs the parts of the env it was trained on (Reach: point to point and random
targets). Writes ``<out>/<policy>.json``, ``<out>/all_trials.csv``, ``<out>/comparison.md``
and the paper-style plots; prints the table.
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402

import softarm_gym  # noqa: E402,F401
from softarm_gym.evaluation.suite import PARTS, classical_spec, random_spec, run_suite, target_pose  # noqa: E402
from softarm_gym.evaluation.plots import plot_all  # noqa: E402
from softarm_gym.evaluation.report import comparison_table, output_folder, table_iv  # noqa: E402
from softarm_gym.training.runs import SHIPPED_POLICY, learned_spec  # noqa: E402


def make_spec(name: str, trust_pickle: bool = False):
    if name == "classical":
        return classical_spec("curvature")
    if name == "classical-piston":
        return classical_spec("piston")
    if name == "random":
        return random_spec("curvature")
    if name == "shipped":
        return learned_spec(SHIPPED_POLICY, "shipped-residual-ppo")
    if Path(name).exists():
        return learned_spec(name, trust_pickle=trust_pickle)
    raise SystemExit(f"unknown policy {name!r}: use classical, classical-piston, random, shipped or a model path")


def record(spec, path: Path) -> None:
    """One point-to-point episode (target B) with the rerun recorder."""
    from softarm_gym.envs.recording import RerunRecorder

    env = RerunRecorder(gym.make("SoftArm-Reach-v0", target=target_pose("B"), control_mode=spec.control_mode),
                        path=str(path))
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


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", nargs="+", default=["classical", "shipped", "random"])
    p.add_argument("--parts", nargs="+", default=list(PARTS), choices=PARTS)
    p.add_argument("--quick", action="store_true", help="reduced trial counts (about a minute)")
    p.add_argument("--out", default="results/compare")
    p.add_argument("--rerun", action="store_true", help="write one rerun recording per policy")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow loading SB3 zips / VecNormalize pickles (they run code when loaded: only your own)")
    args = p.parse_args(argv)

    out = output_folder(args.out)
    start = time.perf_counter()
    results = []
    for name in args.policies:
        spec = make_spec(name, args.trust_pickle)
        parts = tuple(part for part in args.parts if spec.supports(part))
        print(f"running {spec.name} on {', '.join(parts)} ...", flush=True)
        result = run_suite(spec, parts=parts, quick=args.quick)
        result.to_json(out / f"{spec.name}.json")
        results.append(result)
        if args.rerun:
            record(spec, out / f"{spec.name}.rrd")

    rows = [row for r in results for row in r.trial_rows()]
    keys = sorted({k for row in rows for k in row}, key=lambda k: (k not in ("policy", "part", "case", "seed"), k))
    with open(out / "all_trials.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    table = comparison_table(results)
    with_p2p = [r for r in results if "p2p" in r.parts]
    text = "## Benchmark comparison\n\n" + table + "\n"
    if with_p2p:
        text += "\n## Point to point (Table IV, simulation ground truth)\n\n" + table_iv(with_p2p) + "\n"
    (out / "comparison.md").write_text(text)
    figures = plot_all(with_p2p, out) if with_p2p else []
    print()
    print(text)
    print(f"wrote {out}/comparison.md, all_trials.csv, one JSON per policy"
          + (", .rrd recordings" if args.rerun else "") + f" and {len(figures)} plots "
          f"({', '.join(f.name for f in figures)}) in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
