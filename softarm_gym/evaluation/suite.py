"""The fixed benchmark suite (SPEC 5.1) that scores every policy, classical or learned.

Parts (each seeded and fixed):

* ``p2p`` - point to point (paper Table IV): targets A-D, the end-effector poses
  of fixed curvature vectors, each reached ``trials`` times from rest with
  measurement noise on; the error is the mean over the sixth second, after a
  5 s settling period (the Reach episode is 6 s).
* ``lpath`` - the paper's L-shaped path (Fig. 13-14), ``trials`` times: error
  over time, its time average after reaching A (t >= 5 s), the closest pass
  to C and the final distance to B.
* ``curvature`` - curvature tracking (Fig. 10-11): segment 2 tracking
  5 sin(2 pi t/9) - 15 and segment 4 tracking 5 sin(2 pi t/9), 18 s each:
  RMS and max error after the 3 s approach from rest (full-episode RMS too),
  and the largest error within 0.5 s of a zero crossing.
* ``p2p_rig`` - point to point on the rig-grade model (a new rig instance each trial, which a
  self-calibrating policy calibrates on first), ``rig_trials`` times per target.
* ``random_reach`` - 100 seeded reachable targets; ``random_path`` - 20 seeded random paths.
* ``shifted`` - robustness: 20 fixed rig instances (the "shifted rigs",
  :func:`shifted_rigs`, which no training or tuning uses) on the rig-grade
  model, each reaching targets A-D and 5 seeded random targets from rest:
  mean, worst and s.d. of the error over the sixth second across the rigs.

:func:`steady_point_to_point` is Table IV at steady state (the 10th second,
200 steps from rest): what ``docs/reproduction`` compares with the paper.

Errors are the simulator's ground truth (``true_*`` in the env info): the
measured ones include mocap noise and estimator error, and both are reported.
A policy is anything with ``predict(obs, state, episode_start, deterministic)``
made for an env by a :class:`PolicySpec` factory.
"""

from __future__ import annotations

import csv
import json
import platform
import re
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from softarm_gym import __version__, _progress
from softarm_gym import kinematics as kin
from softarm_gym.params import ArmParams
from softarm_gym.realism import RigInstance

__all__ = [
    "POINT_TARGETS",
    "PART_ENVS",
    "PolicySpec",
    "BenchmarkResult",
    "run_suite",
    "classical_spec",
    "random_spec",
    "learned_spec",
    "oracle_spec",
    "run_label",
    "target_pose",
    "PARTS",
    "SIZES",
]

PARTS = ("p2p", "p2p_rig", "lpath", "curvature", "random_reach", "random_path", "shifted")
PART_ENVS = {
    "p2p": "SoftArm-Reach-v0",
    "p2p_rig": "SoftArm-Reach-v0",
    "random_reach": "SoftArm-Reach-v0",
    "lpath": "SoftArm-PathTrack-v0",
    "random_path": "SoftArm-PathTrack-v0",
    "curvature": "SoftArm-Curvature-v0",
    "shifted": "SoftArm-Reach-v0",
}
"""The env each part runs in (a learned policy takes the parts of its task: any tier, model or version)."""

POINT_TARGETS: dict[str, tuple[float, ...]] = {
    "A": (-15, -15, -10, -10, -5, -5),
    "B": (10, 10, 10, 10, 10, 10),
    "C": (-20, -10, 0, 10, 20, 25),
    "D": (25, 15, 5, -5, -15, -25),
}
"""Curvature vectors (1/m) whose end-effector poses are the point-to-point targets (SPEC 5.1)."""

PAPER_TABLE_IV = {  # paper Table IV, hardware: mean +- s.d.
    "A": {"pos_cm": (0.95, 0.42), "rot_deg": (1.75, 1.26)},
    "B": {"pos_cm": (0.45, 0.17), "rot_deg": (0.58, 0.58)},
    "C": {"pos_cm": (0.61, 0.13), "rot_deg": (0.91, 0.58)},
    "D": {"pos_cm": (0.84, 0.22), "rot_deg": (1.28, 0.60)},
}

TRACKING_SETTLE_S = 3.0
"""Curvature-tracking errors are taken after this approach from the straight rest state, s."""

