"""How the leaderboard scores one final policy: fixed, seeded evaluation cases on two splits.

* ``targets``: ``n_targets`` random reachable targets (SPEC 5.1's ``random_reach`` seeds) on the
  model the policy was trained on: the ideal arm, or the rig-grade model with a rig instance
  drawn per episode from the benchmark seed (training's own distribution, new draws).
* ``shifted``: ``per_rig`` random reachable targets on each of the first ``n_rigs`` shifted rigs of
  the benchmark suite (:func:`softarm_gym.evaluation.suite.shifted_rigs`, rig-grade, never used in
  training), seeded as the suite's shifted part seeds them. One env per rig, so a policy that
  calibrates itself does so once per rig, as a lab would.

Every case is one episode from rest, scored as the suite scores reach (the simulator's true
error averaged over the sixth second). The errors do not depend on the tier: a tier's success
is derived from them afterwards (:func:`tier_success`), so one scoring serves every tier. A
policy that calibrates itself (classical, residual) does so on each case's arm, as on a rig.

The ``path`` task's cases are the same splits with a random reachable path in place of each target
(the suite's ``random_path`` seeds for ``targets``, the shifted part's seeds on the shifted rigs), scored as
the suite scores paths: the true error averaged over the whole path after its first 5 s (its hold at the
start). A path case succeeds when that mean is within the tier's tolerances.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from softarm_gym import _progress
from softarm_gym.evaluation import suite
from softarm_gym.leaderboard.tasks import board_task
from softarm_gym.tasks.tiers import Tier

__all__ = ["Scoring", "score", "tier_success"]


@dataclass(frozen=True)
class Scoring:
    """The evaluation cases of every policy (the same for all rows: results are comparable)."""

    n_targets: int = 12
    n_rigs: int = 10
    per_rig: int = 4
    curve_points: int = 10
    """Points of a run's learning curve, evenly spaced over its budget (the last is the final policy), each
    scored on :meth:`curve`'s cases."""

    def __post_init__(self) -> None:
        for name in ("n_targets", "n_rigs", "per_rig", "curve_points"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if self.n_rigs > len(suite.shifted_rigs()):
            raise ValueError(f"n_rigs must be at most {len(suite.shifted_rigs())} (the shifted rigs)")

    def to_dict(self) -> dict[str, int]:
        return asdict(self)

    def curve(self) -> Scoring:
        """The cases of every curve point: the first 12 targets and the first target of each of the first 10
        shifted rigs (a subset of these cases, seeded alike: the baselines' errors on them are in their scores)."""
        return Scoring(min(self.n_targets, 12), min(self.n_rigs, 10), 1, self.curve_points)

    @property
    def episodes(self) -> int:
        return self.n_targets + self.n_rigs * self.per_rig


def score(
    spec: suite.PolicySpec, realism: str, scoring: Scoring, task: str = "reach", calibrates: bool | None = None
) -> dict[str, Any]:
    """Run ``spec`` on both splits of ``task``'s cases; returns per split the case names and the errors (cm, deg).
    ``calibrates``: whether the policy is declared to calibrate each arm through the env (the leaderboard pairs
    rows by it); a policy that does otherwise is refused before any case runs."""
    if realism not in ("ideal", "rig"):
        raise ValueError(f"realism must be 'ideal' or 'rig', got {realism!r}")
    cases = board_task(task)
    out: dict[str, Any] = {}
    with _progress.progress(scoring.episodes, f"score {spec.name}"):
        env, policy = suite._make(cases.eval_env_id, spec, realism=realism, **cases.eval_kwargs)
        _check_calibrates(spec, env, calibrates)
        rows = [
            cases.trial(env, policy, cases.first_seed + i, "targets", f"{cases.case}{i}")[0]
            for i in range(scoring.n_targets)
        ]
        env.close()
        out["targets"] = _split(rows)
        rows = []
        for r, instance in enumerate(suite.shifted_rigs()[: scoring.n_rigs]):
            kwargs = {**cases.eval_kwargs, "rig_instance": instance}
            env, policy = suite._make(cases.eval_env_id, spec, realism="rig", **kwargs)
            for k in range(scoring.per_rig):
                seed = suite.SEEDS["shifted"] + 100 * r + k
                rows.append(cases.trial(env, policy, seed, "shifted", f"rig{r}-{cases.case}{k}")[0])
            env.close()
        out["shifted"] = _split(rows)
    return out


def _check_calibrates(spec: suite.PolicySpec, env: Any, declared: bool | None) -> None:
    if declared is None:
        return
    mode = env.unwrapped.calibration_mode
    if (mode == "auto") != declared:
        env.close()
        raise ValueError(
            f"{spec.name}: declared calibrates={declared}, but its env's calibration mode is {mode!r} ('auto' "
            "calibrates each arm); set the learner's `calibrates` to what its policy does"
        )


def _split(rows: list[dict]) -> dict[str, list]:
    return {
        "cases": [r["case"] for r in rows],
        "pos_error_cm": [r["pos_error_cm"] for r in rows],
        "rot_error_deg": [r["rot_error_deg"] for r in rows],
        "faulted": [bool(r["faulted"]) for r in rows],
    }


def tier_success(split: dict[str, list], tier: Tier) -> np.ndarray:
    """Per case, 1.0 if its error (a reach's over the sixth second, a path's mean) is within the tier's tolerances
    (a faulted episode fails)."""
    pos = np.asarray(split["pos_error_cm"], float) / 100.0
    rot = np.deg2rad(np.asarray(split["rot_error_deg"], float))
    ok = pos < tier.position
    if tier.rotation is not None:
        ok &= rot < tier.rotation
    ok &= ~np.asarray(split["faulted"], bool)
    return ok.astype(float)
