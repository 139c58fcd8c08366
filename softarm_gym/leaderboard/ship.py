"""Ship one leaderboard cell's policy with its model card: ``python -m softarm_gym.leaderboard.ship``.

    python -m softarm_gym.leaderboard.ship residual_memory_ppo__medium__rig__0 --work runs/lb24_rmp \\
        --leaderboard docs/boards/residual_memory_ppo/leaderboard.json --out softarm_gym/policies/reach_residual_rig

Copies the cell's final pickle-free policy (``policy.json`` / ``policy.safetensors``) and its
``config.json``, draws the learning curve from the run's monitor file and writes ``README.md``:
the command that made it, seed, budget, training wall time, the cell's own scores and its row's
figures with their 95 % intervals (from the leaderboard JSON). The seed is the cell named, not
the best of its row.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from softarm_gym._cli import command_parser
from softarm_gym.learning import learner

__all__ = ["ship", "learning_curve"]


def learning_curve(monitor: Path, out: Path, window: int = 20) -> dict[str, float]:
    """Plot the training episodes' final tip error and return (first, last) window means."""
    from matplotlib.figure import Figure

    with open(monitor) as f:
        next(f)  # the monitor's JSON header line
        rows = list(csv.DictReader(f))
    steps = np.cumsum([int(r["l"]) for r in rows])
    error = np.array([100 * float(r["pos_error_m"]) for r in rows])
    success = np.array([r["is_success"] == "True" for r in rows], float)
    fig = Figure(figsize=(6.4, 3.6), layout="constrained")
    ax = fig.subplots()
    if len(error):
        kernel = np.ones(min(window, len(error))) / min(window, len(error))
        ax.plot(steps, error, ".", alpha=0.25, label="episode")
        smooth = np.convolve(error, kernel, mode="valid")
        ax.plot(steps[len(steps) - len(smooth) :], smooth, label=f"mean of {len(kernel)} episodes")
    else:  # a budget shorter than one episode an arm (many arms, a tiny run)
        ax.text(0.5, 0.5, "no training episode ended within the budget", ha="center", transform=ax.transAxes)
    ax.set_xlabel("env steps")
    ax.set_ylabel("final tip error, measured (cm)")
    ax.set_title("training episodes (with exploration noise)")
    ax.grid(alpha=0.3)
    if len(error):
        ax.legend()
    fig.savefig(out, dpi=110)
    n = min(window, len(error))
    if n == 0:
        return dict.fromkeys(("first_error_cm", "last_error_cm", "first_success", "last_success"), float("nan")) | {
            "episodes": 0
        }
    return {
        "first_error_cm": float(error[:n].mean()),
        "last_error_cm": float(error[-n:].mean()),
        "first_success": float(success[:n].mean()),
        "last_success": float(success[-n:].mean()),
        "episodes": len(error),
    }


def ship(cell_name: str, work: Path, leaderboard: Path, out: Path, headline: Path | None = None) -> Path:
    """Copy the cell's policy to ``out`` with its card; ``headline``: another leaderboard JSON of the same row
    (a larger scoring) whose figures the card adds."""
    from softarm_gym._files import read_json_object
    from softarm_gym.leaderboard.command import check_result

    cell = read_json_object(work / cell_name / "cell.json", "cell result")
    check_result(cell, work / cell_name / "cell.json")
    run = work / cell_name / "run"
    board = json.loads(leaderboard.read_text())
    c = cell["cell"]
    row = next(r for r in board["rows"] if (r["algo"], r["tier"], r["realism"]) == (c["algo"], c["tier"], c["realism"]))
    classical = next(
        r for r in board["rows"] if (r["algo"], r["tier"], r["realism"]) == ("classical", c["tier"], c["realism"])
    )
    paper = next(
        (r for r in board["rows"] if (r["algo"], r["tier"], r["realism"]) == ("paper", c["tier"], c["realism"])), None
    )
    out.mkdir(parents=True, exist_ok=True)
    for suffix in (".json", ".safetensors"):
        shutil.copyfile(run / f"last_policy{suffix}", out / f"policy{suffix}")
    shutil.copyfile(run / "config.json", out / "config.json")
    monitor = run / "monitor" / "train.monitor.csv"
    curve = learning_curve(monitor, out / "learning_curve.png") if monitor.is_file() else {}
    own = {split: float(np.mean(cell["scores"][split]["pos_error_cm"])) for split in ("targets", "shifted")}
    card = _card(cell, row, classical, curve, own, board["command"], paper)
    if headline is not None:
        card += _headline_section(json.loads(headline.read_text()), c)
    (out / "README.md").write_text(card)
    return out