SEEDS = {
    "p2p": 0,
    "p2p_rig": 40_000,
    "lpath": 100,
    "curvature": 200,
    "random_reach": 10_000,
    "random_path": 20_000,
    "shifted": 30_000,
}
"""First env seed of each part; trial i uses first + i."""


def target_pose(name: str) -> tuple[float, float, float]:
    """End-effector pose (x, y, theta) of point-to-point target ``name``."""
    k = np.asarray(POINT_TARGETS[name], dtype=float)
    arm = ArmParams()  # the suite is defined on the paper's arm
    pose = kin.point_poses(k, arm.segment_length, kin.end_effector(arm.n_segments, arm.segment_length))[0]
    return float(pose[0]), float(pose[1]), float(kin.wrap_angle(pose[2]))


@dataclass
class PolicySpec:
    """How to build a policy for an env: a name, its control mode and a factory ``env -> policy``."""

    name: str
    control_mode: str
    factory: Callable[[gym.Env], Any]
    env_kwargs: dict = field(default_factory=dict)
    trained_on: str | None = None
    """The env id a learned policy was trained on (it runs only that env's parts); None: any."""
    parts: tuple[str, ...] | None = None
    """The only parts it runs (an oracle that needs drawn targets); None: every part ``trained_on`` allows."""

    def supports(self, part: str) -> bool:
        if self.parts is not None and part not in self.parts:
            return False
        return self.trained_on is None or task_family(PART_ENVS[part]) == task_family(self.trained_on)


def task_family(env_id: str) -> str:
    """The task of an id, whatever its tier, model or version: ``SoftArm-Reach-Medium-Rig-v1`` -> ``SoftArm-Reach``."""
    from softarm_gym.envs.registration import EnvId

    return EnvId.parse(env_id).task


def classical_spec(control_mode: str = "curvature", segment_control: str = "tuned", **ik) -> PolicySpec:
    """The classical controller (:class:`~softarm_gym.control.classical.ClassicalPolicy`), self-calibrated:
    ``"tuned"`` (the default: the strongest classical stack, column ``classical-tuned-<mode>``), ``"paper"`` (the
    paper's stack as published: Alg. 1 estimate, pure PI; ``classical-paper-<mode>``) or ``"default"`` (the env's
    default stack, the classical controller of releases before the tuned one; ``classical-default-<mode>``)."""
    from softarm_gym.control.classical import ClassicalPolicy, IKSettings

    if segment_control not in ("tuned", "paper", "default"):
        raise ValueError(f"segment_control must be 'tuned', 'paper' or 'default', got {segment_control!r}")
    settings = IKSettings(**ik)
    name = f"classical-{segment_control}-{control_mode}"
    kwargs = {} if segment_control == "tuned" else {"segment_control": segment_control}
    stack = "env" if segment_control == "default" else "tuned"
    return PolicySpec(name, control_mode, lambda env: ClassicalPolicy(env, ik=settings, stack=stack), env_kwargs=kwargs)


def oracle_spec() -> PolicySpec:
    """The open-loop piston step that knows the target's curvatures (:class:`~softarm_gym.evaluation.oracle.
    OracleStep`): a reference limit, never a competitor; it runs the cases with drawn targets only."""
    from softarm_gym.evaluation.oracle import OracleStep

    return PolicySpec("oracle-step", "piston", OracleStep, trained_on="SoftArm-Reach-v0", parts=("random_reach",))


def random_spec(control_mode: str = "curvature", seed: int = 0) -> PolicySpec:
    """Uniform random actions."""
    from softarm_gym.control.classical import RandomPolicy

    return PolicySpec(f"random-{control_mode}", control_mode, lambda env: RandomPolicy(env, seed))


