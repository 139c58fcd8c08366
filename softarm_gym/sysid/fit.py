"""Fit the simulator to logs: replay the logged commands, compare markers and piston feedback.

The unknowns are the fields of a :class:`~softarm_gym.realism.RigInstance` (the
non-idealities and the physical spread of one arm) around a prior (default: the rig preset's
nominal instance). They are fitted in the parametrization the data can see: each channel's
**static gain** (moment per pascal over the segment's bending stiffness and the channel
compliance, the combination a small steady bend shows) apart from the segment's stiffness itself.
Every parameter is a dimensionless ``z = (value - prior) / scale`` with the scale of its prior
uncertainty (20 % of a factor, the documented range of an offset).

The optimizer is ``mujoco.sysid.optimize`` (its ``"mujoco"`` backend, Levenberg-Marquardt of
:func:`mujoco.minimize.least_squares`) on the residuals ``(simulated - logged) / sigma`` of every
marker coordinate and piston feedback of every logged frame. The residual is the project's own
replay (the arm's pneumatics, friction and mocap model live in the simulation backend, not in an
``MjModel`` that ``mujoco.sysid``'s model modifiers could edit). Its Jacobian is taken by finite
differences, the columns rolled out together (one ``mujoco.rollout`` call a control period for all of
them: :class:`~softarm_gym.backend.BatchedBackend`): at every iteration far from the noise floor, once
a phase near it, where Broyden's formula updates it between.

The fit starts at the prior with the static gains the log's holds show (:mod:`softarm_gym.sysid.start`:
one replay). The mocap latency is an integer: chosen at the start, then re-judged at the end of each
Levenberg-Marquardt phase (one replay a candidate); a fit that moved it, or stopped well above
the noise floor, goes on with a fresh regularizer. The latency is claimed unless another
candidate's cost at the optimum is within ``latency_margin`` of the best.

A parameter is fitted when the log can tell it at all (noise-only standard error at the prior below
``fit_below`` of its scale). It may be claimed when the program tells it within ``design_within`` at
the prior (noise alone: a property of the program, the same for every arm), and it is claimed when,
judged at the optimum, its robust 95 % interval (:func:`robust_standard_errors`: a block sandwich,
because stick-slip leaves correlated residuals of no known variance) is within ``claim_within`` of
its value and the parameters held at the prior cannot bias it past ``confounding_below``.
``mujoco.sysid.calculate_intervals``' white-noise intervals are reported beside them.
"""

from __future__ import annotations

import dataclasses
import io
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from softarm_gym.envs.runlog import LogError, RunLog
from softarm_gym.params import SensorParams, SystemParams
from softarm_gym.physics.sim import SimBackend
from softarm_gym.realism import LIMITS, RealismRanges, RigInstance, fields_of

_MAGNITUDES = tuple(n for n in fields_of(RigInstance, "magnitude") if n not in ("stiction_ratio", "latency"))
"""The non-ideality magnitudes fitted as they are (the stiction ratio is fitted above 1; the latency, in
whole frames, is chosen by replay rather than fitted)."""

__all__ = [
    "Parameter",
    "parameters",
    "instance_from",
    "values_of",
    "Replay",
    "FitSettings",
    "FitResult",
    "fit",
    "never_claimed",
]


BOUND = 3.0
"""The fit's box, in prior spreads either side of the prior (60 % of a factor): an arm further off is
not of this family, and a parameter the log barely shows (the last segment's stiffness) cannot
wander to a nonphysical value."""

GAIN_BOUND = 5.0
"""The static gains' box: a static gain is a ratio of three factors (moment per pascal over stiffness and
channel compliance), each up to 20 % off, so it may be 1.2 / 0.8**2 = 1.9 times the prior (z = 4.4)."""


@dataclass(frozen=True)
class Parameter:
    """One fitted quantity: its name, the prior value and the scale of ``z``."""

    name: str
    prior: float
    scale: float
    low: float
    """Physical lower bound."""
    span: float = BOUND
    """The fit's box: within this many ``scale`` either side of the prior (and above ``low``)."""


def parameters(prior: RigInstance, ranges: RealismRanges | None = None) -> list[Parameter]:
    """The fitted parameter set around ``prior`` (its order is the ``z`` vector's)."""
    r = ranges or RealismRanges()
    n = len(prior.stiffness)
    c = prior.channel_compliance
    out = []
    for i in range(n):
        for side in ("agonist", "antagonist"):
            gain = getattr(prior, f"{side}_gain")[i] / (prior.stiffness[i] * c)
            out.append(Parameter(f"static_gain_{side}_{i}", gain, 0.2 * gain, 0.05 * gain, GAIN_BOUND))
    s0 = prior.stiffness[0]
    out.append(Parameter("stiffness_0", s0, 0.2 * s0, 0.05))
    for i in range(1, n):
        ratio = prior.stiffness[i] / s0
        out.append(Parameter(f"stiffness_ratio_{i}", ratio, 0.2 * ratio, 0.05 * ratio))
    lag = prior.tube_resistance * c
    out.append(Parameter("pressure_lag", lag, 0.2 * lag, 0.05 * lag))
    for name in fields_of(prior, "factor"):
        if name == "tube_resistance":  # fitted as the pressure lag above
            continue
        value = float(getattr(prior, name)) / (s0 if name in _FORCES else 1.0)
        out.append(Parameter(_name(name), value, 0.2 * value, 0.05 * value))
    for name in _MAGNITUDES:
        value = float(getattr(prior, name)) / (s0 if name in _FORCES else 1.0)
        out.append(Parameter(_name(name), value, 0.2 * value if value > 0 else 1e-3, 0.0))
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


_FORCES = ("mass", "drag", "transfer_friction")
"""Fitted over the first segment's stiffness: scaling every stiffness, moment per pascal, mass,
drag and friction by one factor leaves the motion as it was (the logs hold positions, no force), so
only their ratios show; the scale itself shows only through the pressure saturation, weakly."""


