"""Fit the simulator to logs: replay the logged commands, compare markers and piston feedback.

The unknowns are the fields of a :class:`~softarm_gym.realism.RigInstance` (the
non-idealities and the physical spread of one arm) around a prior (default: the rig preset's
nominal instance). They are fitted in the parametrization the data can see: each channel's
**static gain** (moment per pascal over the segment's bending stiffness, the only combination a
steady bend shows) apart from the segment's stiffness itself, so that "identifiable" means one
number. Every parameter is a dimensionless ``z = (value - prior) / scale`` with the scale of its
prior uncertainty (20 % of a factor, the documented range of an offset).

The fit is Levenberg-Marquardt (:func:`mujoco.minimize.least_squares`) on the residuals
``(simulated - logged) / sigma`` of every marker coordinate and piston feedback of every logged
frame, with finite-difference Jacobians whose columns are rolled out together, one
``mujoco.rollout`` call a control period for all of them (:class:`~softarm_gym.backend.BatchedBackend`).
The mocap latency is an integer: each candidate is tried at the prior and the best kept.

Identifiability comes from the Jacobian at the prior and again at the optimum: a parameter is
identifiable when its standard error (Gauss-Newton covariance, residual variance from the fit) is
below ``identifiable_below`` (default 1 %) of its scale; the others are held at the prior and named,
with the reason: no effect on the log (a zero Jacobian column), or an effect the others can make
too (a column inside their span).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from softarm_gym.envs.runlog import LogError, RunLog
from softarm_gym.params import SensorParams, SystemParams
from softarm_gym.physics.sim import SimBackend
from softarm_gym.realism import RealismRanges, RigInstance, fields_of

_MAGNITUDES = tuple(n for n in fields_of(RigInstance, "magnitude") if n not in ("stiction_ratio", "latency"))
"""The non-ideality magnitudes fitted as they are (the stiction ratio is fitted above 1; the latency, in
whole frames, is chosen by replay rather than fitted)."""

__all__ = ["Parameter", "parameters", "instance_from", "values_of", "Replay", "FitSettings", "FitResult", "fit"]


@dataclass(frozen=True)
class Parameter:
    """One fitted quantity: its name, the prior value and the scale of ``z``."""

    name: str
    prior: float
    scale: float
    low: float
    """Physical lower bound."""


def parameters(prior: RigInstance, ranges: RealismRanges | None = None) -> list[Parameter]:
    """The fitted parameter set around ``prior`` (its order is the ``z`` vector's)."""
    r = ranges or RealismRanges()
    n = len(prior.stiffness)
    c = prior.channel_compliance
    out = []
    for i in range(n):
        for side in ("agonist", "antagonist"):
            gain = getattr(prior, f"{side}_gain")[i] / (prior.stiffness[i] * c)
            out.append(Parameter(f"static_gain_{side}_{i}", gain, 0.2 * gain, 0.05 * gain))
    for i in range(n):
        out.append(Parameter(f"stiffness_{i}", prior.stiffness[i], 0.2 * prior.stiffness[i], 0.05))
    lag = prior.tube_resistance * c
    out.append(Parameter("pressure_lag", lag, 0.2 * lag, 0.05 * lag))
    for name in fields_of(prior, "factor"):
        if name == "tube_resistance":  # fitted as the pressure lag above
            continue
        value = float(getattr(prior, name))
        out.append(Parameter(name, value, 0.2 * value, 0.05 * value))
    for name in _MAGNITUDES:
        value = float(getattr(prior, name))
        out.append(Parameter(name, value, 0.2 * value if value > 0 else 1e-3, 0.0))
    out.append(Parameter("stiction_ratio", prior.stiction_ratio, 0.2 * max(prior.stiction_ratio - 1.0, 0.05), 1.0))
    offset = r.marker_offset if r.marker_offset > 0 else 5e-4
    for m, (tangent, _) in enumerate(prior.marker_offsets):
        out.append(Parameter(f"marker_offset_{m}", tangent, offset, -math.inf))
    angle = r.mocap_angle if r.mocap_angle > 0 else 0.01
    out.append(Parameter("mocap_angle", prior.mocap_angle, angle, -math.inf))
    shift = r.mocap_offset if r.mocap_offset > 0 else 1e-3
    out.append(Parameter("mocap_offset_x", prior.mocap_offset[0], shift, -math.inf))
    out.append(Parameter("mocap_offset_y", prior.mocap_offset[1], shift, -math.inf))
    return out


def _index(name: str) -> int:
    return int(name.rsplit("_", 1)[1])


def values_of(instance: RigInstance, params: Sequence[Parameter]) -> np.ndarray:
    """The physical values of ``params`` in ``instance`` (the inverse of :func:`instance_from`)."""
    out = []
    c = instance.channel_compliance
    for p in params:
        name = p.name
        if name.startswith("static_gain_agonist_"):
            out.append(instance.agonist_gain[_index(name)] / (instance.stiffness[_index(name)] * c))
        elif name.startswith("static_gain_antagonist_"):
            out.append(instance.antagonist_gain[_index(name)] / (instance.stiffness[_index(name)] * c))
        elif name == "pressure_lag":
            out.append(instance.tube_resistance * c)
        elif name.startswith("stiffness_"):
            out.append(instance.stiffness[_index(name)])
        elif name.startswith("marker_offset_"):
            out.append(instance.marker_offsets[_index(name)][0])
        elif name in ("mocap_offset_x", "mocap_offset_y"):
            out.append(instance.mocap_offset[0 if name.endswith("x") else 1])
        else:
            out.append(float(getattr(instance, name)))
    return np.array(out)


def instance_from(values: np.ndarray, params: Sequence[Parameter], base: RigInstance) -> RigInstance:
    """``base`` with the physical ``values`` of ``params`` in place (what is not fitted keeps
    base's value of it: a static gain, say, when only the stiffness is fitted)."""
    v = dict(zip((p.name for p in params), values.tolist(), strict=True))
    old = dict(zip((p.name for p in parameters(base)), values_of(base, parameters(base)).tolist(), strict=True))
    get = {**old, **v}.__getitem__
    n = len(base.stiffness)
    stiffness = tuple(get(f"stiffness_{i}") for i in range(n))
    c = get("channel_compliance")
    ago = tuple(get(f"static_gain_agonist_{i}") * stiffness[i] * c for i in range(n))
    ant = tuple(get(f"static_gain_antagonist_{i}") * stiffness[i] * c for i in range(n))
    offsets = tuple((get(f"marker_offset_{m}"), across) for m, (_, across) in enumerate(base.marker_offsets))
    fitted = {p.name for p in parameters(base)}
    scalars = {name: get(name) for name in fields_of(base, "factor", "magnitude", "angle") if name in fitted}
    return replace(
        base,
        stiffness=stiffness,
        agonist_gain=ago,
        antagonist_gain=ant,
        marker_offsets=offsets,
        mocap_offset=(get("mocap_offset_x"), get("mocap_offset_y")),
        tube_resistance=get("pressure_lag") / c,
        **scalars,
    )


class Replay:
    """The logged commands replayed on ``size`` simulated arms at once (noise-free mocap), for
    any candidate instances; returns residuals against the log."""

    def __init__(
        self,
        logs: Sequence[RunLog],
        params: SystemParams,
        size: int,
        marker_sigma: float = 2e-4,
        piston_sigma: float = 1e-4,
        num_threads: int = 2,
    ) -> None:
        self.episodes = [e for log in logs for e in log.episodes]
        self.params = replace(params, sensor=SensorParams.noise_free())
        period = float(logs[0].meta["control_period"])
        self.backends = [SimBackend(self.params, period, rig_model=True) for _ in range(size)]
        self.batch = SimBackend.batch(self.backends, num_threads)
        self.marker_sigma, self.piston_sigma = marker_sigma, piston_sigma
        self.rollouts = 0

    def simulate(self, instances: Sequence[RigInstance]) -> list[list[tuple[np.ndarray, np.ndarray]]]:
        """Per instance, per episode: simulated ``(markers (T+1, n+1, 2), pistons (T+1, 2n))``."""
        if len(instances) > len(self.backends):
            raise ValueError(f"{len(instances)} candidates for {len(self.backends)} arms")
        k = len(instances)
        out: list[list[tuple[np.ndarray, np.ndarray]]] = [[] for _ in range(k)]
        for episode in self.episodes:
            T = len(episode.piston_targets)
            markers = [np.empty((T + 1, *episode.markers.shape[1:])) for _ in range(k)]
            pistons = [np.empty((T + 1, episode.piston_positions.shape[1])) for _ in range(k)]
            for j, (backend, instance) in enumerate(zip(self.backends, instances, strict=False)):
                backend.apply_instance(instance)
                m = backend.reset(np.random.default_rng(0))
                markers[j][0], pistons[j][0] = m.markers, m.piston_positions
            for t in range(T):
                for j in range(k):
                    if episode.voltages is not None:
                        self.backends[j].set_voltages(episode.voltages[t])
                    else:
                        self.backends[j].set_piston_targets(episode.piston_targets[t])
                    self.batch.begin(j)
                self.batch.run()
                for j in range(k):
                    m = self.batch.end(j)
                    markers[j][t + 1], pistons[j][t + 1] = m.markers, m.piston_positions
            for j in range(k):
                out[j].append((markers[j], pistons[j]))
        self.rollouts += k
        return out

    def residuals(self, instances: Sequence[RigInstance]) -> np.ndarray:
        """``(m, k)``: scaled residuals of every candidate (columns)."""
        columns = []
        for simulated in self.simulate(instances):
            parts = []
            for episode, (markers, pistons) in zip(self.episodes, simulated, strict=True):
                d = (markers[:, 1:] - episode.markers[:, 1:]) / self.marker_sigma
                parts.append(np.where(np.isfinite(d), d, 0.0).ravel())  # a lost marker weighs nothing
                parts.append(((pistons - episode.piston_positions) / self.piston_sigma).ravel())
            columns.append(np.concatenate(parts))
        return np.stack(columns, axis=1)

    def tip_rms(self, instance: RigInstance) -> float:
        """RMS distance of the simulated tip marker from the logged one, m (lost frames skipped)."""
        errors = []
        for episode, (markers, _) in zip(self.episodes, self.simulate([instance])[0], strict=True):
            d = np.linalg.norm(markers[:, -1] - episode.markers[:, -1], axis=1)
            errors.append(d[np.isfinite(d)])
        return float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))