def learned_spec(path: Path | str, name: str | None = None, trust_pickle: bool = False) -> PolicySpec:
    """A :class:`PolicySpec` for a trained model (run directory,
    pickle-free policy, or an SB3 .zip with ``trust_pickle``)."""
    from softarm_gym.policies.learned import LearnedPolicy, find_model, policy_env_kwargs

    _, model_path, _, config = find_model(Path(path))
    if not config:
        raise FileNotFoundError(f"{path}: no config.json beside the model (needed for its env and control mode)")
    mode = config.get("env_kwargs", {}).get("control_mode", "curvature")
    label = name or run_label(model_path)
    return PolicySpec(
        label,
        mode,
        lambda env: LearnedPolicy(env, path, label, trust_pickle=trust_pickle),
        env_kwargs=policy_env_kwargs(config),
        trained_on=config["env_id"],
    )


def run_label(model_path: Path) -> str:
    """A learned policy's column: its run directory's name (``<env>__<algo>__<seed>__<time>``, unique per run as
    rl-zoo's ``<env>_<index>``), with the file's stem when it is not the run's standard best or last policy;
    reduced to letters, digits, ``.``, ``_`` and ``-``, since it names the policy's result file."""
    stem = model_path.name.removesuffix(".json").removesuffix(".safetensors").removesuffix(".zip")
    standard = stem in ("best_policy", "last_policy", "policy", "best", "last")
    raw = model_path.parent.name + ("" if standard else f"-{stem}")
    return re.sub(r"[^A-Za-z0-9._-]+", "_", raw).strip("._") or "learned"


# ---------------------------------------------------------------------- rollouts
def _episode(
    env: gym.Env, policy, seed: int, keep: tuple[str, ...] = (), options: dict | None = None
) -> dict[str, Any]:
    """Run one episode; returns per-step arrays of the info keys in ``keep`` plus time and the arm."""
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset"):
        policy.reset()
    log: dict[str, list] = {k: [] for k in (*keep, "time", "true_markers")}
    start = True
    while True:
        action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
        start = False
        obs, _, terminated, truncated, info = env.step(action)
        state = env.unwrapped.arm_state  # type: ignore[attr-defined]
        log["time"].append(state.time)
        log["true_markers"].append(state.true_markers)
        for key in keep:
            log[key].append(info[key])
        if terminated or truncated:
            break
    out: dict[str, Any] = {k: np.asarray(v) for k, v in log.items()}
    out["final_info"] = info
    out["faulted"] = bool(terminated)
    _progress.tick()
    return out


def _mean_sd(values) -> dict[str, float]:
    """Mean and sample s.d.; a trial that never settled (inf) makes the mean inf and the s.d. NaN."""
    v = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(v)):
        return {"mean": float("inf") if np.any(np.isinf(v)) else float("nan"), "sd": float("nan")}
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0}


def _settle_time(times: np.ndarray, pos_err: np.ndarray, tol: float = 0.005) -> float:
    """First time after which the position error stays below ``tol`` (inf if never)."""
    outside = np.nonzero(pos_err >= tol)[0]
    if len(outside) == 0:
        return float(times[0])
    return float(times[outside[-1] + 1]) if outside[-1] + 1 < len(times) else float("inf")


def _make(env_id: str, spec: PolicySpec, **kwargs):
    env = gym.make(env_id, control_mode=spec.control_mode, **{**spec.env_kwargs, **kwargs})
    return env, spec.factory(env)


_REACH_KEYS = ("true_pos_error_m", "true_rot_error_rad", "pos_error_m", "rot_error_rad", "is_success")
SETTLE_S = 5.0
"""Reach errors are averaged after this settling period (over the sixth second of the episode), s."""


def _reach_trial(env, policy, seed: int, part: str, case: str, target=None) -> tuple[dict, dict]:
    """One reach episode from rest (to ``target``, else the env's): (per-trial row, the episode log)."""
    ep = _episode(env, policy, seed, _REACH_KEYS, None if target is None else {"target": target})
    window = ep["time"] > SETTLE_S + 1e-9
    row = {
        "part": part,
        "case": case,
        "seed": seed,
        "pos_error_cm": 100 * float(ep["true_pos_error_m"][window].mean()),
        "rot_error_deg": float(np.rad2deg(ep["true_rot_error_rad"][window].mean())),
        "measured_pos_error_cm": 100 * float(ep["pos_error_m"][window].mean()),
        "measured_rot_error_deg": float(np.rad2deg(ep["rot_error_rad"][window].mean())),
        "success": bool(ep["is_success"][-1]),
        "settle_s": _settle_time(ep["time"], ep["true_pos_error_m"]),
        "faulted": ep["faulted"],
    }
    return row, ep