def _name(field_name: str) -> str:
    """The fitted parameter's name for a rig instance field."""
    return f"{field_name}_over_stiffness" if field_name in _FORCES else field_name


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
        elif name == "stiffness_0":
            out.append(instance.stiffness[0])
        elif name.startswith("stiffness_ratio_"):
            out.append(instance.stiffness[_index(name)] / instance.stiffness[0])
        elif name.endswith("_over_stiffness"):
            out.append(float(getattr(instance, name.removesuffix("_over_stiffness"))) / instance.stiffness[0])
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
    s0 = get("stiffness_0")
    stiffness = (s0, *(s0 * get(f"stiffness_ratio_{i}") for i in range(1, n)))
    c = get("channel_compliance")
    ago = tuple(get(f"static_gain_agonist_{i}") * stiffness[i] * c for i in range(n))
    ant = tuple(get(f"static_gain_antagonist_{i}") * stiffness[i] * c for i in range(n))
    offsets = tuple((get(f"marker_offset_{m}"), across) for m, (_, across) in enumerate(base.marker_offsets))
    fitted = {p.name for p in parameters(base)}
    scalars = {
        name: get(_name(name)) * (s0 if name in _FORCES else 1.0)
        for name in fields_of(base, "factor", "magnitude", "angle")
        if _name(name) in fitted
    }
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


_Rollout = tuple[tuple[np.ndarray, np.ndarray], np.ndarray]
"""One episode of one arm: the true ``(markers, curvatures)`` and the piston feedback."""


def _unregistered(instance: RigInstance) -> RigInstance:
    """``instance`` without what only the mocap sees: the registration and the latency."""
    n = len(instance.marker_offsets)
    return replace(instance, marker_offsets=((0.0, 0.0),) * n, mocap_angle=0.0, mocap_offset=(0.0, 0.0), latency=0)


def _delayed(markers: np.ndarray, frames: int) -> np.ndarray:
    """``markers`` as seen ``frames`` control periods late (the first ones repeat the first)."""
    if frames == 0:
        return markers
    out = np.empty_like(markers)
    out[frames:], out[:frames] = markers[:-frames], markers[0]
    return out


class Replay:
    """The logged commands replayed on up to ``size`` simulated arms at once (noise-free mocap),
    for any candidate instances; returns residuals against the log."""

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
        self.period = float(logs[0].meta["control_period"])
        self.size, self.num_threads = size, num_threads
        self._arms: dict[int, tuple[list[SimBackend], Any]] = {}
        self._kept: dict[RigInstance, list[_Rollout]] = {}
        self._keep = 2 * size + 8  # a Jacobian's arms, the point it was taken at, the latency's probes
        self.marker_sigma, self.piston_sigma = marker_sigma, piston_sigma
        self.rollouts = 0

    def _batch(self, k: int) -> tuple[list[SimBackend], Any]:
        """``k`` arms in a batch of exactly ``k``: a batch rolls out all of its arms every period,
        so one candidate on a Jacobian's batch would cost the whole Jacobian."""
        if k not in self._arms:
            backends = [SimBackend(self.params, self.period, rig_model=True) for _ in range(k)]
            self._arms[k] = (backends, SimBackend.batch(backends, self.num_threads))
        return self._arms[k]

    def simulate(self, instances: Sequence[RigInstance]) -> list[list[tuple[np.ndarray, np.ndarray]]]:
        """Per instance, per episode: simulated ``(markers (T+1, n+1, 2), pistons (T+1, 2n))``.

        The registration (marker offsets, the mocap frame) and the latency only change where and when
        the mocap sees the true markers, not how the arm moves: the arms are rolled out without them,
        the rollouts kept (the last few), and the markers placed and delayed here. So the same arm
        with another registration or latency costs no simulation (a Jacobian's registration columns,
        the latency's candidates).
        """
        if len(instances) > self.size:
            raise ValueError(f"{len(instances)} candidates for {self.size} arms")
        keys = [_unregistered(instance) for instance in instances]
        missing = list(dict.fromkeys(key for key in keys if key not in self._kept))
        if missing:
            for key, rollout in zip(missing, self._rollout(missing), strict=True):
                self._kept[key] = rollout
            while len(self._kept) > self._keep:
                del self._kept[next(iter(self._kept))]
        return [
            [(_delayed(self._seen(truth, instance), instance.latency), pistons) for truth, pistons in self._kept[key]]
            for instance, key in zip(instances, keys, strict=True)
        ]

    def _seen(self, truth: tuple[np.ndarray, np.ndarray], instance: RigInstance) -> np.ndarray:
        """Where a noise-free mocap with ``instance``'s registration sees the true markers: each one off its
        segment end by its offset (tangent, normal) in the arm's local frame, the frame rotated and shifted."""
        markers, curvatures = truth
        bends = np.cumsum(curvatures * self.params.arm.segment_length, axis=1)
        theta = self.params.arm.base_angle + np.concatenate([np.zeros((len(bends), 1)), bends], axis=1)
        offsets = np.asarray(instance.marker_offsets, dtype=float)
        c, s = np.cos(theta), np.sin(theta)
        x = markers[..., 0] + c * offsets[:, 0] - s * offsets[:, 1]
        y = markers[..., 1] + s * offsets[:, 0] + c * offsets[:, 1]
        ca, sa = math.cos(instance.mocap_angle), math.sin(instance.mocap_angle)
        return np.stack([ca * x - sa * y + instance.mocap_offset[0], sa * x + ca * y + instance.mocap_offset[1]], -1)

    def _rollout(
        self, instances: Sequence[RigInstance]
    ) -> list[list[tuple[tuple[np.ndarray, np.ndarray], np.ndarray]]]:
        """Per instance, per episode: the true ``(markers, curvatures)`` and the piston feedback."""
        k = len(instances)
        backends, batch = self._batch(k)
        out: list[list[_Rollout]] = [[] for _ in range(k)]
        for episode in self.episodes:
            T = len(episode.piston_targets)
            frames = (T + 1, *episode.markers.shape[1:])
            markers = [np.empty(frames) for _ in range(k)]
            curvatures = [np.empty((T + 1, frames[1] - 1)) for _ in range(k)]
            pistons = [np.empty((T + 1, episode.piston_positions.shape[1])) for _ in range(k)]
            for j, (backend, instance) in enumerate(zip(backends, instances, strict=True)):
                backend.apply_instance(instance)
                m = backend.reset(np.random.default_rng(0))
                curvatures[j][0], markers[j][0] = backend.ground_truth()
                pistons[j][0] = m.piston_positions
            for t in range(T):
                for j in range(k):
                    if episode.voltages is not None:
                        backends[j].set_voltages(episode.voltages[t])
                    else:
                        backends[j].set_piston_targets(episode.piston_targets[t])
                    batch.begin(j)
                batch.run()
                for j in range(k):
                    pistons[j][t + 1] = batch.end(j).piston_positions
                    curvatures[j][t + 1], markers[j][t + 1] = backends[j].ground_truth()
            for j in range(k):
                out[j].append(((markers[j], curvatures[j]), pistons[j]))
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

    def layout(self) -> tuple[np.ndarray, np.ndarray]:
        """Per residual of :meth:`residuals`: the time of its frame (s, episodes one after another)
        and whether it was observed (a lost marker's residual is 0 and counts for nothing)."""
        times, seen, offset = [], [], 0.0
        for episode in self.episodes:
            frames = len(episode.piston_targets) + 1
            t = offset + self.period * np.arange(frames)
            markers = episode.markers[:, 1:]
            times += [np.repeat(t, markers[0].size), np.repeat(t, episode.piston_positions.shape[1])]
            seen += [np.isfinite(markers).ravel(), np.ones(episode.piston_positions.size, dtype=bool)]
            offset = float(t[-1]) + self.period
        return np.concatenate(times), np.concatenate(seen)

    def tip_rms(self, instance: RigInstance) -> float:
        """RMS distance of the simulated tip marker from the logged one, m (lost frames skipped)."""
        errors = []
        for episode, (markers, _) in zip(self.episodes, self.simulate([instance])[0], strict=True):
            d = np.linalg.norm(markers[:, -1] - episode.markers[:, -1], axis=1)
            errors.append(d[np.isfinite(d)])
        return float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))


