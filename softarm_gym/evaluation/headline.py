"""Does a learned policy beat the strongest classical controller? Both classical rows against it, paired.

    python -m softarm_gym.evaluation.headline --out results/headline                     # the shipped policy
    python -m softarm_gym.evaluation.headline --policies classical paper runs/my_run --out results/headline
    python -m softarm_gym.evaluation.headline --quick --out /tmp/headline                # a smoke test

Every policy runs the same cases, each one episode of 200 steps from rest, scored by the simulator's true tip
error averaged over the 6th and over the 10th second:

* ``shifted``: the suite's 20 shifted rigs (rig-grade, never trained or tuned on), 12 random reachable targets
  each (seeded ``SEEDS["shifted"] + 100 * rig + k``);
* ``heldout``: 20 rig-grade arms of a stream of their own (``draw_instance(default_rng([9002, i]), 1)``:
  disjoint from the training pools, the tuning arms and the shifted rigs), 4 random targets each;
* ``ideal``: the ideal arm with sensor noise, 24 random targets.

Two more splits are for choosing among learned variants without looking at those three (``--splits tuning
tuning_ideal``): ``tuning``, the classical tuning's own training arms (``draw_instance(default_rng([22, i]),
1)``, 10 arms x 4 random targets), and ``tuning_ideal``, 8 ideal targets of their own.

One env per arm, started by a reset of its own (:data:`~softarm_gym.evaluation.classical_eval.CALIBRATION_SEED`)
before the arm's cases: a self-calibrating policy calibrates there, once per arm, as on a rig, and draws nothing
from a case's stream, so that every policy meets the same targets and noise on every case. Each split also reports
the registration floor of its cases (:func:`registration_floor`): the true error left by a controller whose measured
tip sits exactly on the target, which no feedback on the mocap can remove. Reported per split and window:
each policy's mean with its 95 % bootstrap interval, and the paired mean difference of every other policy
against ``classical`` and ``paper`` with its 95 % interval (percentile bootstrap over arms, :func:`case_arms`: the
cases of one arm share it and its calibration; on the ideal arm over cases). The verdict names
the first learned policy: it wins a rig-grade split when both paired intervals lie below 0 and its interval of
the mean does not overlap either classical row's, in both windows; on the ideal arm it must be within 0.05 cm of
``classical`` at the 6th second.

Time to accuracy (:mod:`softarm_gym.evaluation.metrics`), per split and policy: the settling time within 0.5 cm,
within 0.25 cm, and within the medium tier's 1 cm and 5 deg together (censored at the 10 s episode's end), over the
cases whose registration floor allows the tolerance (the others counted apart): the fraction settled by each
second, the median, the restricted mean to 10 s with its interval and, paired on the same cases, against each
classical row; the error integral over the episode (cm s); and the 10th second as non-inferiority, each policy's
paired upper bound against the strongest classical row beside a margin of 0.05 cm. ``oracle-step``
(:mod:`softarm_gym.evaluation.oracle`) is a reference limit: it knows each target's curvatures.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym._cli import command_parser
from softarm_gym.evaluation import metrics
from softarm_gym.evaluation.classical_eval import WINDOWS, episode, paired_interval, per_arm
from softarm_gym.evaluation.report import write_result
from softarm_gym.tasks.tiers import TIERS

__all__ = [
    "SPLITS",
    "HEADLINE_STREAM",
    "cases",
    "run_split",
    "registration_floor",
    "case_arms",
    "evaluate",
    "verdict",
    "table",
    "main",
]

SPLITS = ("shifted", "heldout", "ideal")
TUNING_SPLITS = ("tuning", "tuning_ideal")
"""Splits on training arms, for choosing variants (run only when asked; the verdict ignores them)."""
HEADLINE_STREAM = 9002
"""The held-out arms' stream (classical_eval's 9001 reported the classical stacks)."""
HEADLINE_SEEDS = 90_000
IDEAL_MARGIN_CM = 0.05
CLASSICAL_ROWS = ("classical", "paper")
"""The classical rows a policy is paired against, where present: the tuned stack and the paper's as published
(tuned for time to accuracy, the tuned stack's gains stay where they are: ``tune_classical --objective speed``)."""
HORIZON_S = 10.0
"""The episode's end (200 steps), where a case that never settled is censored."""
SETTLE_KEYS: dict[str, tuple[float, float | None]] = {
    "settle 0.5": (0.5, None),
    "settle 0.25": (0.25, None),
    "settle medium": (100 * TIERS["medium"].position, float(np.rad2deg(TIERS["medium"].rotation or np.inf))),
}
"""The settling times recorded per case: ``(position cm, rotation deg or None)`` that must hold together (the
medium tier's: 1 cm and 5 deg, the tier the shipped policy was trained for)."""
NONINFERIORITY_MARGIN_CM = 0.05
"""The 10th second's margin: a policy is non-inferior there when its paired upper bound against the strongest
classical row is below it."""


def cases(split: str, quick: bool = False) -> list[tuple[Any, int]]:
    """(rig instance or None for the ideal arm, episode seed) of every case of ``split``."""
    from softarm_gym.evaluation.suite import SEEDS, shifted_rigs
    from softarm_gym.realism import draw_instance

    if split == "shifted":
        rigs, per_arm = shifted_rigs()[: 2 if quick else 20], 2 if quick else 12
        return [(arm, SEEDS["shifted"] + 100 * r + k) for r, arm in enumerate(rigs) for k in range(per_arm)]
    if split == "heldout":
        arms = [draw_instance(np.random.default_rng([HEADLINE_STREAM, i]), 1.0) for i in range(2 if quick else 20)]
        return [(arm, HEADLINE_SEEDS + 100 * r + k) for r, arm in enumerate(arms) for k in range(2 if quick else 4)]
    if split == "ideal":
        return [(None, HEADLINE_SEEDS + 50_000 + i) for i in range(4 if quick else 24)]
    if split == "tuning":
        from softarm_gym.evaluation.tune_classical import TRAIN_STREAM

        arms = [draw_instance(np.random.default_rng([TRAIN_STREAM, i]), 1.0) for i in range(2 if quick else 10)]
        return [(arm, HEADLINE_SEEDS + 60_000 + 100 * r + k) for r, arm in enumerate(arms) for k in range(4)]
    if split == "tuning_ideal":
        return [(None, HEADLINE_SEEDS + 70_000 + i) for i in range(8)]
    raise ValueError(f"split must be one of {SPLITS + TUNING_SPLITS}, got {split!r}")


def _case_envs(policy: str, split: str, quick: bool) -> Iterator[tuple[Any, Any, Any, int]]:
    """``(env, agent, arm, seed)`` of every case of ``split``: one env per arm, started by a calibration reset of
    its own (:func:`~softarm_gym.evaluation.classical_eval.per_arm`)."""
    import gymnasium as gym

    from softarm_gym.evaluation.compare import make_spec

    spec = make_spec(policy)

    def make(arm: Any) -> tuple[Any, Any]:
        rig = {} if arm is None else {"realism": "rig", "rig_instance": arm}
        kwargs = {"control_mode": spec.control_mode, **spec.env_kwargs, **rig}
        env = gym.make("SoftArm-Reach-v0", max_episode_steps=200, **kwargs)
        return env, spec.factory(env)

    for env, agent, (arm, seed) in per_arm(cases(split, quick), make):
        yield env, agent, arm, seed


def run_split(policy: str, split: str, quick: bool = False) -> dict[str, list[float]]:
    """Per case and window, the true position error (cm) of ``policy`` (a name of ``compare``, or a run), under
    ``"floor"`` each case's :func:`registration_floor`, under ``"settle <tolerance>"`` its settling times
    (:data:`SETTLE_KEYS`; ``inf``: never settled) and under ``"integral"`` its error integral (cm s)."""
    out: dict[str, list[float]] = {w: [] for w in (*WINDOWS, "floor", *SETTLE_KEYS, "integral")}
    for env, agent, arm, seed in _case_envs(policy, split, quick):
        if hasattr(agent, "reset"):
            agent.reset()
        pos, rot = episode(env, agent, seed)
        for w, window in WINDOWS.items():
            out[w].append(float(np.nan_to_num(pos[window], nan=metrics.FAULT_CM).mean()))  # a fault scores 1 m
        out["floor"].append(_case_floor(env, arm))
        period = float(env.unwrapped.backend.control_period)
        for key, (position_cm, rotation_deg) in SETTLE_KEYS.items():
            extra = () if rotation_deg is None else ((rot, rotation_deg),)
            out[key].append(metrics.settling_time(pos, period, position_cm, *extra))
        out["integral"].append(metrics.error_integral(pos, period))
    return out


def registration_floor(arm: Any, target: np.ndarray) -> float:
    """True tip error (cm) when the noise-free measured tip is exactly on ``target`` ``(x, y, theta)``: the tip
    marker's offset and the mocap frame's registration residual of rig instance ``arm`` (the inverse of the
    simulator's marker placement, with the tip's true tangent the target's less the frame's rotation)."""
    a, shift = float(arm.mocap_angle), np.asarray(arm.mocap_offset, float)
    tangent = float(target[2]) - a
    frame = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    local = np.array([[np.cos(tangent), -np.sin(tangent)], [np.sin(tangent), np.cos(tangent)]])
    true_tip = frame.T @ (np.asarray(target[:2], float) - shift) - local @ np.asarray(arm.marker_offsets[-1], float)
    return float(100 * np.linalg.norm(true_tip - np.asarray(target[:2], float)))


def _case_floor(env: Any, arm: Any) -> float:
    """The floor of the env's current case (0 on the ideal arm: it has no registration error)."""
    return 0.0 if arm is None else registration_floor(arm, env.unwrapped.task.target)


def _job(args: tuple[str, str, bool]) -> tuple[str, str, dict[str, list[float]]]:
    policy, split, quick = args
    return policy, split, run_split(policy, split, quick)


def mean_interval(
    values: list[float], seed: int = 0, resamples: int = 10_000, groups: list[int] | None = None
) -> list[float]:
    """Mean and its percentile-bootstrap 95 % interval (``groups``: each case's cluster, as in
    :func:`~softarm_gym.evaluation.classical_eval.paired_interval`)."""
    return paired_interval(np.asarray(values, float), np.zeros(len(values)), seed, resamples, groups)


def case_arms(split: str, quick: bool = False) -> list[int]:
    """Each case's cluster for the intervals: the index of its arm, or a cluster of its own on the ideal arm
    (one arm, every case independent but for the sensor noise)."""
    out: list[int] = []
    arms: dict[int, int] = {}
    for i, (arm, _) in enumerate(cases(split, quick)):
        out.append(-1 - i if arm is None else arms.setdefault(id(arm), len(arms)))
    return out


def evaluate(
    policies: list[str], quick: bool = False, workers: int = 2, splits: tuple[str, ...] = SPLITS
) -> dict[str, Any]:
    """Every policy on every split (``workers`` processes); the raw errors, the intervals and the verdict."""
    jobs = [(p, s, quick) for p in policies for s in splits]
    raw: dict[str, dict[str, dict[str, list[float]]]] = {p: {} for p in policies}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for policy, split, errors in pool.map(_job, jobs):
            raw[policy][split] = errors
    summary: dict[str, Any] = {}
    for split in splits:
        rows: dict[str, Any] = {}
        arms = case_arms(split, quick)
        for policy in policies:
            rows[policy] = {w: mean_interval(raw[policy][split][w], groups=arms) for w in (*WINDOWS, "floor")}
            for base in CLASSICAL_ROWS:
                if base in policies and policy != base:
                    rows[policy][f"vs {base}"] = {
                        w: paired_interval(raw[policy][split][w], raw[base][split][w], groups=arms) for w in WINDOWS
                    }
            if "settle 0.25" in raw[policy][split]:  # results written before the settling times have none
                rows[policy]["settling"] = settling_summary(raw, policy, split, arms, policies)
        summary[split] = {"cases": len(cases(split, quick)), "policies": rows}
        if all("settle 0.25" in raw[p][split] for p in policies):
            summary[split]["noninferiority"] = noninferiority(raw, split, arms, policies)
    return {"policies": policies, "quick": quick, "summary": summary, "raw": raw, "verdict": verdict(summary)}


def settling_summary(
    raw: dict[str, Any], policy: str, split: str, arms: list[int], policies: list[str]
) -> dict[str, Any]:
    """Per settling tolerance: over the cases whose registration floor allows it, the fraction settled by each
    second, the median, the restricted mean (:func:`~softarm_gym.evaluation.metrics.restricted_mean`) with its
    interval and, paired on the same cases, against each classical row; the cases the floor rules out, counted."""
    out: dict[str, Any] = {}
    floors = np.asarray(raw[policy][split]["floor"])
    for key, (position_cm, _) in SETTLE_KEYS.items():
        keep = metrics.allowed(floors, position_cm)
        groups = [g for g, k in zip(arms, keep, strict=True) if k]
        times = np.asarray(raw[policy][split][key])[keep]
        entry: dict[str, Any] = {"cases": int(keep.sum()), "ruled_out_by_floor": int((~keep).sum())}
        if keep.any():
            capped = np.minimum(times, HORIZON_S)
            entry |= {
                "settled": float(np.isfinite(times).mean()),
                "by_second": metrics.success_by_time(times, np.arange(1, int(HORIZON_S) + 1)).tolist(),
                "median_s": metrics.median_time(times),
                "restricted_mean_s": mean_interval(capped.tolist(), groups=groups),
            }
            for base in CLASSICAL_ROWS:
                if base in policies and base != policy:
                    other = np.minimum(np.asarray(raw[base][split][key])[keep], HORIZON_S)
                    entry[f"vs {base}"] = paired_interval(capped, other, groups=groups)
        out[key] = entry
    out["integral_cm_s"] = mean_interval(raw[policy][split]["integral"], groups=arms)
    return out


def noninferiority(raw: dict[str, Any], split: str, arms: list[int], policies: list[str]) -> dict[str, Any]:
    """At the 10th second, each other policy against the strongest classical row present (the lower mean):
    the paired upper bound beside :data:`NONINFERIORITY_MARGIN_CM`."""
    bases = [b for b in CLASSICAL_ROWS if b in policies]
    if not bases:
        return {}
    strongest = min(bases, key=lambda b: float(np.mean(raw[b][split]["10th"])))
    out: dict[str, Any] = {"against": strongest, "margin_cm": NONINFERIORITY_MARGIN_CM}
    for policy in policies:
        if policy != strongest:
            pair = paired_interval(raw[policy][split]["10th"], raw[strongest][split]["10th"], groups=arms)
            out[policy] = {"paired": pair, "non_inferior": bool(pair[2] <= NONINFERIORITY_MARGIN_CM)}
    return out


def verdict(summary: dict[str, Any]) -> dict[str, Any]:
    """Whether the first learned policy (neither classical row) meets the headline's bars, split by split."""
    learned = [
        p for p in next(iter(summary.values()))["policies"] if p not in (*CLASSICAL_ROWS, "random", "oracle-step")
    ]
    if not learned or not all(b in next(iter(summary.values()))["policies"] for b in CLASSICAL_ROWS):
        return {"policy": None, "met": False, "why": "needs classical, paper and a learned policy"}
    policy, checks = learned[0], {}
    for split, rows in summary.items():
        row = rows["policies"][policy]
        if split in TUNING_SPLITS:
            continue
        if split == "ideal":
            gap = row["6th"][0] - rows["policies"]["classical"]["6th"][0]
            checks[split] = {"6th_gap_cm": gap, "met": bool(gap <= IDEAL_MARGIN_CM)}
            continue
        ok = {}
        for w in WINDOWS:
            for base in CLASSICAL_ROWS:
                paired_below = row[f"vs {base}"][w][2] < 0
                apart = row[w][2] < rows["policies"][base][w][1]
                ok[f"{w} vs {base}"] = bool(paired_below and apart)
        checks[split] = {**ok, "met": all(ok.values())}
    return {"policy": policy, "met": all(c["met"] for c in checks.values()), "checks": checks}


def table(result: dict[str, Any]) -> str:
    lines = []
    for split, rows in result["summary"].items():
        bases = _bases(rows)
        head = "".join(f" - {b}, {w} |" for b in bases for w in WINDOWS)
        lines += [
            f"\n{split} ({rows['cases']} cases): true tip error, cm: mean [95 % CI]; paired difference [95 % CI]; "
            "floor: the registration floor of its cases\n",
            f"| policy | 6th s | 10th s |{head} floor |",
            "|---|---|---|" + "---|" * (len(bases) * len(WINDOWS) + 1),
        ]
        for policy, row in rows["policies"].items():
            cells = [f"{m:.3f} [{lo:.3f}, {hi:.3f}]" for m, lo, hi in (row["6th"], row["10th"])]
            for base in bases:
                for w in WINDOWS:
                    pair = row.get(f"vs {base}", {}).get(w)
                    cells.append("-" if pair is None else f"{pair[0]:+.3f} [{pair[1]:+.3f}, {pair[2]:+.3f}]")
            floor = row.get("floor")  # absent from results written before it was reported
            cells.append("-" if floor is None else f"{floor[0]:.3f}")
            lines.append(f"| {Path(policy).name or policy} | {' | '.join(cells)} |")
        lines += _settling_table(rows)
    v = result["verdict"]
    lines.append(f"\nverdict: {v.get('policy')}: {'met' if v['met'] else 'not met'}")
    for split, check in v.get("checks", {}).items():
        lines.append(f"  {split}: " + ", ".join(f"{k} {_word(value)}" for k, value in check.items()))
    return "\n".join(lines)


def _bases(rows: dict[str, Any]) -> list[str]:
    """The classical rows of a split's table, in :data:`CLASSICAL_ROWS` order (those that ran)."""
    return [b for b in CLASSICAL_ROWS if b in rows["policies"]]


def _settling_table(rows: dict[str, Any]) -> list[str]:
    """The split's time to accuracy (when it was recorded): settling within each tolerance, the error integral,
    and the 10th second's non-inferiority against the strongest classical row."""
    policies = {p: r["settling"] for p, r in rows["policies"].items() if "settling" in r}
    if not policies:
        return []
    bases = _bases(rows)
    lines = []
    for key, (position_cm, rotation_deg) in SETTLE_KEYS.items():
        first = next(iter(policies.values()))[key]
        what = f"{position_cm:g} cm" + ("" if rotation_deg is None else f" and {rotation_deg:g} deg")
        lines += [
            f"\nsettling within {what} ({first['cases']} cases the floor allows, {first['ruled_out_by_floor']} "
            f"ruled out): settled by the end; median; restricted mean to {HORIZON_S:g} s [95 % CI]; paired "
            "difference [95 % CI]; fraction settled by each second, 1-10 s\n",
            "| policy | settled | median (s) | restricted mean (s) |"
            + "".join(f" - {b} |" for b in bases)
            + " by second |",
            "|---|---|---|---|" + "---|" * (len(bases) + 1),
        ]
        for policy, settling in policies.items():
            e = settling[key]
            if not e["cases"]:
                continue
            m, lo, hi = e["restricted_mean_s"]
            pairs = [e.get(f"vs {b}") for b in bases]
            cells = [
                f"{e['settled']:.0%}",
                f"{e['median_s']:.2f}",
                f"{m:.2f} [{lo:.2f}, {hi:.2f}]",
                *("-" if x is None else f"{x[0]:+.2f} [{x[1]:+.2f}, {x[2]:+.2f}]" for x in pairs),
                " ".join(f"{f:.2f}" for f in e["by_second"]),
            ]
            lines.append(f"| {Path(policy).name or policy} | {' | '.join(cells)} |")
    lines.append(
        "\nerror integral over the episode, cm s: "
        + "; ".join(f"{Path(p).name or p} {_ci(s['integral_cm_s'])}" for p, s in policies.items())
    )
    ni = rows.get("noninferiority") or {}
    if ni:
        lines.append(
            f"10th second against {ni['against']} (the strongest classical row), margin +{ni['margin_cm']:.2f} cm: "
            + "; ".join(
                f"{Path(p).name or p} {e['paired'][0]:+.3f} [{e['paired'][1]:+.3f}, {e['paired'][2]:+.3f}] "
                f"({'non-inferior' if e['non_inferior'] else 'not shown non-inferior'})"
                for p, e in ni.items()
                if isinstance(e, dict)
            )
        )
    return lines


def _ci(x: list[float]) -> str:
    return f"{x[0]:.2f} [{x[1]:.2f}, {x[2]:.2f}]"


def _word(value: Any) -> str:
    return ("yes" if value else "no") if isinstance(value, bool) else f"{value:+.3f}"


def main(argv: list[str] | None = None) -> int:
    p = command_parser("python -m softarm_gym.evaluation.headline", __doc__)
    p.add_argument("--policies", nargs="+", default=["classical", "paper", "shipped"])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--quick", action="store_true", help="2 arms, 2 targets each, 4 ideal targets (a smoke test)")
    p.add_argument("--splits", nargs="+", default=list(SPLITS), choices=SPLITS + TUNING_SPLITS)
    args = p.parse_args(argv)
    start = time.perf_counter()
    result = evaluate(args.policies, args.quick, args.workers, tuple(args.splits))
    result["wall_s"] = round(time.perf_counter() - start, 1)
    write_result(args.out, "headline", result, table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