def _column(rows: list[dict], key: str) -> np.ndarray:
    return np.array([r[key] for r in rows], dtype=float)


def run_point_to_point(spec: PolicySpec, trials: int = 10, part: str = "p2p", **env_kwargs) -> dict:
    """Table IV: targets A-D, ``trials`` from rest each, error over the sixth second."""
    out: dict[str, Any] = {"targets": {}, "trials": []}
    for name in POINT_TARGETS:
        env, policy = _make("SoftArm-Reach-v0", spec, target=target_pose(name), **env_kwargs)
        rows, shapes = [], []
        for i in range(trials):
            row, ep = _reach_trial(env, policy, SEEDS[part] + i, part, name)
            rows.append(row)
            shapes.append(ep["true_markers"][-1].tolist())
        env.close()
        out["trials"] += rows
        out["targets"][name] = {
            "pose": target_pose(name),
            "pos_error_cm": _mean_sd(_column(rows, "pos_error_cm")),
            "rot_error_deg": _mean_sd(_column(rows, "rot_error_deg")),
            "measured_pos_error_cm": _mean_sd(_column(rows, "measured_pos_error_cm")),
            "measured_rot_error_deg": _mean_sd(_column(rows, "measured_rot_error_deg")),
            "success_rate": float(_column(rows, "success").mean()),
            "settle_s": _mean_sd(_column(rows, "settle_s")),
            "final_markers": shapes,
        }
    t = out["targets"]
    out["overall"] = {
        "pos_error_cm": float(np.mean([t[k]["pos_error_cm"]["mean"] for k in t])),
        "rot_error_deg": float(np.mean([t[k]["rot_error_deg"]["mean"] for k in t])),
        "max_trial_pos_error_cm": float(max(r["pos_error_cm"] for r in out["trials"])),
        "success_rate": float(np.mean([t[k]["success_rate"] for k in t])),
    }
    return out


def run_l_path(spec: PolicySpec, trials: int = 10, **env_kwargs) -> dict:
    """The L path: errors over time (mean over trials) and their time averages after reaching A."""
    from softarm_gym.tasks import l_path

    env, policy = _make("SoftArm-PathTrack-v0", spec, path="L", **env_kwargs)
    path = l_path()
    C, B = path.poses[2, :2], path.poses[3, :2]
    pos, rot, tips, trials_out = [], [], [], []
    for i in range(trials):
        seed = SEEDS["lpath"] + i
        ep = _episode(env, policy, seed, ("true_pos_error_m", "true_rot_error_rad"))
        tip = ep["true_markers"][:, -1, :]
        pos.append(ep["true_pos_error_m"])
        rot.append(ep["true_rot_error_rad"])
        tips.append(tip)
        after = ep["time"] >= 5.0
        trials_out.append(
            {
                "part": "lpath",
                "case": "L",
                "seed": seed,
                "pos_error_cm": 100 * float(ep["true_pos_error_m"][after].mean()),
                "rot_error_deg": float(np.rad2deg(ep["true_rot_error_rad"][after].mean())),
                "closest_to_C_cm": 100 * float(np.min(np.linalg.norm(tip - C, axis=1))),
                "final_to_B_cm": 100 * float(np.linalg.norm(tip[-1] - B)),
                "faulted": ep["faulted"],
            }
        )
    env.close()
    times = ep["time"]
    mean_pos, mean_rot = np.mean(pos, axis=0), np.mean(rot, axis=0)
    after = times >= 5.0
    return {
        "time_s": times.tolist(),
        "mean_pos_error_cm": (100 * mean_pos).tolist(),
        "mean_rot_error_deg": np.rad2deg(mean_rot).tolist(),
        "tip_trajectories": [t.tolist() for t in tips],
        "time_avg_pos_error_cm": 100 * float(mean_pos[after].mean()),
        "time_avg_rot_error_deg": float(np.rad2deg(mean_rot[after].mean())),
        "closest_to_C_cm": float(max(t["closest_to_C_cm"] for t in trials_out)),
        "final_to_B_cm": float(max(t["final_to_B_cm"] for t in trials_out)),
        "trials": trials_out,
    }