@dataclass(frozen=True)
class FitSettings:
    max_iterations: int = 20
    """Levenberg-Marquardt iterations at most, over all its phases (each costs one Jacobian); a fit
    that stalls near the noise floor ends sooner (an arm near the prior: 8-10)."""
    phase: int = 3
    """Iterations between two judgements of the latency (at the prior it is often wrong: the
    prior's misfit outweighs a frame of delay)."""
    broyden: bool = True
    """Near the noise floor (below ``converged_above`` times it), update the Jacobian by Broyden's
    rank-one formula from each step's change of the residual (no rollout) instead of taking it again
    by finite differences (one rollout a column): a phase there costs one finite-difference
    Jacobian, at its start. Further off, where the Jacobian changes from step to step, finite
    differences at every iteration (with Broyden's update there, an edge arm's first phase ended far
    enough off for a wrong latency to win). The stop, the latency's judgement and the intervals use
    finite differences."""
    fd_step: float = 0.02
    """Finite-difference step in z (2 % of each parameter's scale): larger than round-off, smaller
    than the curvature of the residual; stick-slip makes smaller steps noisy."""
    fit_below: float = 3.0
    """Noise-only standard error at the prior, in units of the parameter's scale, above which a
    parameter is held at the prior (the log tells it no better than three times its prior spread)."""
    design_within: float = 0.03
    """A fitted parameter may be claimed only when the program tells it within this fraction of its
    value at the prior (noise-only 95 % interval, ``marker_sigma`` and ``piston_sigma``): a property
    of the program and the prior, not of the arm or the noise drawn, so the claimed set is the
    same from one arm and program seed to the next."""
    claim_within: float = 0.05
    """It is claimed when, moreover, its robust 95 % interval at the optimum is within this fraction of
    its value (wider than the design's: stick-slip correlates the residuals), and the held parameters
    bias it by less than ``confounding_below``. Registration offsets (marker offsets, the mocap
    frame: prior 0) are fitted with their intervals but never claimed: a relative figure of a value
    near zero says nothing."""
    confounding_below: float = 0.02
    """Bias, as a fraction of its value, that the held parameters' prior uncertainty may cause in a
    fitted one (linearized at the optimum, one standard deviation)."""
    block_seconds: float = 0.5
    """Length of the blocks of residuals the robust covariance treats as independent: stick-slip
    makes neighbouring frames' residuals move together."""
    latencies: tuple[int, ...] = (0, 1, 2)
    latency_margin: float = 0.01
    """The latency is ambiguous (flagged, not claimed) when the runner-up's cost at the optimum is
    within this fraction of the best one's."""
    reduction_below: float = 1e-4
    stall_iterations: int = 2
    decrement_below: float = 1.0
    """A phase ends early when this many iterations in a row each reduce the cost by less than
    ``reduction_below`` of itself (at the noise floor that is a fraction of one residual's worth) and
    a full Gauss-Newton step would reduce it by less than ``decrement_below`` (in units of the noise
    variance: the fit is within about a standard error of the optimum in every direction). The fit
    ends after a phase near the noise floor that gained less than ``decrement_below``, or where that
    step, on a finite-difference Jacobian, would (on a cost that stick-slip makes rough, finite
    differences overstate the step's gain: 4-10 near the optimum of hidden-31's program-8 log)."""
    converged_above: float = 1.5
    """Cost over the noise floor (the observed residual count) above which a stopped fit restarts,
    and at the end of which nothing is claimed (the fit is in a local minimum)."""
    start_from_holds: bool = True
    """Start the static gains at the ratios the log's holds show against the prior's replay (one replay;
    :mod:`softarm_gym.sysid.start`), not at the prior."""
    settle: float = 1.0
    """s a command must have been still for a frame to count as a hold."""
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
    """Robust (block sandwich) standard errors of the fitted parameters, physical units, with the spread
    the held parameters' prior uncertainty leaves in them added in quadrature."""
    identifiable: list[str]
    not_identifiable: dict[str, str]
    latency: int
    cost_before: float
    cost_after: float
    iterations: int
    rollouts: int
    wall_time_s: float
    trace: list[float] = field(default_factory=list)
    termination: str = ""
    """mujoco.minimize's reason for stopping, for each phase of the fit."""
    noise_floor: float = 0.0
    """The cost a perfect model would have: the number of observed residuals (unit variance)."""
    latency_costs: dict[int, float] = field(default_factory=dict)
    """The cost at the optimum for each candidate latency."""
    latency_ambiguous: bool = False
    white_noise_errors: dict[str, float] = field(default_factory=dict)
    """``mujoco.sysid.calculate_intervals``' standard errors (white noise, variance from the residuals)."""
    cpu_time_s: float = 0.0
    design_errors: dict[str, float] = field(default_factory=dict)
    """Noise-only standard errors at the prior (physical): what the program can tell of each parameter."""
    at_limits: list[str] = field(default_factory=list)
    """The values that were past a physical limit at the optimum (``stiffness[5]``, ...) and that the twin holds
    within them (:func:`_twin`; ``values`` keeps the optimum's parameter values)."""
    twin_cost: float | None = None
    """The cost of the twin when it is not the optimum (``at_limits``; else it is ``cost_after``)."""

    @property
    def unclaimed(self) -> list[str]:
        """Fitted (the twin carries their fitted values) but not claimed."""
        return [name for name in self.standard_errors if name not in self.identifiable]

    @property
    def held(self) -> list[str]:
        """Not fitted: the twin carries their prior values."""
        return [name for name in self.not_identifiable if name not in self.standard_errors and name != "latency"]

    @property
    def claimed(self) -> list[str]:
        """Every claim: the identified parameters and, when not ambiguous, the latency."""
        return [*self.identifiable, *([] if self.latency_ambiguous else ["latency"])]

    def summary(self) -> str:
        """The counts, in the words of the report's sections."""
        latency = "ambiguous" if self.latency_ambiguous else "identified"
        limits = f"; brought within the physical limits: {', '.join(self.at_limits)}" if self.at_limits else ""
        return (
            f"{len(self.identifiable)} parameters identified and the latency {latency} ({self.latency} frame(s)), "
            f"{len(self.unclaimed)} fitted but not claimed, {len(self.held)} held at the prior{limits}"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "rig_instance": self.instance.to_dict(),
            "prior": self.prior.to_dict(),
            "values": self.values,
            "standard_errors": self.standard_errors,
            "white_noise_standard_errors": self.white_noise_errors,
            "design_standard_errors": self.design_errors,
            "identifiable": self.identifiable,
            "fitted_not_claimed": self.unclaimed,
            "held_at_prior": self.held,
            "at_physical_limits": self.at_limits,
            "twin_cost": self.twin_cost,
            "not_identifiable": self.not_identifiable,
            "latency": self.latency,
            "latency_costs": {str(k): v for k, v in self.latency_costs.items()},
            "latency_ambiguous": self.latency_ambiguous,
            "cost_before": self.cost_before,
            "cost_after": self.cost_after,
            "noise_floor": self.noise_floor,
            "termination": self.termination,
            "iterations": self.iterations,
            "rollouts": self.rollouts,
            "wall_time_s": self.wall_time_s,
            "cpu_time_s": self.cpu_time_s,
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


def _inverse(jacobian: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(J^T J)^-1`` by a column-scaled SVD (pseudo-inverse below 1e-12), and the column norms."""
    norms = np.linalg.norm(jacobian, axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    _, s, vt = np.linalg.svd(jacobian / safe, full_matrices=False)
    inverse = (vt.T / np.maximum(s, 1e-12) ** 2) @ vt
    return inverse / np.outer(safe, safe), norms


def _standard_errors(jacobian: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton standard errors of z, with the residuals in units of the measurement noise
    (so the noise variance is 1: what the data could tell at best, not the misfit of a model)."""
    inverse, norms = _inverse(jacobian)
    return np.where(norms > 0, np.sqrt(np.diag(inverse)), np.inf), norms


def robust_standard_errors(jacobian: np.ndarray, residual: np.ndarray, blocks: np.ndarray) -> np.ndarray:
    """Block sandwich standard errors of z: ``H^-1 (sum_b g_b g_b^T) H^-1 B / (B - p)`` with
    ``H = J^T J`` and ``g_b = J_b^T r_b`` the gradient of block ``b``.

    Residuals within a block may be correlated and of any variance (the misfit stick-slip leaves,
    a marker's outlier); blocks are taken as independent. With white unit-variance residuals it
    tends to the Gauss-Newton figure.
    """
    inverse, norms = _inverse(jacobian)
    labels, index = np.unique(blocks, return_inverse=True)
    gradients = np.zeros((len(labels), jacobian.shape[1]))
    np.add.at(gradients, index, jacobian * residual[:, None])
    dof = len(labels) / max(len(labels) - jacobian.shape[1], 1)
    covariance = inverse @ (gradients.T @ gradients) @ inverse * dof
    return np.where(norms > 0, np.sqrt(np.maximum(np.diag(covariance), 0.0)), np.inf)


def held_spread(jacobian: np.ndarray, active: Sequence[int], held: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """What the held parameters' prior uncertainty does to the fitted ones (a consider covariance).

    The linearized bias of the fitted ``z`` for held ``z_h`` is ``pinv(J_a) J_h z_h``; with every
    held parameter uniform within its prior scale (standard deviation ``1/sqrt(3)``) its standard
    deviation is the row norm over ``sqrt(3)``. Returns that (z units, one per fitted parameter)
    and the bias matrix.
    """
    if not len(active) or not len(held):
        return np.zeros(len(active)), np.zeros((len(active), len(held)))
    bias = np.linalg.lstsq(jacobian[:, list(active)], jacobian[:, list(held)], rcond=None)[0]
    return np.sqrt((bias**2).sum(axis=1)) / math.sqrt(3.0), bias


def _confounded(
    spread: np.ndarray, bias: np.ndarray, active: list[int], held: list[int], chosen: Sequence[Parameter], limit: float
) -> dict[str, str]:
    """The fitted parameters that the held ones would bias by more than ``limit`` of their value.
    Not cascaded: a parameter named here is still fitted (it explains the data) but not claimed."""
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


class _Lines(io.TextIOBase):
    """mujoco.minimize's ``output``: each line to ``log`` (when verbose), the last one kept. Its closing
    "Terminated after k iterations" counts from 0 (two ``iter:`` lines end "after 1"); it is reworded with the
    iterations the phase ran, the count the fit reports."""

    def __init__(self, log: Callable[[str], None], echo: bool) -> None:
        self.log, self.echo = log, echo
        self.lines: list[str] = []
        self.iterations = 0

    def write(self, text: str) -> int:
        for line in text.splitlines():
            if not line.strip():
                continue
            if line.startswith("iter:"):
                self.iterations += 1
            elif line.startswith("Terminated after"):
                line = f"Levenberg-Marquardt phase of {self.iterations} iterations ended: {line.partition(': ')[2]}"
            self.lines.append(line)
            if self.echo:
                self.log(line)
        return len(text)


class _Problem:
    """The fit's residual in ``z`` (columns are candidates), on a shared replay."""

    def __init__(self, replay: Replay, chosen: Sequence[Parameter], base: RigInstance, step: float) -> None:
        self.replay, self.chosen, self.base, self.step = replay, list(chosen), base, step
        self.values = np.array([p.prior for p in chosen])
        self.scales = np.array([p.scale for p in chosen])
        self._taken: dict[int, tuple[bytes, list[int], np.ndarray]] = {}  # per latency: the last (z, columns, J)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The box in z: within each parameter's span of prior spreads, and above its physical bound."""
        lows = [max((p.low - p.prior) / p.scale, -p.span) if math.isfinite(p.low) else -p.span for p in self.chosen]
        return np.array(lows), np.array([p.span for p in self.chosen])

    def instance(self, z: np.ndarray) -> RigInstance:
        return instance_from(self.values + self.scales * z, self.chosen, self.base)

    def residual(self, z: np.ndarray) -> np.ndarray:
        z2 = z.reshape(len(self.chosen), -1)
        return self.replay.residuals([self.instance(col) for col in z2.T])

    def jacobian(self, z: np.ndarray, r: np.ndarray, columns: Sequence[int]) -> np.ndarray:
        columns, key = list(columns), z.tobytes()
        last = self._taken.get(self.base.latency)
        if last is not None and last[0] == key and set(columns) <= set(last[1]):
            # (part of) one taken here already: at the prior, or by the latency's judgement at a phase's end
            return last[2][:, [last[1].index(c) for c in columns]]
        points = z[:, None] + self.step * np.eye(len(self.chosen))[:, columns]
        out = (self.residual(points) - r[:, None]) / self.step
        self._taken[self.base.latency] = (key, columns, out)
        return out

    def cost(self, z: np.ndarray) -> float:
        r = self.residual(z)[:, 0]
        return float(r @ r)


def _judge_latency(
    problem: _Problem, z: np.ndarray, latencies: Sequence[int], active: Sequence[int] = ()
) -> tuple[int, dict[int, float], np.ndarray]:
    """The best latency near ``z``, each candidate's cost, and the point it was found at.

    Each candidate is scored at ``z`` and, with ``active`` parameters, after one damped Gauss-Newton
    step of them under that latency: parameters fitted at a wrong latency make up for part of it
    (a pressure lag, a mass), so the right one may only win once they move back. Its Jacobian comes
    from the rollouts of one Jacobian at ``z`` (the latency only delays the markers); the step is
    replayed (one replay) only where its linear prediction beats the best cost at ``z``.
    """
    base = problem.base
    lows, highs = problem.bounds()
    residuals = {}
    for latency in latencies:
        problem.base = replace(base, latency=latency)
        residuals[latency] = problem.residual(z)[:, 0]
    costs = {latency: float(r @ r) for latency, r in residuals.items()}
    points = dict.fromkeys(latencies, z)
    bar, a = min(costs.values()), list(active)
    for latency, r in residuals.items() if active else ():
        problem.base = replace(base, latency=latency)
        j = problem.jacobian(z, r, a)
        h = j.T @ j
        step = np.linalg.solve(h + 1e-3 * np.diag(np.diag(h)) + 1e-12 * np.eye(len(h)), -j.T @ r)
        trial = z.copy()
        trial[a] = np.clip(z[a] + step, lows[a], highs[a])
        predicted = r + j @ (trial[a] - z[a])
        if predicted @ predicted < bar and (cost := problem.cost(trial)) < costs[latency]:
            costs[latency], points[latency] = cost, trial
    problem.base = base
    best = min(costs, key=costs.__getitem__)
    return best, costs, points[best]


def _levenberg_marquardt(
    problem: _Problem,
    z: np.ndarray,
    active: list[int],
    iterations: int,
    s: FitSettings,
    log: Callable[[str], None],
    carried: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    quasi_below: float = math.inf,
) -> tuple[np.ndarray, int, str, list[float]]:
    """``mujoco.sysid.optimize`` on the ``active`` parameters from ``z``: the new z, the iterations,
    the termination message and the objective trace. ``carried``: a point near ``z``, its residual
    and its finite-difference Jacobian (active columns), to start from by Broyden's update, which is
    used at costs below ``quasi_below`` (above, finite differences at every iteration)."""
    from mujoco import sysid

    sub = np.array(active)
    lows, highs = problem.bounds()
    start = z.copy()

    def full(x: np.ndarray) -> np.ndarray:
        x2 = x.reshape(len(sub), -1)
        out = np.repeat(start[:, None], x2.shape[1], axis=1)
        out[sub] = x2
        return out

    def residual_fn(x: np.ndarray, _params: Any) -> tuple[list[np.ndarray], None, None]:
        out = problem.residual(full(x))
        return [out[:, 0] if np.ndim(x) == 1 else out], None, None

    taken: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # the last (x, r, J)
    if carried is not None:
        taken.append((carried[0][sub], carried[1], carried[2]))

    def jacobian(x: np.ndarray, r: np.ndarray) -> np.ndarray:
        # finite differences (one rollout a column) unless a Jacobian near x is at hand: Broyden's update
        x, r = x.reshape(-1), r.reshape(-1)
        if s.broyden and taken and r @ r < quasi_below:
            x0, r0, j0 = taken[0]
            j = _broyden(j0, x - x0, r - r0)
        else:
            j = problem.jacobian(full(x)[:, 0], r, active)
        taken[:] = [(x.copy(), r.copy(), j)]
        return j

    initial = sysid.ParameterDict()
    for i in active:
        initial.add(sysid.Parameter(problem.chosen[i].name, float(z[i]), float(lows[i]), float(highs[i])))
    output = _Lines(log, s.verbose > 0)

    def stalled(trace: list[Any]) -> None:
        # mujoco.minimize has no tolerance on the objective: a run of iterations that each reduce it by
        # less than reduction_below of itself ends the phase here (the accepted step is the log's), once
        # a full Gauss-Newton step would gain less than decrement_below too (LM crawling along a valley
        # of correlated parameters, far from the optimum in its standard errors, reduces little)
        last = trace[-s.stall_iterations :]
        if len(trace) > s.stall_iterations and all(
            t.step is not None and t.reduction < s.reduction_below * t.objective for t in last
        ):
            j, r, x = last[-1].jacobian, last[-1].residual, np.asarray(last[-1].candidate).ravel()
            free = (x > lows[sub] + 1e-9) & (x < highs[sub] - 1e-9)  # one held at a bound would push on it
            if j is None or r is None or _decrement(j[:, free], r) < s.decrement_below:
                raise _Stalled(trace)

    try:
        _, result = sysid.optimize(
            initial,
            residual_fn,
            optimizer="mujoco",
            verbose=True,  # the full trace: objectives and steps, and the end point's Jacobian (rollouts kept)
            jacobian=jacobian,
            max_iters=iterations,
            mu_factor=s.mu_factor,
            x_scale="jac",
            output=output,
            iter_callback=stalled,
        )
    except _Stalled as stop:
        last = stop.trace[-1]
        end = full(np.asarray(last.candidate + last.step))[:, 0]
        trace = [2.0 * float(t.objective) for t in stop.trace]
        reason = (
            f"stalled after {len(stop.trace)} iterations: {s.stall_iterations} in a row reduced the cost by "
            f"less than {s.reduction_below:.0e} of itself"
        )
        log(reason)
        return end, len(stop.trace), reason, [*trace, math.nan]
    end = full(np.asarray(result.x))[:, 0]
    trace = [2.0 * float(y) for y in result.extras.get("objective", [])]
    reason = next((line for line in reversed(output.lines) if line.startswith("Levenberg")), "no termination line")
    done = max(len(trace) - 1, 0)  # one objective an iteration, and the end point's
    return end, done, reason, trace


def _broyden(jacobian: np.ndarray, dx: np.ndarray, dr: np.ndarray) -> np.ndarray:
    """Broyden's rank-one update of ``jacobian`` for a step ``dx`` that changed the residual by ``dr``:
    the least change that makes it predict that step exactly."""
    size = float(dx @ dx)
    if size == 0.0:
        return jacobian
    return jacobian + np.outer(dr - jacobian @ dx, dx / size)


def _decrement(jacobian: np.ndarray, residual: np.ndarray) -> float:
    """What a full Gauss-Newton step would take off the cost ``r.r``: ``r^T P_J r``, ``P_J`` the
    projection on the Jacobian's columns."""
    step = np.linalg.lstsq(jacobian, residual.ravel(), rcond=None)[0]
    gain = jacobian @ step
    return float(gain @ gain)


class _Stalled(Exception):
    def __init__(self, trace: list[Any]) -> None:
        super().__init__("stalled")
        self.trace = list(trace)


def _phases(
    problem: _Problem, z: np.ndarray, active: list[int], s: FitSettings, floor: float, log: Callable[[str], None]
) -> tuple[np.ndarray, int, list[float], list[str], dict[int, float]]:
    """Levenberg-Marquardt phases of ``phase`` iterations from ``z``, within the budget; after each,
    the latency re-judged (a change restarts at it). The fit ends after a phase near the noise floor
    that took less than ``decrement_below`` off the cost, or from whose end a full Gauss-Newton step
    would (:func:`_remaining`); any other goes on with a fresh regularizer, from the finite-difference
    Jacobian the judgement took at the phase's end.
    Returns z, the iterations, the objective trace, each phase's termination and the latencies' costs."""
    used, trace = 0, []
    terminations: list[str] = []
    costs: dict[int, float] = {}
    carried = None
    while active and used < s.max_iterations:
        budget = min(s.phase, s.max_iterations - used)
        z, done, reason, phase_trace = _levenberg_marquardt(
            problem, z, active, budget, s, log, carried, s.converged_above * floor
        )
        used += max(done, 1)
        trace += phase_trace[1:]
        terminations.append(reason)
        best, costs, point = _judge_latency(problem, z, s.latencies, active)
        carried = None
        if best != problem.base.latency:
            log(f"latency re-judged at the fit: {best} frame(s), not {problem.base.latency}; fitting on")
            problem.base = replace(problem.base, latency=best)
            z = point
            continue
        r = problem.residual(z)[:, 0]
        j = problem.jacobian(z, r, active)  # the judgement's
        near = costs[best] < s.converged_above * floor
        gained, remaining = phase_trace[0] - costs[best], _remaining(problem, z, j, r, active) if near else math.inf
        if near and min(gained, remaining) < s.decrement_below:
            terminations.append(
                f"the fit ended near the noise floor: the last phase gained {gained:.3g} and a full Gauss-Newton step "
                f"would gain {remaining:.3g} (below {s.decrement_below:g} ends it)"
            )
            return point, used, trace, terminations, costs
        if done == 0 and np.array_equal(point, z):
            terminations.append("the fit ended: neither Levenberg-Marquardt nor the latency's probe moved")
            return z, used, trace, terminations, costs
        z, carried = point, (z, r, j)  # the probe's step, where it helped
    if active:
        terminations.append(f"the fit ended: its {s.max_iterations} iterations spent")
    return z, used, trace, terminations, costs


def _remaining(problem: _Problem, z: np.ndarray, j: np.ndarray, r: np.ndarray, active: Sequence[int]) -> float:
    """The Gauss-Newton decrement at ``z`` over the active parameters not at a bound (``j``: their
    columns of the Jacobian there; ``r``: the residual)."""
    lows, highs = problem.bounds()
    a = np.asarray(active)
    free = (z[a] > lows[a] + 1e-9) & (z[a] < highs[a] - 1e-9)
    return _decrement(j[:, free], r)


def never_claimed(p: Parameter) -> str | None:
    """Why ``p`` is fitted but never claimed, whatever the log (None: it may be)."""
    if p.prior == 0.0 and p.name.startswith(("marker_offset_", "mocap_")):
        return "a registration offset (a relative figure of a value near zero says nothing)"
    if p.name == "stiffness_0":
        return (
            "the force scale (scaling every stiffness, moment per pascal, mass, drag and friction together leaves "
            "the motion as it was but for the pressure saturation: only a model of the saturation tells it, and "
            "the program's design tells it within 2-3 %, across any line)"
        )
    return None


def _claims(
    chosen: Sequence[Parameter],
    active: list[int],
    errors: np.ndarray,
    values: np.ndarray,
    confounded: dict[str, str],
    design: dict[str, float],
    s: FitSettings,
    reasons: dict[str, str],
) -> list[str]:
    """The claimed parameters; every other fitted one gets its reason in ``reasons``."""
    identifiable = []
    for row, i in enumerate(active):
        p = chosen[i]
        half = 1.96 * errors[row] * p.scale
        designed = 1.96 * design[p.name] / abs(p.prior) if p.prior else math.inf
        if never := never_claimed(p):
            reasons[p.name] = f"{never}: fitted (+-{half:.2g}), never claimed"
        elif p.name in confounded:
            reasons[p.name] = confounded[p.name]
        elif designed > s.design_within:
            reasons[p.name] = (
                f"fitted, but the program tells it only within {designed:.1%} at the prior, noise alone "
                f"(a claim needs {s.design_within:.0%}); its interval at the optimum: +-{half:.2g}"
            )
        elif half > s.claim_within * abs(values[i]):
            reasons[p.name] = (
                f"fitted, but its 95 % interval at the optimum (+-{half:.2g}) is wider than {s.claim_within:.0%} "
                "of its value"
            )
        else:
            identifiable.append(p.name)
    return identifiable


def _start(problem: _Problem, s: FitSettings, log: Callable[[str], None]) -> np.ndarray:
    """The starting ``z``: the prior, with the static gains the log's holds show (:mod:`.start`)."""
    z = np.zeros(len(problem.chosen))
    if not s.start_from_holds:
        return z
    from softarm_gym.sysid.start import gain_ratios, gain_start

    replay = problem.replay
    markers = [m for m, _ in replay.simulate([problem.instance(z)])[0]]
    ratios = gain_ratios(replay.episodes, markers, replay.period, replay.params.arm.base_angle, s.settle)
    if not ratios:
        log("no holds in the logs: the fit starts at the prior")
        return z
    log(
        f"static gains from the holds: {len(ratios)} channel(s), {min(ratios.values()):.3g}-"
        f"{max(ratios.values()):.3g} times the prior"
    )
    return gain_start(problem.chosen, ratios, *problem.bounds())


def fit(
    logs: Sequence[RunLog],
    prior: RigInstance | None = None,
    params: SystemParams | None = None,
    settings: FitSettings | None = None,
    names: Sequence[str] | None = None,
    log: Callable[[str], None] = print,
) -> FitResult:
    """Fit the parameters (all, or ``names``) to ``logs``; see the module docstring."""
    from softarm_gym._extras import require

    require("mujoco.sysid", "sysid", "optimize")
    from mujoco import sysid

    start, cpu = time.perf_counter(), time.process_time()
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
    times, seen = replay.layout()
    floor = float(seen.sum())
    problem = _Problem(replay, chosen, prior, s.fd_step)

    # 1. what the program can tell at all: noise-only errors at the prior (the replay's Jacobian depends on
    #    the commands and the model, not on what was measured: the design, the same for every arm)
    zero = np.zeros(len(chosen))
    r0 = problem.residual(zero)[:, 0]
    se0, norms0 = _standard_errors(problem.jacobian(zero, r0, range(len(chosen))))
    reasons: dict[str, str] = {}
    for p, error, norm in zip(chosen, se0, norms0, strict=True):
        if norm == 0:
            reasons[p.name] = "no effect on these logs (its Jacobian column is zero); held at the prior"
        elif error > s.fit_below:
            reasons[p.name] = (
                f"standard error {error:.2g} of its prior scale even with noise alone: the log cannot tell it "
                "from the others; held at the prior"
            )
    active = [i for i, p in enumerate(chosen) if p.name not in reasons]
    design = {p.name: float(e * p.scale) for p, e, n in zip(chosen, se0, norms0, strict=True) if n > 0}

    # 2. the start: the static gains the holds show; the latency there
    z = _start(problem, s, log)
    # (no Gauss-Newton step here: far from the optimum a wrong latency's step can win, and lead into its basin)
    latency, costs, _ = _judge_latency(problem, z, s.latencies)
    problem.base = replace(prior, latency=latency)
    log(f"latency at the start: {latency} frame(s) (cost {', '.join(f'{k}: {v:.4g}' for k, v in costs.items())})")
    cost_before, cost_start = float(r0 @ r0), costs[latency]
    log(f"fitting {len(active)} of {len(chosen)} parameters (noise floor {floor:.4g})")

    # 3. Levenberg-Marquardt, the latency re-judged at each phase's end
    z, used, trace, terminations, costs = _phases(problem, z, active, s, floor, log)
    trace = [cost_before, cost_start, *trace]
    latency = problem.base.latency
    if not active:
        _, costs, _ = _judge_latency(problem, z, s.latencies)

    # 4. at the optimum: robust intervals, what the held ones bias, the claims
    r1 = problem.residual(z)[:, 0]
    held = [i for i in range(len(chosen)) if i not in active]
    j1 = np.zeros((len(r1), len(chosen)))
    if active:  # (the last phase's rollouts at z, kept: no simulation)
        j1[:, active] = problem.jacobian(z, r1, active)
    if seen_held := [i for i in held if norms0[i] > 0]:
        j1[:, seen_held] = problem.jacobian(z, r1, seen_held)
    blocks = np.floor(times / s.block_seconds).astype(int)
    spread, bias = held_spread(j1, active, held)
    # the robust error of the data and the spread the held parameters' prior leaves, together
    robust = np.hypot(robust_standard_errors(j1[:, active], r1, blocks), spread) if active else np.array([])
    white = np.sqrt(np.diag(sysid.calculate_intervals([r1], j1[:, active])[0])) if active else np.array([])
    values = problem.values + problem.scales * z
    confounded = _confounded(spread, bias, active, held, chosen, s.confounding_below)
    identifiable = _claims(chosen, active, robust, values, confounded, design, s, reasons)
    if float(r1 @ r1) > s.converged_above * floor:  # a local minimum: the intervals assume the model explains the log
        for name in identifiable:
            reasons[name] = (
                f"not claimed: the fit ended at {float(r1 @ r1) / floor:.1f} times the noise floor (a local minimum, "
                "or a model that does not explain the log), where no interval can be trusted"
            )
        identifiable = []
    ranked = sorted(costs.values())
    ambiguous = len(ranked) > 1 and ranked[1] - ranked[0] < s.latency_margin * ranked[0]
    if ambiguous:
        reasons["latency"] = (
            f"ambiguous: {latency} frame(s) is best, but another candidate's cost is within "
            f"{s.latency_margin:.0%} ({', '.join(f'{k}: {v:.4g}' for k, v in costs.items())})"
        )
    elif float(r1 @ r1) > s.converged_above * floor:
        ambiguous = True
        reasons["latency"] = f"not claimed: {latency} frame(s) is best where the fit ended, a local minimum"
    twin, at_limits, twin_cost = _twin(problem, z, values, identifiable, reasons, log)
    wall = time.perf_counter() - start
    log(
        f"cost {cost_before:.4g} -> {float(r1 @ r1):.4g} (noise floor {floor:.4g}) in {used} iterations, "
        f"{replay.rollouts} replays, {wall:.0f} s; {'; '.join(terminations) or 'nothing fitted'}"
    )
    return FitResult(
        instance=twin,
        prior=prior,
        params=chosen,
        values={p.name: float(v) for p, v in zip(chosen, values, strict=True)},
        standard_errors={chosen[i].name: float(e * chosen[i].scale) for i, e in zip(active, robust, strict=True)},
        identifiable=identifiable,
        not_identifiable=reasons,
        latency=latency,
        cost_before=cost_before,
        cost_after=float(r1 @ r1),
        iterations=used,
        rollouts=replay.rollouts,
        wall_time_s=wall,
        trace=trace,
        termination="; ".join(terminations),
        noise_floor=floor,
        latency_costs=costs,
        latency_ambiguous=ambiguous,
        white_noise_errors={chosen[i].name: float(e * chosen[i].scale) for i, e in zip(active, white, strict=True)},
        cpu_time_s=time.process_time() - cpu,
        design_errors=design,
        at_limits=at_limits,
        twin_cost=twin_cost,
    )


def _segments_scaled_within(instance: RigInstance) -> RigInstance:
    """Each segment whose stiffness or moment gains are past the factor limits, scaled by the one factor nearest 1
    that brings all three within them (where one does)."""
    low, high = LIMITS["factor"]
    segments = [list(v) for v in zip(instance.stiffness, instance.agonist_gain, instance.antagonist_gain, strict=True)]
    for values in segments:
        smallest, largest = max(low / v for v in values), min(high / v for v in values)
        if smallest <= largest:
            factor = min(max(1.0, smallest), largest)
            values[:] = [v * factor for v in values]
    stiffness, agonist, antagonist = (tuple(column) for column in zip(*segments, strict=True))
    return replace(instance, stiffness=stiffness, agonist_gain=agonist, antagonist_gain=antagonist)


def _twin(
    problem: _Problem,
    z: np.ndarray,
    values: np.ndarray,
    identifiable: list[str],
    reasons: dict[str, str],
    log: Callable[[str], None],
) -> tuple[RigInstance, list[str], float | None]:
    """The twin the fit writes: the optimum, within the physical limits (the fit's box is wider than the limits,
    and a short fit can end past one; the env accepts only arms within them). A segment past a limit is first
    scaled as a whole (its stiffness and both moment gains by one factor, which keeps the static gains the log
    shows best and moves the stiffness it shows least); what is still past a limit is held at it. The
    parameters this changes lose their claim; the cost of the twin is one replay."""
    optimum = problem.instance(z)
    at_limits = RealismRanges().clip(optimum)[1]
    if not at_limits:
        return optimum, [], None
    twin = RealismRanges().clip(_segments_scaled_within(optimum))[0]
    moved = ~np.isclose(values_of(twin, problem.chosen), values, rtol=1e-9, atol=0.0)
    for p in (p for p, m in zip(problem.chosen, moved, strict=True) if m):
        if p.name in identifiable:
            identifiable.remove(p.name)
        reasons[p.name] = (
            f"the optimum put {', '.join(at_limits)} past the physical limits (RealismRanges.check); bringing the twin "
            "within them moves this parameter: not claimed"
        )
    residual = problem.replay.residuals([twin])[:, 0]
    twin_cost = float(residual @ residual)
    log(
        f"past a physical limit at the optimum, brought within it in the twin: {', '.join(at_limits)} (cost there "
        f"{twin_cost:.4g})"
    )
    return twin, at_limits, twin_cost


def hidden_instance(
    seed: int, spread: float = 0.2, ranges: RealismRanges | None = None, edge: float | None = None
) -> RigInstance:
    """A test arm: every factor and magnitude of the prior perturbed by up to ``spread`` (uniform),
    the offsets and the frame drawn within their documented ranges; the nominal latency. With
    ``edge`` (a fraction, such as 0.85), every perturbation is between ``edge * spread`` and
    ``spread`` in size, of either sign: an arm at the edge of the prior's range."""
    r = ranges or RealismRanges()
    prior = r.nominal
    rng = np.random.default_rng(seed)

    def f(value: float) -> float:
        if edge is None:
            return float(value * rng.uniform(1 - spread, 1 + spread))
        return float(value * (1 + rng.choice((-1.0, 1.0)) * rng.uniform(edge * spread, spread)))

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
