"""Markdown reports from benchmark results: the paper reproduction and the policy comparison table."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from softarm_gym.evaluation.suite import PAPER_TABLE_IV, BenchmarkResult

__all__ = [
    "table_iv",
    "steady_table_iv",
    "costs_table",
    "comparison_table",
    "reproduction_report",
    "output_folder",
    "write_result",
]


def output_folder(path: Path | str) -> Path:
    """Create ``path`` and check that files can be written there, before a long run starts
    (``SystemExit`` with the reason otherwise, so nothing runs for minutes and then fails)."""
    from softarm_gym._files import check_writable

    folder = check_writable(path, "results", folder=True)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def write_result(out: Path, stem: str, result: dict, text: str) -> None:
    """``<out>/<stem>.json`` (the result) and ``<out>/<stem>.md`` (its table); prints the table and the wall time."""
    import json

    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(result, indent=1))
    (out / f"{stem}.md").write_text(text + "\n")
    print(text)
    print(f"\nwall time {result['wall_s']:.0f} s; wrote {out / (stem + '.json')}")


def _pm(d: dict, scale: float = 1.0, digits: int = 2) -> str:
    return f"{d['mean'] * scale:.{digits}f} ± {d['sd'] * scale:.{digits}f}"


def table_iv(results: list[BenchmarkResult], with_paper: bool = True) -> str:
    """Table IV (point to point) for one or more policies, optionally beside the paper's hardware numbers."""
    head = "| target |" + "".join(f" {r.policy} pos (cm) | {r.policy} rot (deg) |" for r in results)
    sep = "|---|" + "---|---|" * len(results)
    if with_paper:
        head += " paper pos (cm) | paper rot (deg) |"
        sep += "---|---|"
    lines = [head, sep]
    for name in PAPER_TABLE_IV:
        row = f"| {name} |"
        for r in results:
            t = r.parts["p2p"]["targets"][name]
            row += f" {_pm(t['pos_error_cm'], digits=3)} | {_pm(t['rot_error_deg'])} |"
        if with_paper:
            p = PAPER_TABLE_IV[name]
            row += f" {p['pos_cm'][0]:.2f} ± {p['pos_cm'][1]:.2f} | {p['rot_deg'][0]:.2f} ± {p['rot_deg'][1]:.2f} |"
        lines.append(row)
    row = "| mean |" + "".join(
        f" {r.parts['p2p']['overall']['pos_error_cm']:.3f} | {r.parts['p2p']['overall']['rot_error_deg']:.2f} |"
        for r in results
    )
    if with_paper:
        row += " 0.71 | 1.1 |"
    lines.append(row)
    return "\n".join(lines)


_ROWS = [
    ("p2p_pos_error_cm", "point to point: mean position error (cm)", 3),
    ("p2p_rot_error_deg", "point to point: mean rotation error (deg)", 2),
    ("p2p_success_rate", "point to point: success rate (5 mm, 3 deg)", 2),
    ("p2p_A_settle_s", "point to point A: time to settle within 5 mm (s)", 2),
    ("p2p_rig_pos_error_cm", "point to point, rig-grade: mean position error (cm)", 3),
    ("p2p_rig_rot_error_deg", "point to point, rig-grade: mean rotation error (deg)", 2),
    ("p2p_rig_success_rate", "point to point, rig-grade: success rate (5 mm, 3 deg)", 2),
    ("lpath_time_avg_pos_error_cm", "L path: time-averaged position error after A (cm)", 3),
    ("lpath_time_avg_rot_error_deg", "L path: time-averaged rotation error after A (deg)", 2),
    ("lpath_closest_to_C_cm", "L path: closest pass to C, worst trial (cm)", 3),
    ("lpath_final_to_B_cm", "L path: final distance to B, worst trial (cm)", 3),
    ("fig10_rms", "Fig. 10 tracking: RMS error after 3 s (1/m)", 2),
    ("fig11_rms", "Fig. 11 tracking: RMS error after 3 s (1/m)", 2),
    ("fig11_zero_crossing_spike", "Fig. 11: largest error near a zero crossing (1/m)", 2),
    ("random_reach_success", "random reach targets: success rate", 2),
    ("random_reach_pos_cm", "random reach targets: mean position error (cm)", 3),
    ("random_reach_rot_deg", "random reach targets: mean rotation error (deg)", 2),
    ("random_path_pos_cm", "random paths: mean position error (cm)", 3),
    ("random_path_rot_deg", "random paths: mean rotation error (deg)", 2),
    ("shifted_pos_mean_cm", "shifted rigs: mean position error (cm)", 3),
    ("shifted_pos_worst_cm", "shifted rigs: worst rig's position error (cm)", 3),
    ("shifted_pos_sd_cm", "shifted rigs: s.d. across rigs (cm)", 3),
    ("shifted_rot_mean_deg", "shifted rigs: mean rotation error (deg)", 2),
    ("shifted_success", "shifted rigs: success rate", 2),
]