def _zero_crossings(times: np.ndarray, ref: np.ndarray) -> np.ndarray:
    sign = np.sign(ref)
    idx = np.nonzero(sign[:-1] * sign[1:] < 0)[0]
    return times[idx]


def run_curvature(spec: PolicySpec, trials: int = 3, **env_kwargs) -> dict:
    """Fig. 10 (segment 2, one cylinder) and Fig. 11 (segment 4, crossing zero), 18 s each."""
    out: dict[str, Any] = {"profiles": {}, "trials": []}
    for profile, segment in (("fig10", 1), ("fig11", 3)):
        env, policy = _make("SoftArm-Curvature-v0", spec, profile=profile, **env_kwargs)
        rms, peak, spike, mrms, full = [], [], [], [], []
        for i in range(trials):
            seed = SEEDS["curvature"] + i
            ep = _episode(env, policy, seed, ("true_curvature_error", "curvature_error"))
            t = ep["time"]
            err = ep["true_curvature_error"][:, segment]
            ref = np.array([env.unwrapped.task.profile(s)[segment] for s in t])
            late = t >= TRACKING_SETTLE_S  # after the approach from the straight rest state
            rms.append(float(np.sqrt(np.mean(err[late] ** 2))))
            peak.append(float(np.max(np.abs(err[late]))))
            full.append(float(np.sqrt(np.mean(err**2))))
            mrms.append(float(np.sqrt(np.mean(ep["curvature_error"][late, segment] ** 2))))
            crossings = _zero_crossings(t, ref)
            near = np.zeros_like(t, dtype=bool)
            for c in crossings:
                near |= np.abs(t - c) <= 0.5
            spike.append(float(np.max(np.abs(err[near]))) if near.any() else 0.0)
            out["trials"].append(
                {
                    "part": "curvature",
                    "case": profile,
                    "seed": seed,
                    "rms_error": rms[-1],
                    "max_error": peak[-1],
                    "zero_crossing_spike": spike[-1],
                    "faulted": ep["faulted"],
                }
            )
        env.close()
        out["profiles"][profile] = {
            "segment": segment + 1,
            "rms_error": _mean_sd(rms),
            "max_error": _mean_sd(peak),
            "measured_rms_error": _mean_sd(mrms),
            "rms_error_full_episode": _mean_sd(full),
            "zero_crossing_spike": float(max(spike)),
            "time_s": t.tolist(),
            "reference": ref.tolist(),
            "true": (ref - err).tolist(),
            "error": err.tolist(),
        }
    return out


def run_random_reach(spec: PolicySpec, n_targets: int = 100, **env_kwargs) -> dict:
    """100 seeded reachable targets (curvatures drawn in +-25 1/m), error over the sixth second."""
    env, policy = _make("SoftArm-Reach-v0", spec, **env_kwargs)
    rows = [
        _reach_trial(env, policy, SEEDS["random_reach"] + i, "random_reach", f"target{i}")[0] for i in range(n_targets)
    ]
    env.close()
    return {
        "n": n_targets,
        "success_rate": float(_column(rows, "success").mean()),
        "pos_error_cm": _mean_sd(_column(rows, "pos_error_cm")),
        "rot_error_deg": _mean_sd(_column(rows, "rot_error_deg")),
        "trials": rows,
    }


PATH_AFTER_S = 5.0
"""Path errors are averaged from this time on (the random paths hold their first pose this long), s."""


def _path_trial(env, policy, seed: int, part: str, case: str) -> tuple[dict, dict]:
    """One path episode from rest (the env's path for ``seed``): (per-trial row, the episode log)."""
    ep = _episode(env, policy, seed, ("true_pos_error_m", "true_rot_error_rad"))
    after = ep["time"] >= PATH_AFTER_S
    row = {
        "part": part,
        "case": case,
        "seed": seed,
        "pos_error_cm": 100 * ep["true_pos_error_m"][after].mean(),
        "rot_error_deg": float(np.rad2deg(ep["true_rot_error_rad"][after].mean())),
        "faulted": ep["faulted"],
    }
    return row, ep