@dataclass(frozen=True)
class FitSettings:
    max_iterations: int = 5
    fd_step: float = 0.02
    """Finite-difference step in z (2 % of each parameter's scale): larger than round-off, smaller
    than the curvature of the residual; stick-slip makes smaller steps noisy."""
    identifiable_below: float = 0.01
    """Standard error, in units of the parameter's scale, below which a parameter is identifiable."""
    confounding_below: float = 0.02
    """Bias, as a fraction of its value, that the held parameters' prior uncertainty may cause in a
    fitted one (linearized, one standard deviation): above it the parameter is fitted but not claimed."""
    latencies: tuple[int, ...] = (0, 1, 2)
    marker_sigma: float = 2e-4
    piston_sigma: float = 1e-4
    num_threads: int = 2
    mu_factor: float = 4.0
    """Levenberg-Marquardt's regularizer grows by this after a rejected step (mujoco.minimize's
    default, 10^0.1, takes dozens of 0.5 s replays to back off where stick-slip makes the
    cost rough)."""
    verbose: int = 0


@dataclass
class FitResult:
    """What :func:`fit` found."""

    instance: RigInstance
    prior: RigInstance
    params: list[Parameter]
    values: dict[str, float]
    standard_errors: dict[str, float]
    identifiable: list[str]
    not_identifiable: dict[str, str]
    latency: int
    cost_before: float
    cost_after: float
    iterations: int
    rollouts: int
    wall_time_s: float
    trace: list[float] = field(default_factory=list)

    @property
    def unclaimed(self) -> list[str]:
        """Fitted (the twin carries their fitted values) but not claimed: the held parameters' prior
        uncertainty biases them past ``confounding_below``."""
        return [name for name in self.standard_errors if name not in self.identifiable]

    @property
    def held(self) -> list[str]:
        """Not fitted: the twin carries their prior values."""
        return [name for name in self.not_identifiable if name not in self.standard_errors]

    def summary(self) -> str:
        """The counts, in the words of the report's sections."""
        return (
            f"{len(self.identifiable)} parameters identified, {len(self.unclaimed)} fitted but not claimed, "
            f"{len(self.held)} held at the prior"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "rig_instance": self.instance.to_dict(),
            "prior": self.prior.to_dict(),
            "values": self.values,
            "standard_errors": self.standard_errors,
            "identifiable": self.identifiable,
            "fitted_not_claimed": self.unclaimed,
            "held_at_prior": self.held,
            "not_identifiable": self.not_identifiable,
            "latency": self.latency,
            "cost_before": self.cost_before,
            "cost_after": self.cost_after,
            "iterations": self.iterations,
            "rollouts": self.rollouts,
            "wall_time_s": self.wall_time_s,
            "trace": self.trace,
        }