def comparison_table(results: list[BenchmarkResult]) -> str:
    """One markdown table: a row per headline metric, a column per policy (missing parts left blank), and a last
    column naming the best policy of the row (:func:`best_of`)."""
    summaries = [r.summary() for r in results]
    lines = [
        "| metric |" + "".join(f" {r.policy} |" for r in results) + " best |",
        "|---|" + "---|" * (len(results) + 1),
    ]
    for key, label, digits in _ROWS:
        if not any(key in s for s in summaries):
            continue
        cells = "".join(f" {s[key]:.{digits}f} |" if key in s else " |" for s in summaries)
        shown = {r.policy: round(s[key], digits) for r, s in zip(results, summaries, strict=True) if key in s}
        lines.append(f"| {label} |{cells} {', '.join(best_of(shown, higher_is_better(key)))} |")
    return "\n".join(lines)


def higher_is_better(key: str) -> bool:
    """Whether a larger value of a summary metric is better: the success rates; every error and time is smaller."""
    return "success" in key


def best_of(values: dict[str, float], higher: bool) -> list[str]:
    """The policies with the best of ``values`` (all of them on a tie, as shown)."""
    best = max(values.values()) if higher else min(values.values())
    return [name for name, value in values.items() if value == best]


def steady_table_iv(columns: dict[str, dict[str, dict[str, float]]]) -> str:
    """Side-by-side steady-state Table IV: the paper, then one column pair per model and controller."""
    head = "| target | paper pos (cm) | paper rot (deg) |" + "".join(
        f" {c}: pos (cm) | rot true (measured), deg |" for c in columns
    )
    lines = [head, "|---|---|---|" + "---|---|" * len(columns)]
    for name, paper in PAPER_TABLE_IV.items():
        row = (
            f"| {name} | {paper['pos_cm'][0]:.2f} ± {paper['pos_cm'][1]:.2f} | "
            f"{paper['rot_deg'][0]:.2f} ± {paper['rot_deg'][1]:.2f} |"
        )
        for table in columns.values():
            t = table[name]
            measured = f" ({t['measured_rot_deg']:.2f})" if "measured_rot_deg" in t else ""
            row += f" {t['pos_cm']:.3f} ± {t['pos_sd_cm']:.3f} | {t['rot_deg']:.2f} ± {t['rot_sd_deg']:.2f}{measured} |"
        lines.append(row)
    row = "| mean | 0.71 | 1.1 |"
    for table in columns.values():
        row += (
            f" {np.mean([t['pos_cm'] for t in table.values()]):.3f} |"
            f" {np.mean([t['rot_deg'] for t in table.values()]):.2f}"
            + (
                f" ({np.mean([t['measured_rot_deg'] for t in table.values()]):.2f})"
                if all("measured_rot_deg" in t for t in table.values())
                else ""
            )
            + " |"
        )
    lines.append(row)
    return "\n".join(lines)


def costs_table(costs: dict[str, dict[str, float]]) -> str:
    """What each non-ideality alone costs the two classical controllers (steady-state Table IV means)."""
    lines = [
        "| effect (alone, nominal magnitude) | paper's controller pos (cm) | rot (deg) | "
        "default stack pos (cm) | rot (deg) |",
        "|---|---|---|---|---|",
    ]
    for name, c in costs.items():
        lines.append(
            f"| {name} | {c['paper_pos_cm']:.3f} | {c['paper_rot_deg']:.2f} | "
            f"{c['default_pos_cm']:.3f} | {c['default_rot_deg']:.2f} |"
        )
    return "\n".join(lines)


def _shifted_lines(s: dict[str, float]) -> str:
    if "shifted_pos_mean_cm" not in s:
        return ""
    return (
        f"* robustness, the 20 shifted rigs (rig-grade, A-D and 5 random targets each, sixth second): mean "
        f"{s['shifted_pos_mean_cm']:.3f} cm, worst rig {s['shifted_pos_worst_cm']:.3f} cm, s.d. across rigs "
        f"{s['shifted_pos_sd_cm']:.3f} cm; {s['shifted_rot_mean_deg']:.2f} deg; success "
        f"{100 * s['shifted_success']:.0f}%\n"
    )