def run_random_path(spec: PolicySpec, n_paths: int = 20, **env_kwargs) -> dict:
    """20 seeded random reachable paths, error averaged after the first 5 s."""
    env, policy = _make("SoftArm-PathTrack-v0", spec, path="random", **env_kwargs)
    trials = [_path_trial(env, policy, SEEDS["random_path"] + i, "random_path", f"path{i}")[0] for i in range(n_paths)]
    env.close()
    return {
        "n": n_paths,
        "pos_error_cm": _mean_sd(_column(trials, "pos_error_cm")),
        "rot_error_deg": _mean_sd(_column(trials, "rot_error_deg")),
        "trials": trials,
    }


TABLE_IV_STEPS = (180, 200)
"""Steady-state Table IV: the error is averaged over steps 180-200 (the 10th second) from rest."""


def steady_point_to_point(
    spec: PolicySpec,
    trials: int = 10,
    targets: tuple[str, ...] = tuple(POINT_TARGETS),
    seed: int = SEEDS["p2p"],
    **env_kwargs,
) -> dict[str, dict[str, float]]:
    """Table IV at steady state: per target, mean and s.d. over ``trials`` from rest of the true
    position (cm) and rotation (deg) error over steps 180-200, and the rotation error as measured
    (the markers' tangent, as the paper's mocap measured it)."""
    first, last = TABLE_IV_STEPS
    out = {}
    for name in targets:
        env, policy = _make("SoftArm-Reach-v0", spec, target=target_pose(name), max_episode_steps=last, **env_kwargs)
        pos, rot, measured_rot = [], [], []
        for i in range(trials):
            ep = _episode(env, policy, seed + i, ("true_pos_error_m", "true_rot_error_rad", "rot_error_rad"))
            if ep["faulted"]:
                raise RuntimeError(f"{spec.name}: trial {i} on target {name} faulted: {ep['final_info'].get('fault')}")
            pos.append(100 * float(ep["true_pos_error_m"][first:].mean()))
            rot.append(float(np.rad2deg(ep["true_rot_error_rad"][first:].mean())))
            measured_rot.append(float(np.rad2deg(ep["rot_error_rad"][first:].mean())))
        env.close()
        out[name] = {
            "pos_cm": float(np.mean(pos)),
            "pos_sd_cm": float(np.std(pos, ddof=1)) if trials > 1 else 0.0,
            "rot_deg": float(np.mean(rot)),
            "rot_sd_deg": float(np.std(rot, ddof=1)) if trials > 1 else 0.0,
            "measured_rot_deg": float(np.mean(measured_rot)),
        }
    return out


def shifted_rigs() -> list[RigInstance]:
    """The 20 fixed rig instances of the robustness split (``shifted_rigs.json`` in the package:
    drawn once with ``draw_instance(np.random.default_rng([2014, i]), 1.0)``; fixed in the file so
    that a later change of the ranges leaves the split as it is). No training or tuning uses them."""
    from importlib import resources

    data = json.loads(resources.files("softarm_gym.evaluation").joinpath("shifted_rigs.json").read_text())
    return [RigInstance.from_dict(d) for d in data["instances"]]