def _check_geometry(logs: Sequence[RunLog], params: SystemParams) -> None:
    arm = params.arm
    for log in logs:
        meta = log.meta
        if int(meta["n_segments"]) != arm.n_segments or abs(float(meta["segment_length"]) - arm.segment_length) > 1e-9:
            raise LogError(
                f"{log.path}: a log of an arm with {meta['n_segments']} segments of "
                f"{meta['segment_length']} m; the model has {arm.n_segments} of {arm.segment_length} m"
            )
        if abs(float(meta["control_period"]) - float(logs[0].meta["control_period"])) > 1e-12:
            raise LogError(f"{log.path}: control period {meta['control_period']} s differs from the other logs'")


def _standard_errors(jacobian: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton standard errors of z, with the residuals in units of the measurement noise
    (so the noise variance is 1: what the data could tell at best, not the misfit of a prior)."""
    variance = 1.0
    norms = np.linalg.norm(jacobian, axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    scaled = jacobian / safe
    u, s, vt = np.linalg.svd(scaled, full_matrices=False)
    inverse = (vt.T / np.maximum(s, 1e-12) ** 2) @ vt
    se = np.sqrt(variance * np.diag(inverse)) / safe
    return np.where(norms > 0, se, np.inf), norms


def _confounded(jacobian: np.ndarray, active: list[int], chosen: Sequence[Parameter], limit: float) -> dict[str, str]:
    """The fitted parameters that the held ones would bias by more than ``limit`` of their value.

    The linearized bias of the fitted ``z`` for held ``z_h`` is ``pinv(J_a) J_h z_h``; with every
    held parameter uniform within its prior scale (standard deviation ``1/sqrt(3)``) its standard
    deviation is the row norm over ``sqrt(3)``. Not cascaded: a parameter named here is still fitted
    (it explains the data) but not claimed.
    """
    held = [i for i in range(len(chosen)) if i not in active]
    if not active or not held:
        return {}
    bias = np.linalg.lstsq(jacobian[:, active], jacobian[:, held], rcond=None)[0]
    spread = np.sqrt((bias**2).sum(axis=1)) / math.sqrt(3.0)
    out = {}
    for row, i in enumerate(active):
        p = chosen[i]
        relative = spread[row] * p.scale / (abs(p.prior) if p.prior else p.scale)
        if relative > limit:
            culprits = ", ".join(chosen[held[k]].name for k in np.argsort(-np.abs(bias[row]))[:3])
            out[p.name] = (
                f"fitted, but not separable from parameters held at the prior ({culprits}): their prior "
                f"uncertainty biases it by about {100 * relative:.0f} % of its value"
            )
    return out


def fit(
    logs: Sequence[RunLog],
    prior: RigInstance | None = None,
    params: SystemParams | None = None,
    settings: FitSettings | None = None,
    names: Sequence[str] | None = None,
    log: Callable[[str], None] = print,
) -> FitResult:
    """Fit the parameters (all, or ``names``) to ``logs``; see the module docstring."""
    from mujoco import minimize

    start = time.perf_counter()
    s = settings or FitSettings()
    system = params or SystemParams()
    _check_geometry(logs, system)
    prior = prior or RealismRanges().nominal
    every = parameters(prior)
    chosen = every if names is None else [p for p in every if p.name in set(names)]
    if names is not None and len(chosen) != len(set(names)):
        unknown = sorted(set(names) - {p.name for p in every})
        raise ValueError(f"unknown parameter(s) {unknown}; known: {[p.name for p in every]}")
    replay = Replay(logs, system, len(chosen) + 1, s.marker_sigma, s.piston_sigma, s.num_threads)

    # the latency first: an integer, tried at the prior
    costs = {}
    for latency in s.latencies:
        r = replay.residuals([replace(prior, latency=latency)])[:, 0]
        costs[latency] = float(r @ r)
    latency = min(costs, key=costs.__getitem__)
    base = replace(prior, latency=latency)
    log(f"latency: {latency} frame(s) (cost {', '.join(f'{k}: {v:.4g}' for k, v in costs.items())})")

    prior_values = np.array([p.prior for p in chosen])
    scales = np.array([p.scale for p in chosen])
    lows = np.array([(p.low - p.prior) / p.scale if math.isfinite(p.low) else -10.0 for p in chosen])

    def residual(z: np.ndarray) -> np.ndarray:
        z2 = z.reshape(len(chosen), -1)
        instances = [instance_from(prior_values + scales * col, chosen, base) for col in z2.T]
        return replay.residuals(instances)

    def data_jacobian(z: np.ndarray, r: np.ndarray, columns: Sequence[int]) -> np.ndarray:
        points = z[:, None] + s.fd_step * np.eye(len(chosen))[:, list(columns)]
        return (residual(points) - r[:, None]) / s.fd_step

    def classify(jacobian: np.ndarray, names: Sequence[Parameter]) -> tuple[np.ndarray, dict[str, str]]:
        se, norms = _standard_errors(jacobian)
        reasons = {}
        for p, error, norm in zip(names, se, norms, strict=True):
            if norm == 0:
                reasons[p.name] = "no effect on these logs (its Jacobian column is zero)"
            elif error > s.identifiable_below:
                reasons[p.name] = (
                    f"standard error {error:.2g} of its prior scale: other parameters change the markers and "
                    "pistons the same way, or its effect is below the noise; held at the prior"
                )
        return se, reasons

    # 1. which parameters these logs can tell, at the prior
    z = np.zeros(len(chosen))
    r0 = residual(z)[:, 0]
    cost_before = float(r0 @ r0)
    j0 = data_jacobian(z, r0, range(len(chosen)))
    _, reasons = classify(j0, chosen)
    active = [i for i, p in enumerate(chosen) if p.name not in reasons]
    confounded = _confounded(j0, active, chosen, s.confounding_below)
    log(f"fitted: {len(active)} of {len(chosen)}, {len(active) - len(confounded)} of them separable")
    trace: list[float] = [cost_before]
    iterations = 0
    if active:
        sub = np.array(active)

        # 2. Levenberg-Marquardt on those; mujoco.minimize passes points as columns (n, k)
        def sub_residual(x: np.ndarray) -> np.ndarray:
            x2 = x.reshape(len(sub), -1)
            full = np.zeros((len(chosen), x2.shape[1]))
            full[sub] = x2
            out = residual(full)
            return out[:, 0] if x.ndim == 1 else out

        def sub_jacobian(x: np.ndarray, r: np.ndarray) -> np.ndarray:
            columns = x.reshape(-1)[:, None] + s.fd_step * np.eye(len(sub))
            return (sub_residual(columns) - r.reshape(-1, 1)) / s.fd_step

        def record(trace_log: list) -> None:
            trace.append(float(2 * trace_log[-1].objective) if hasattr(trace_log[-1], "objective") else math.nan)

        x, iterations_log = minimize.least_squares(
            np.zeros(len(sub)),
            sub_residual,
            bounds=[lows[sub], np.full(len(sub), 5.0)],
            jacobian=sub_jacobian,
            max_iter=s.max_iterations,
            verbose=s.verbose,
            iter_callback=record,
            mu_factor=s.mu_factor,
            x_scale="jac",
        )
        iterations = len(iterations_log)
        z[sub] = np.asarray(x).reshape(-1)
    # 3. the standard errors at the optimum
    r1 = residual(z)[:, 0]
    se, _ = classify(data_jacobian(z, r1, active), [chosen[i] for i in active]) if active else (np.array([]), {})
    values = prior_values + scales * z
    instance = instance_from(values, chosen, base)
    wall = time.perf_counter() - start
    identifiable = [chosen[i].name for i in active if chosen[i].name not in confounded]
    reasons.update(confounded)
    standard_errors = {chosen[i].name: float(e * chosen[i].scale) for i, e in zip(active, se, strict=True)}
    log(
        f"cost {cost_before:.4g} -> {float(r1 @ r1):.4g} in {iterations} iterations, {replay.rollouts} replays, "
        f"{wall:.0f} s"
    )
    return FitResult(
        instance,
        prior,
        chosen,
        {p.name: float(v) for p, v in zip(chosen, values, strict=True)},
        standard_errors,
        identifiable,
        reasons,
        latency,
        cost_before,
        float(r1 @ r1),
        iterations,
        replay.rollouts,
        wall,
        trace,
    )


def hidden_instance(seed: int, spread: float = 0.2, ranges: RealismRanges | None = None) -> RigInstance:
    """A test arm: every factor and magnitude of the prior perturbed by up to ``spread`` (uniform),
    the offsets and the frame drawn within their documented ranges; the nominal latency."""
    r = ranges or RealismRanges()
    prior = r.nominal
    rng = np.random.default_rng(seed)

    def f(value: float) -> float:
        return float(value * rng.uniform(1 - spread, 1 + spread))

    n = len(prior.stiffness)
    values: dict[str, Any] = {
        "stiffness": tuple(f(v) for v in prior.stiffness),
        "agonist_gain": tuple(f(v) for v in prior.agonist_gain),
        "antagonist_gain": tuple(f(v) for v in prior.antagonist_gain),
        "marker_offsets": tuple((float(rng.uniform(-r.marker_offset, r.marker_offset)), 0.0) for _ in range(n + 1)),
        "mocap_angle": float(rng.uniform(-r.mocap_angle, r.mocap_angle)),
        "mocap_offset": (
            float(rng.uniform(-r.mocap_offset, r.mocap_offset)),
            float(rng.uniform(-r.mocap_offset, r.mocap_offset)),
        ),
    }
    for name in (*fields_of(prior, "factor"), *_MAGNITUDES):
        values[name] = f(float(getattr(prior, name)))
    values["stiction_ratio"] = 1.0 + f(prior.stiction_ratio - 1.0)
    return dataclasses.replace(prior, **values)