def _headline_section(board: dict, c: dict) -> str:
    rows = {(r["algo"], r["tier"], r["realism"]): r for r in board["rows"]}
    row, classical = rows[(c["algo"], c["tier"], c["realism"])], rows[("classical", c["tier"], c["realism"])]
    sc = board["scoring"]
    lines = [
        "",
        f"## Larger scoring ({sc['n_rigs']} shifted rigs x {sc['per_rig']} targets, {sc['n_targets']} targets; "
        f"`{board['command']}`)",
        "",
        "| | its row, 95 % interval | classical, 95 % interval |",
        "|---|---|---|",
    ]
    for label, split in (("random targets: mean error", "targets"), ("shifted rigs: mean error", "shifted")):
        lines.append(
            f"| {label} | {_ci(row[split]['mean_pos_error_cm'])} | {_ci(classical[split]['mean_pos_error_cm'])} |"
        )
    for h in board.get("headline", []):
        if (h["tier"], h["realism"], h["learned"]) != (c["tier"], c["realism"], c["algo"]):
            continue
        for base in ("classical", "paper"):
            entry = h.get(base, {})
            if "paired_difference_cm" in entry:
                verdict = "separate" if entry["learned_better_separated"] else "overlap"
                cases = f" ({entry['paired_cases']} of them)" if "paired_cases" in entry else ""
                lines += [
                    "",
                    f"Paired on the shifted cases both met alike{cases} (this row minus {base}, each case's mean "
                    f"over the seeds): {_ci(entry['paired_difference_cm'])}; the unpaired intervals {verdict}.",
                ]
            p = row.get("p_improvement_shifted", {}).get(base)
            if p is not None:
                lines.append(
                    f"rliable's probability of improvement over {base} on a shifted case: {p[0]:.2f} "
                    f"[{p[1]:.2f}, {p[2]:.2f}]."
                )
    return "\n".join(lines) + "\n"


def _ci(x: list[float], unit: str = "cm", scale: float = 1.0) -> str:
    return f"{x[0] * scale:.2f} [{x[1] * scale:.2f}, {x[2] * scale:.2f}] {unit}"


def _card(
    cell: dict[str, Any], row: dict, classical: dict, curve: dict, own: dict, command: str, paper: dict | None = None
) -> str:
    from softarm_gym.training.learners.residual_ppo import RIG_POOL

    c, env_id = cell["cell"], cell["env_id"]
    method = learner(c["algo"])
    pool = (
        f", a pool of {RIG_POOL} rig instances (`rig_pool={RIG_POOL}`)"
        if c["algo"] == "residual_ppo" and c["realism"] == "rig"
        else ""
    )
    unit = method.budget_unit
    curve_text = (
        f"* learning curve (`learning_curve.png`, {curve['episodes']} training episodes with exploration noise): "
        f"final tip error {curve['first_error_cm']:.2f} cm over the first 20 episodes, {curve['last_error_cm']:.2f} cm "
        f"over the last 20; success ({c['tier']} tier) {100 * curve['first_success']:.0f} % then "
        f"{100 * curve['last_success']:.0f} %"
        if curve
        else "* no learning curve (behaviour cloning: its loss per epoch is in the run's `bc_log.json`)"
        if c["algo"] == "bc"
        else "* no learning curve (the run's monitor file, `monitor/train.monitor.csv`, was not there)"
    )
    return f"""# Shipped policy: {c["algo"]} on `{env_id}`

{method.summary}, trained on `{env_id}`{pool}. It is cell
`{c["algo"]}__{c["tier"]}__{c["realism"]}__{c["seed"]}` of the leaderboard: seed {c["seed"]}, named in advance, not
picked as the best of its row's seeds.

* made by `{command}` (that cell; hyperparameters in `config.json`, from
  `softarm_gym/training/configs/SoftArm-Reach-v1.toml`){_train_command(c, env_id)}
* budget: {c["budget"]:,} {unit}; training wall time {cell["train_wall_s"]:.0f} s on the machine of the leaderboard
* files: `policy.safetensors` and `policy.json`, the pickle-free format of `softarm_gym.policies.format`
  (the final policy of the run: no evaluation-based selection)
{curve_text}

## Scores (`docs/leaderboard.md`; true error over the sixth second from rest)

{_table(row, classical, own, c["tier"], paper)}

How it scores on the whole benchmark suite: `softarm-gym compare` (`docs/comparison.md`). Whether it beats both
classical rows, paired, at the 6th and the 10th second, on the 20 shifted rigs, held-out arms and the ideal arm:
`python -m softarm_gym.evaluation.headline --out results/headline` (the figures and the verdict:
`docs/leaderboard.md`).

{_use(env_id)}"""