def reproduction_report(
    result: BenchmarkResult,
    folder: Path | str,
    figures: list[Path],
    command: str,
    realism: dict | None = None,
    wall_time_s: float | None = None,
) -> Path:
    """Write ``folder/README.md``: Table IV on the ideal and the rig-grade model beside the paper,
    what each non-ideality costs, and the self-calibrated baseline on the whole suite (ideal model)."""
    folder = Path(folder)
    s = result.summary()
    realism_text = (
        ""
        if realism is None
        else f"""
## Table IV at steady state: ideal and rig-grade model

Ten trials per target from rest; the error is the mean true error over steps 180-200 (the 10th
second, Table IV's "after a settling period"). *Rig-grade*: `realism="rig"`, a new rig instance drawn
from each trial's seed (docs/realism.md). *The paper's controller*: run the paper's way
(`segment_control="paper"`: Alg. 1 from the markers and a pure PI). *The classical controller*: the tuned
stack `ClassicalPolicy(env)` runs (`segment_control="tuned"`, docs/control.md); *the default stack*: the
env's default, the classical controller before it. Both use the fused estimator and the feedforward of a
static map they calibrated themselves through the backend, per rig instance. Rotations are the true ones,
with the measured ones in brackets (the markers' tangent; the paper's were measured by its mocap). The rig
preset's magnitudes were fitted to the position and rotation means of A and B with the paper's controller
(`python -m softarm_gym.evaluation.fit_rig`); **C and D and every s.d. are held out**.

{steady_table_iv(realism["table_iv"])}

## What each non-ideality costs

The ideal arm with one effect at a time at the rig preset's nominal magnitude (steady-state
Table IV, mean over A-D, {"one trial" if result.settings.get("quick") else "three trials"} per target).

{costs_table(realism["costs"])}
"""
    )
    seconds = result.wall_time_s if wall_time_s is None else wall_time_s
    text = f"""# Paper reproduction: the classical baseline, ideal and rig-grade

Generated by `{command}` (softarm-gym {result.version}, {seconds:.0f} s wall time on
`{result.machine}`). Errors are simulation ground truth; measurement noise is on (0.2 mm, 1% dropouts).
Raw numbers: `realism.json` (the two tables below), `results.json` and per trial `results.csv` (the suite).
{realism_text}
## Point to point on the ideal model, sixth second (the benchmark suite)

Policy: `{result.policy}` (the classical controller: the fused curvature estimate, Jacobian-transpose IK, outer
curvature PI with the four drive states and the feedforward of its self-calibrated map, inner piston
PID, with the tuned gains), on the ideal model. Ten trials per target from rest; the error is the mean over the sixth second.

{table_iv([result])}

Every trial ends within {s["p2p_max_trial_pos_error_cm"]:.3f} cm of its target: the ideal arm is
exactly piecewise constant curvature (up to the 0.3 mm discretization), noise-free in its pistons,
and has none of the rig's friction, hysteresis or marker errors (the tables above).

![point to point](point_to_point.png)

## L-shaped path (paper Fig. 13-14)

* time-averaged error after reaching A: {s["lpath_time_avg_pos_error_cm"]:.3f} cm, {s["lpath_time_avg_rot_error_deg"]:.2f} deg
* closest pass to C (worst trial): {s["lpath_closest_to_C_cm"]:.3f} cm; final distance to B (worst trial): {s["lpath_final_to_B_cm"]:.3f} cm

![L path](l_path.png)
![L path error](l_path_error.png)

## Curvature tracking (paper Fig. 10-11)

| profile | RMS error after 3 s (1/m) | max error after 3 s (1/m) | largest error within 0.5 s of a zero crossing (1/m) |
|---|---|---|---|
| Fig. 10 (segment 2, one cylinder) | {s["fig10_rms"]:.2f} | {s["fig10_max"]:.2f} | - |
| Fig. 11 (segment 4, crossing zero) | {s["fig11_rms"]:.2f} | {s["fig11_max"]:.2f} | {s["fig11_zero_crossing_spike"]:.2f} |

The first 3 s are the approach from the straight rest state (the Fig. 10 reference starts at -15 1/m);
the full-episode numbers are in `results.json`.

![curvature tracking](curvature_tracking.png)

## Random suite

* 100 seeded reachable targets: success {100 * s["random_reach_success"]:.0f}%, mean error
  {s["random_reach_pos_cm"]:.3f} cm, {s["random_reach_rot_deg"]:.2f} deg
* 20 seeded random paths: mean error {s["random_path_pos_cm"]:.3f} cm, {s["random_path_rot_deg"]:.2f} deg
{_shifted_lines(s)}
## Regenerate

```bash
{command}
```
"""
    path = folder / "README.md"
    path.write_text(text)
    return path