def run_shifted(spec: PolicySpec, n_rigs: int = 20, random_targets: int = 5, **env_kwargs) -> dict:
    """Targets A-D and ``random_targets`` seeded random targets on each shifted rig, from rest;
    the error over the sixth second. Per rig the mean over its targets; across rigs mean, worst, s.d.
    One env per rig (a self-calibrating policy calibrates once per rig, as in a lab)."""
    kwargs = {**env_kwargs, "realism": "rig"}
    trials, per_rig = [], []
    for r, instance in enumerate(shifted_rigs()[:n_rigs]):
        rows: list[dict[str, Any]] = []
        cases = [(name, target_pose(name)) for name in POINT_TARGETS] + [
            (f"target{i}", None) for i in range(random_targets)
        ]
        env, policy = _make("SoftArm-Reach-v0", spec, rig_instance=instance, **kwargs)
        for case, target in cases:
            seed = SEEDS["shifted"] + 100 * r + len(rows)
            row, _ = _reach_trial(env, policy, seed, "shifted", f"rig{r}-{case}", target)
            rows.append({**row, "rig": r})
        env.close()
        trials += rows
        per_rig.append(
            {
                "rig": r,
                "pos_error_cm": float(np.mean(_column(rows, "pos_error_cm"))),
                "rot_error_deg": float(np.mean(_column(rows, "rot_error_deg"))),
                "success_rate": float(np.mean(_column(rows, "success"))),
            }
        )
    pos = np.array([p["pos_error_cm"] for p in per_rig])
    rot = np.array([p["rot_error_deg"] for p in per_rig])
    return {
        "n_rigs": len(per_rig),
        "random_targets": random_targets,
        "per_rig": per_rig,
        "trials": trials,
        "pos_error_cm": {"mean": float(pos.mean()), "worst": float(pos.max()), "sd": float(pos.std(ddof=1))},
        "rot_error_deg": {"mean": float(rot.mean()), "worst": float(rot.max()), "sd": float(rot.std(ddof=1))},
        "success_rate": float(np.mean([p["success_rate"] for p in per_rig])),
    }


# ---------------------------------------------------------------------- results
@dataclass
class BenchmarkResult:
    """Everything one policy scored, with the settings needed to reproduce it."""

    policy: str
    control_mode: str
    env_kwargs: dict
    parts: dict[str, dict]
    settings: dict
    seeds: dict = field(default_factory=lambda: dict(SEEDS))
    version: str = __version__
    machine: str = field(default_factory=lambda: f"{platform.node()} {platform.processor() or platform.machine()}")
    wall_time_s: float = 0.0

    def to_json(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=1, default=_jsonable))

    @classmethod
    def from_json(cls, path: str | Path) -> BenchmarkResult:
        return cls(**json.loads(Path(path).read_text()))

    def trial_rows(self) -> list[dict]:
        rows = []
        for part in self.parts.values():
            for t in part.get("trials", []):
                rows.append({"policy": self.policy, "control_mode": self.control_mode, **t})
        return rows

    def to_csv(self, path: str | Path) -> None:
        rows = self.trial_rows()
        keys = sorted({k for r in rows for k in r}, key=lambda k: (k not in ("policy", "part", "case", "seed"), k))
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=keys)
            writer.writeheader()
            writer.writerows(rows)

    def summary(self) -> dict[str, float]:
        """The headline numbers, one flat dict (what the comparison table prints)."""
        s: dict[str, float] = {}
        p = self.parts
        if "p2p_rig" in p:
            s.update({f"p2p_rig_{k}": v for k, v in p["p2p_rig"]["overall"].items()})
        if "p2p" in p:
            for name, t in p["p2p"]["targets"].items():
                s[f"p2p_{name}_pos_cm"] = t["pos_error_cm"]["mean"]
                s[f"p2p_{name}_pos_sd_cm"] = t["pos_error_cm"]["sd"]
                s[f"p2p_{name}_rot_deg"] = t["rot_error_deg"]["mean"]
                s[f"p2p_{name}_rot_sd_deg"] = t["rot_error_deg"]["sd"]
                s[f"p2p_{name}_success"] = t["success_rate"]
                s[f"p2p_{name}_settle_s"] = t["settle_s"]["mean"]
            s.update({f"p2p_{k}": v for k, v in p["p2p"]["overall"].items()})
        if "lpath" in p:
            for k in ("time_avg_pos_error_cm", "time_avg_rot_error_deg", "closest_to_C_cm", "final_to_B_cm"):
                s[f"lpath_{k}"] = p["lpath"][k]
        if "curvature" in p:
            for name, c in p["curvature"]["profiles"].items():
                s[f"{name}_rms"] = c["rms_error"]["mean"]
                s[f"{name}_max"] = c["max_error"]["mean"]
                s[f"{name}_zero_crossing_spike"] = c["zero_crossing_spike"]
        if "random_reach" in p:
            r = p["random_reach"]
            s["random_reach_success"] = r["success_rate"]
            s["random_reach_pos_cm"] = r["pos_error_cm"]["mean"]
            s["random_reach_rot_deg"] = r["rot_error_deg"]["mean"]
        if "random_path" in p:
            s["random_path_pos_cm"] = p["random_path"]["pos_error_cm"]["mean"]
            s["random_path_rot_deg"] = p["random_path"]["rot_error_deg"]["mean"]
        if "shifted" in p:
            for key in ("mean", "worst", "sd"):
                s[f"shifted_pos_{key}_cm"] = p["shifted"]["pos_error_cm"][key]
                s[f"shifted_rot_{key}_deg"] = p["shifted"]["rot_error_deg"][key]
            s["shifted_success"] = p["shifted"]["success_rate"]
        return s


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    return str(x)


