"""Model-fidelity and algorithm measurements behind the figures in ``docs/model.md``.

Run ``python -m softarm_gym.evaluation.model_figures`` to regenerate them all (a minute or
two), or one of ``fidelity``, ``convergence``, ``settling``, ``ik``,
``alpha``, ``iterations``, ``timing``. The tests call the same functions on smaller inputs.
"""

from __future__ import annotations

import itertools
import json
import time
from dataclasses import replace

import mujoco
import numpy as np

from softarm_gym import kinematics as kin
from softarm_gym._cli import command_parser
from softarm_gym.params import ArmParams, ModelParams, SystemParams
from softarm_gym.physics.model import build_model

__all__ = [
    "static_marker_error",
    "step_response_tip",
    "release_settling_time",
    "first_mode",
    "ik_success",
    "ik_transpose_residuals",
    "control_step_time",
]


def static_marker_error(curvature: float, links_per_segment: int, arm: ArmParams | None = None) -> float:
    """Worst marker distance (m) to the PCC arm over all sign patterns of ``+-curvature``.

    Under a uniform moment M each hinge of a segment turns exactly M l / EI =
    k l (the tendon applies M to every hinge), so the equilibrium shape is set
    directly and only the geometry of the chain is measured; the tests also
    check that the dynamic equilibrium is this shape.
    """
    arm = arm or ArmParams()
    m = build_model(arm, ModelParams(links_per_segment=links_per_segment))
    d = mujoco.MjData(m)
    sites = [m.site(f"marker{i}").id for i in range(arm.n_segments + 1)]
    worst = 0.0
    for signs in itertools.product((-1.0, 1.0), repeat=arm.n_segments):
        k = curvature * np.array(signs)
        d.qpos[:] = np.repeat(k * arm.segment_length / links_per_segment, links_per_segment)
        mujoco.mj_kinematics(m, d)
        err = d.site_xpos[sites, :2] - kin.marker_positions(k, arm.segment_length, arm.base_angle)
        worst = max(worst, float(np.max(np.hypot(err[:, 0], err[:, 1]))))
    return worst


STANDARD_STEP = np.array([20.0, -15.0, 25.0, -10.0, 30.0, -20.0])
"""Curvatures (1/m) of the standard step response: a moment step on every segment."""


def step_response_tip(
    links_per_segment: int,
    timestep: float = 1e-3,
    curvatures: np.ndarray = STANDARD_STEP,
    duration: float = 2.0,
    sample_period: float = 0.01,
) -> np.ndarray:
    """Tip positions (m) every ``sample_period`` after a step of moments EI k on all segments, from rest."""
    arm = ArmParams()
    m = build_model(arm, ModelParams(links_per_segment=links_per_segment, timestep=timestep))
    d = mujoco.MjData(m)
    tip = m.site(f"marker{arm.n_segments}").id
    d.ctrl[[m.actuator(f"seg{i}_moment").id for i in range(arm.n_segments)]] = arm.bending_stiffness * curvatures
    per_sample = round(sample_period / timestep)
    out = []
    for _ in range(round(duration / sample_period)):
        mujoco.mj_step(m, d, per_sample)
        out.append(d.site_xpos[tip, :2].copy())
    return np.array(out)


def release_settling_time(
    arm: ArmParams | None = None, curvature: float = 20.0, tolerance: float = 2e-3, duration: float = 6.0
) -> float:
    """Time (s) until the tip stays within ``tolerance`` of rest after release from a uniform bend."""
    arm = arm or ArmParams()
    model_params = ModelParams()
    m = build_model(arm, model_params)
    d = mujoco.MjData(m)
    d.qpos[:] = curvature * arm.segment_length / model_params.links_per_segment
    tip = m.site(f"marker{arm.n_segments}").id
    rest = kin.marker_positions(np.zeros(arm.n_segments), arm.segment_length, arm.base_angle)[-1]
    last_outside = 0.0
    for i in range(round(duration / m.opt.timestep)):
        mujoco.mj_step(m, d)
        if np.linalg.norm(d.site_xpos[tip, :2] - rest) > tolerance:
            last_outside = (i + 1) * m.opt.timestep
    return last_outside