def _use(env_id: str) -> str:
    """The card's "Use" section: load the policy with the env it expects (a test runs the shipped card's)."""
    return f"""## Use

```python
import gymnasium as gym
import softarm_gym  # registers the ids
from softarm_gym.policies import SHIPPED_POLICY, LearnedPolicy

# {env_id} with the options it was trained under; another id of its task: make_env(SHIPPED_POLICY, id)
env = LearnedPolicy.make_env(SHIPPED_POLICY)
policy = LearnedPolicy(env, SHIPPED_POLICY)  # calibrates the arm through the env, as ClassicalPolicy does
obs, info = env.reset(seed=0)
policy.reset()
for _ in range(120):  # 6 s at 20 Hz
    action, _ = policy.predict(obs)
    obs, reward, terminated, truncated, info = env.step(action)
print(f"tip error after 6 s: {{100 * info['true_pos_error_m']:.2f}} cm")
```
"""


def _train_command(c: dict, env_id: str) -> str:
    from softarm_gym.learning import TrainRequest

    request = TrainRequest(env_id, c["budget"], c["seed"], Path("run"), c["tier"], c["realism"])
    cmd = learner(c["algo"]).command(request)
    return f"; alone: `{cmd}`" if cmd else ""


def _table(row: dict, classical: dict, own: dict, tier: str, paper: dict | None = None) -> str:
    """The card's scores: this seed, its row, the classical controller and (when the leaderboard has its row)
    the paper's stack."""
    model = "rig-grade" if row["realism"] == "rig" else "ideal"
    extra = " paper's stack, 95 % interval |" if paper is not None else ""
    lines = [
        f"| | this seed | its row ({len(row['seeds'])} seeds), 95 % interval | classical, 95 % interval |{extra}",
        "|---|---|---|---|" + ("---|" if paper is not None else ""),
    ]
    for label, split, key, unit, scale, mine in (
        (f"random targets, {model}: mean error", "targets", "mean_pos_error_cm", "cm", 1.0, own["targets"]),
        ("shifted rigs: mean error", "shifted", "mean_pos_error_cm", "cm", 1.0, own["shifted"]),
        (f"shifted rigs: success ({tier})", "shifted", "success", "%", 100.0, None),
        ("shifted rigs: mean rotation error", "shifted", "mean_rot_error_deg", "deg", 1.0, None),
    ):
        seed = "" if mine is None else f"{mine:.2f} {unit}"
        paper_cell = f" {_ci(paper[split][key], unit, scale)} |" if paper is not None else ""
        lines.append(
            f"| {label} | {seed} | {_ci(row[split][key], unit, scale)} | {_ci(classical[split][key], unit, scale)} |"
            + paper_cell
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = command_parser("python -m softarm_gym.leaderboard.ship", __doc__)
    p.add_argument("cell", help="the cell's name, e.g. residual_ppo__medium__rig__0")
    p.add_argument("--work", default="runs/leaderboard")
    p.add_argument("--leaderboard", required=True, help="the board of the cell's row (its leaderboard.json)")
    p.add_argument("--out", default="softarm_gym/policies/reach_residual_rig")
    p.add_argument("--headline", default=None, help="a leaderboard JSON of the same row with a larger scoring")
    args = p.parse_args(argv)
    headline = Path(args.headline) if args.headline else None
    print(ship(args.cell, Path(args.work), Path(args.leaderboard), Path(args.out), headline))
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