SIZES: dict[str, dict[str, int]] = {
    "full": {"trials": 10, "rig_trials": 5, "lpath": 10, "curv": 3, "targets": 100, "paths": 20, "rigs": 20,
             "rig_targets": 5},
    "main": {"trials": 5, "rig_trials": 5, "lpath": 5, "curv": 2, "targets": 50, "paths": 10, "rigs": 20,
             "rig_targets": 1},
    "quick": {"trials": 2, "rig_trials": 1, "lpath": 1, "curv": 1, "targets": 10, "paths": 2, "rigs": 4,
              "rig_targets": 1},
}  # fmt: skip
"""Case counts of the suite. ``full``: the benchmark's own (``benchmark``, ``reproduce``, ``compare --full``).
``main``: the main job's (``compare``), about 55 % of the full work: every part and all 20 shifted rigs (with
targets A-D and one random target each) stay, the repeated trials and random cases are halved. ``quick``: a
smoke run of about a minute."""


def run_suite(
    spec: PolicySpec, parts: tuple[str, ...] = PARTS, quick: bool = False, size: str | None = None, **env_kwargs
) -> BenchmarkResult:
    """Run ``spec`` on the chosen parts at ``size`` (:data:`SIZES`; default ``"quick"`` if ``quick``, else
    ``"full"``). The result's ``settings`` hold the counts and each part's wall time."""
    unknown = set(parts) - set(PARTS)
    if unknown:
        raise ValueError(f"unknown benchmark part(s) {sorted(unknown)}; choose from {PARTS}")
    size = size or ("quick" if quick else "full")
    if size not in SIZES:
        raise ValueError(f"size must be one of {list(SIZES)}, got {size!r}")
    n = SIZES[size]
    start = time.perf_counter()
    runs: dict[str, tuple[int, Callable[[], dict]]] = {  # part: (episodes, run)
        "p2p": (len(POINT_TARGETS) * n["trials"], lambda: run_point_to_point(spec, n["trials"], **env_kwargs)),
        "p2p_rig": (
            len(POINT_TARGETS) * n["rig_trials"],
            lambda: run_point_to_point(spec, n["rig_trials"], "p2p_rig", **{**env_kwargs, "realism": "rig"}),
        ),
        "lpath": (n["lpath"], lambda: run_l_path(spec, n["lpath"], **env_kwargs)),
        "curvature": (2 * n["curv"], lambda: run_curvature(spec, n["curv"], **env_kwargs)),
        "random_reach": (n["targets"], lambda: run_random_reach(spec, n["targets"], **env_kwargs)),
        "random_path": (n["paths"], lambda: run_random_path(spec, n["paths"], **env_kwargs)),
        "shifted": (
            n["rigs"] * (len(POINT_TARGETS) + n["rig_targets"]),
            lambda: run_shifted(spec, n["rigs"], n["rig_targets"], **env_kwargs),
        ),
    }
    results: dict[str, dict] = {}
    walls: dict[str, float] = {}
    for part in PARTS:  # in the suite's order, whatever the order asked
        if part in parts:
            episodes, run = runs[part]
            began = time.perf_counter()
            with _progress.progress(episodes, f"{spec.name} {part}"):
                results[part] = run()
            walls[part] = round(time.perf_counter() - began, 2)
    return BenchmarkResult(
        policy=spec.name,
        control_mode=spec.control_mode,
        env_kwargs={**spec.env_kwargs, **env_kwargs},
        parts=results,
        settings={"quick": size == "quick", "size": size, **n, "part_wall_s": walls},
        wall_time_s=time.perf_counter() - start,
    )