def first_mode(arm: ArmParams | None = None) -> tuple[float, float]:
    """Natural frequency (Hz) and damping ratio of the slowest oscillatory mode, linearized at rest."""
    m = build_model(arm or ArmParams(), ModelParams())
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    A = np.zeros((2 * m.nv, 2 * m.nv))
    mujoco.mjd_transitionFD(m, d, 1e-6, True, A, None, None, None)
    poles = np.log(np.linalg.eigvals(A).astype(complex)) / m.opt.timestep
    oscillatory = poles[np.abs(poles.imag) > 1e-3]
    slowest = oscillatory[np.argmin(np.abs(oscillatory))]
    return float(np.abs(slowest) / (2 * np.pi)), float(-slowest.real / np.abs(slowest))


def _random_targets(n: int, seed: int, arm: ArmParams, k_range: float = 30.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ks = rng.uniform(-k_range, k_range, (n, arm.n_segments))
    tip = kin.end_effector(arm.n_segments, arm.segment_length)
    return kin.point_poses(ks, arm.segment_length, tip, arm.base_angle)[:, 0, :]


def ik_success(n: int = 100, seed: int = 0, method: kin.IKMethod = "dls", **kwargs) -> tuple[float, list[kin.IKResult]]:
    """Fraction of ``n`` random reachable tip targets solved from the straight arm."""
    arm = ArmParams()
    tip = kin.end_effector(arm.n_segments, arm.segment_length)
    results = [
        kin.solve_ik(
            t[None], arm.segment_length, tip, np.zeros(arm.n_segments), arm.base_angle, method=method, **kwargs
        )
        for t in _random_targets(n, seed, arm)
    ]
    return float(np.mean([r.converged for r in results])), results


def ik_transpose_residuals(
    n: int = 100, seed: int = 0, checkpoints: tuple[int, ...] = (1, 3, 10, 30, 100, 300, 1000)
) -> dict[int, dict[str, float]]:
    """Jacobian-transpose residual (median / 90th percentile position error, m) against iterations."""
    arm = ArmParams()
    tip = kin.end_effector(arm.n_segments, arm.segment_length)
    table: dict[int, list[float]] = {c: [] for c in checkpoints}
    for target in _random_targets(n, seed, arm):
        k = np.zeros(arm.n_segments)
        done = 0
        for c in checkpoints:
            r = kin.solve_ik(
                target[None],
                arm.segment_length,
                tip,
                k,
                arm.base_angle,
                method="transpose",
                max_iterations=c - done,
                position_tolerance=0.0,
                rotation_tolerance=0.0,
            )
            k, done = r.curvatures, c
            table[c].append(r.position_error)
    return {
        c: {
            "median_m": float(np.median(v)),
            "p90_m": float(np.percentile(v, 90)),
            "solved_frac": float(np.mean(np.array(v) < 1e-4)),
        }
        for c, v in table.items()
    }


def ik_step_size_sweep(
    alphas: tuple[float | None, ...] = (None, 1e3, 3e3, 1e4, 3e4, 1e5),
    iterations: tuple[int, ...] = (10, 50, 200),
    n: int = 100,
    seed: int = 0,
) -> dict[str, dict[int, float]]:
    """Median tip position error (m) of Jacobian-transpose IK after N iterations, per step size.

    ``None`` is the error-minimizing step (the default); the numbers are for
    the same random reachable targets from the straight arm.
    """
    arm = ArmParams()
    tip = kin.end_effector(arm.n_segments, arm.segment_length)
    targets = _random_targets(n, seed, arm)
    table: dict[str, dict[int, float]] = {}
    for alpha in alphas:
        row = {}
        for its in iterations:
            errs = [
                kin.solve_ik(
                    t[None],
                    arm.segment_length,
                    tip,
                    np.zeros(arm.n_segments),
                    arm.base_angle,
                    method="transpose",
                    max_iterations=its,
                    step_size=alpha,
                    position_tolerance=0.0,
                    rotation_tolerance=0.0,
                ).position_error
                for t in targets
            ]
            row[its] = float(np.median(errs))
        table["adaptive" if alpha is None else f"{alpha:g}"] = row
    return table


def baseline_iterations_sweep(iterations: tuple[int, ...] = (2, 5, 20, 50, 100), trials: int = 2) -> dict:
    """Closed-loop point-to-point error of the classical baseline vs IK iterations per control step."""
    from softarm_gym.evaluation.suite import classical_spec, run_point_to_point

    out = {}
    for its in iterations:
        r = run_point_to_point(classical_spec(iterations=its), trials=trials)
        out[its] = {
            "pos_error_cm": round(r["overall"]["pos_error_cm"], 4),
            "rot_error_deg": round(r["overall"]["rot_error_deg"], 3),
            "settle_s": round(float(np.mean([t["settle_s"]["mean"] for t in r["targets"].values()])), 2),
        }
    return out


def control_step_time(steps: int = 1000, params: SystemParams | None = None) -> float:
    """Median wall time (s) of one 50 ms control period of the simulation backend under random targets."""
    from softarm_gym.physics.sim import SimBackend

    backend = SimBackend(params)
    rng = np.random.default_rng(0)
    backend.reset(rng)
    times = []
    for i in range(steps):
        if i % 20 == 0:
            backend.set_piston_targets(rng.uniform(0, backend.stroke, backend.n_cylinders))
        t = time.perf_counter()
        backend.advance()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def _report(which: str) -> dict:
    out: dict = {}
    if which in ("fidelity", "all"):
        out["static_marker_error_mm"] = {
            f"K={K}": {f"|k|={c}": round(static_marker_error(c, K) * 1e3, 3) for c in (20.0, 35.0)}
            for K in (3, 4, 5, 6, 8)
        }
    if which in ("convergence", "all"):
        ref = step_response_tip(12)
        out["step_tip_deviation_vs_K12_mm"] = {
            f"K={K},dt={dt * 1e3:g}ms": round(
                float(np.max(np.linalg.norm(step_response_tip(K, dt) - ref, axis=1))) * 1e3, 3
            )
            for K, dt in ((3, 1e-3), (4, 1e-3), (5, 1e-3), (6, 1e-3), (5, 2e-3))
        }
    if which in ("settling", "all"):
        f, zeta = first_mode()
        out["first_mode"] = {"frequency_hz": round(f, 3), "damping_ratio": round(zeta, 3)}
        out["release_from_20_settling_s"] = round(release_settling_time(), 3)
        out["settling_without_drag_s"] = round(release_settling_time(replace(ArmParams(), transfer_drag=0.0)), 3)
    if which in ("ik", "all"):
        frac, results = ik_success(method="dls", position_tolerance=5e-5, rotation_tolerance=np.deg2rad(0.05))
        out["ik_dls_success_frac"] = frac
        out["ik_dls_iterations_median"] = float(np.median([r.iterations for r in results]))
        out["ik_transpose_residual_vs_iterations"] = ik_transpose_residuals()
    if which in ("alpha", "all"):
        out["ik_transpose_median_error_m_by_step_size"] = ik_step_size_sweep()
    if which in ("iterations", "all"):
        out["baseline_p2p_by_ik_iterations_per_step"] = baseline_iterations_sweep()
    if which in ("timing", "all"):
        out["control_step_median_ms"] = round(control_step_time() * 1e3, 3)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = command_parser("python -m softarm_gym.evaluation.model_figures", __doc__)
    parser.add_argument(
        "which",
        nargs="?",
        default="all",
        choices=["all", "fidelity", "convergence", "settling", "ik", "alpha", "iterations", "timing"],
    )
    args = parser.parse_args(argv)
    print(json.dumps(_report(args.which), indent=2))


if __name__ == "__main__":
    main()
