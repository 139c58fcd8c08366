"""MuJoCo simulation backend: the arm, its 12 drive cylinders and their inner PIDs.

One control period (default 50 ms) first runs the inner 1 kHz ticks of all
drive units, cylinders with their PIDs (:class:`~softarm_gym.physics.drive.DriveBank`;
the cylinders do not depend on the arm), which gives the bending moment of every
segment over every physics step, ``M_i = c_m (P1_antagonist - P1_agonist)``
from the mean channel pressures over the step. The arm is then stepped through
the period in one call of ``mujoco.rollout`` with that control sequence, so no
Python runs between physics steps; a batch of arms (the native vector env)
goes through the same call on a thread pool (:class:`PeriodBuffers`,
:func:`rollout_period`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numba
import numpy as np
from mujoco import rollout
from numpy.typing import ArrayLike, NDArray

from softarm_gym.arrays import checked_clip
from softarm_gym.backend import BatchedBackend, Measurement, PeriodBatch, SimulationDiverged
from softarm_gym.params import SystemParams
from softarm_gym.physics.drive import DriveBank
from softarm_gym.physics.model import FRICTION_STIFFNESS, build_model
from softarm_gym.physics.sensors import _mocap_frame, apply_mocap_model, draw_mocap_noise
from softarm_gym.realism import TRANSFERS_PER_FOOT, RigInstance

__all__ = ["SimBackend", "SimBatch", "PeriodBuffers", "rollout_period"]

Array = NDArray[np.float64]

_FULL_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_CONTROL = mujoco.mjtState.mjSTATE_CTRL.value


@dataclass(frozen=True)
class PeriodBuffers:
    """One control period of ``B`` arms in the layout ``mujoco.rollout`` reads and writes.

    ``initial_state`` ``(B, nstate)`` (full physics state), ``control`` ``(B, nstep, nu)``,
    ``states`` ``(B, nstep, nstate)`` and ``sensordata`` ``(B, nstep, nsensordata)``:
    the state and sensors after each physics step (MuJoCo computes the sensors
    of a step at the state it starts from). All C-contiguous, so ``arm(i)`` is a
    view that one arm's backend fills and reads while the batch is rolled out at once.
    """

    initial_state: Array
    control: Array
    states: Array
    sensordata: Array

    @classmethod
    def allocate(cls, model: mujoco.MjModel, batch: int, nstep: int) -> PeriodBuffers:
        nstate = mujoco.mj_stateSize(model, _FULL_STATE)
        return cls(
            np.zeros((batch, nstate)),
            np.zeros((batch, nstep, model.nu)),
            np.zeros((batch, nstep, nstate)),
            np.zeros((batch, nstep, model.nsensordata)),
        )

    def arm(self, i: int) -> PeriodBuffers:
        """The views of arm ``i`` (leading dimension 1, still contiguous)."""
        return PeriodBuffers(
            self.initial_state[i : i + 1], self.control[i : i + 1], self.states[i : i + 1], self.sensordata[i : i + 1]
        )


def rollout_period(
    pool: rollout.Rollout,
    models: Sequence[mujoco.MjModel],
    scratch: Sequence[mujoco.MjData],
    buffers: PeriodBuffers,
    record: bool = True,
) -> None:
    """Step every arm of ``buffers`` through its control sequence (one ``mujoco.rollout`` call).

    ``scratch`` holds one ``MjData`` per pool thread (one for a pool without
    threads); ``models`` one model per arm. Shapes are the caller's contract
    (checked once when the buffers are allocated), so the checks are skipped.
    ``record=False`` leaves ``states`` and ``sensordata`` alone: for one arm
    rolled out in its own data, which then holds the final state and the last
    step's sensors itself.
    """
    pool.rollout(
        list(models),
        list(scratch),
        buffers.initial_state,
        buffers.control,
        control_spec=_CONTROL,
        skip_checks=True,
        nstep=buffers.control.shape[1],
        initial_warmstart=None,
        state=buffers.states if record else None,
        sensordata=buffers.sensordata if record else None,
        chunk_size=1,
    )


@numba.njit(cache=True)
def _period_moments(p1, ticks, gain, limit, control):  # pragma: no cover - compiled
    """Tick history of channel pressures ``(steps * ticks, 2n)`` -> segment moments per physics step.

    Writes ``M_i = gain (mean P1_antagonist - mean P1_agonist)`` (saturated as
    ``limit tanh(M / limit)`` when ``limit`` is finite) into ``control[:, :n]``.
    """
    n = p1.shape[1] // 2
    for s in range(control.shape[0]):
        for i in range(n):
            total = 0.0
            for t in range(s * ticks, (s + 1) * ticks):
                total += p1[t, 2 * i + 1] - p1[t, 2 * i]
            moment = gain * total / ticks
            if math.isfinite(limit):
                moment = limit * math.tanh(moment / limit)
            control[s, i] = moment


@numba.njit(cache=True)
def _read_truth(sensordata, marker_start, bend_start, segment_length, markers, curvatures):  # pragma: no cover
    """Marker (x, y) from consecutive 3-D position sensors; curvature = bend angle / L."""
    for m in range(markers.shape[0]):
        markers[m, 0] = sensordata[marker_start + 3 * m]
        markers[m, 1] = sensordata[marker_start + 3 * m + 1]
    for i in range(curvatures.shape[0]):
        curvatures[i] = sensordata[bend_start + i] / segment_length


@numba.njit(cache=True)
def _read_and_measure(
    sensordata,
    marker_start,
    bend_start,
    segment_length,
    markers,
    curvatures,
    normal,
    uniform,
    std,
    dropout_prob,
    outlier_prob,
    magnitude,
    measured,
):  # pragma: no cover
    """:func:`_read_truth`, then the mocap model on the true markers: one call a period."""
    _read_truth(sensordata, marker_start, bend_start, segment_length, markers, curvatures)
    apply_mocap_model(markers, normal, uniform, std, dropout_prob, outlier_prob, magnitude, measured)


@numba.njit(cache=True)
def _rig_moments(
    p1, ticks, gain_agonist, gain_antagonist, limit, band, creep_alpha, creep_fraction, played, crept, control
):  # pragma: no cover - compiled
    """:func:`_period_moments` of a rig instance: per-channel gains, then the elastomer.

    Per physics step and segment: ``M = g_ant P1_ant - g_ago P1_ago`` (mean over the
    step's ticks; saturated when ``limit`` is finite); hysteresis as a play operator
    of half-width ``band`` (N m) on it, ``h = clamp(h, M - band, M + band)``; creep as a
    viscoelastic element, ``z += alpha (h - z)``; applied ``(1 - c) h + c z``.
    ``played`` and ``crept`` carry h and z across periods.
    """
    n = p1.shape[1] // 2
    for s in range(control.shape[0]):
        for i in range(n):
            agonist = 0.0
            antagonist = 0.0
            for t in range(s * ticks, (s + 1) * ticks):
                agonist += p1[t, 2 * i]
                antagonist += p1[t, 2 * i + 1]
            moment = (gain_antagonist[i] * antagonist - gain_agonist[i] * agonist) / ticks
            if math.isfinite(limit):
                moment = limit * math.tanh(moment / limit)
            played[i] = min(max(played[i], moment - band[i]), moment + band[i])
            crept[i] += creep_alpha * (played[i] - crept[i])
            control[s, i] = (1.0 - creep_fraction) * played[i] + creep_fraction * crept[i]


@numba.njit(cache=True)
def _update_friction(feet, anchors, limits, kinetic, ratio, stiffness):  # pragma: no cover - compiled
    """The slip update of the ball-transfer anchors at a period end (see ``model.add_transfer_friction``).

    A foot whose spring carried less than its limit on both axes stuck: its anchor
    stays and its next limit is the static one. Otherwise it slid: the anchor
    is dragged to within the kinetic stretch, and the next limit is the kinetic one.
    """
    for m in range(feet.shape[0]):
        dx = feet[m, 0] - anchors[m, 0]
        dy = feet[m, 1] - anchors[m, 1]
        reach = limits[m] / stiffness
        if max(abs(dx), abs(dy)) < reach:
            limits[m] = kinetic[m] * ratio
        else:
            limits[m] = kinetic[m]
            slide = kinetic[m] / stiffness
            anchors[m, 0] = feet[m, 0] - min(max(dx, -slide), slide)
            anchors[m, 1] = feet[m, 1] - min(max(dy, -slide), slide)


@numba.njit(cache=True)
def _place_markers(true_markers, bends, base_angle, offsets, cos_a, sin_a, shift, out):  # pragma: no cover
    """Where the mocap sees the markers: each one off its segment end by its offset
    (tangent, normal) in the local frame of the arm there, then the whole frame
    rotated and shifted (the registration residual)."""
    theta = base_angle
    for m in range(true_markers.shape[0]):
        if m > 0:
            theta += bends[m - 1]
        c, s = math.cos(theta), math.sin(theta)
        x = true_markers[m, 0] + c * offsets[m, 0] - s * offsets[m, 1]
        y = true_markers[m, 1] + s * offsets[m, 0] + c * offsets[m, 1]
        out[m, 0] = cos_a * x - sin_a * y + shift[0]
        out[m, 1] = sin_a * x + cos_a * y + shift[1]


class _RigState:
    """What a rig instance adds to the simulator, and the memory of its non-idealities."""

    def __init__(self, backend: SimBackend, instance: RigInstance) -> None:
        arm, n = backend.params.arm, backend.n_segments
        self.instance = instance
        self.gain_agonist = arm.moment_per_pascal * np.asarray(instance.agonist_gain)
        self.gain_antagonist = arm.moment_per_pascal * np.asarray(instance.antagonist_gain)
        self.limit = arm.moment_per_pascal * arm.pressure_saturation
        stiffness = np.array([arm.segment_stiffness(i) for i in range(n)]) * np.asarray(instance.stiffness)
        self.band = stiffness * instance.hysteresis
        self.creep_alpha = 1.0 - math.exp(-backend.params.model.timestep / instance.creep_time)
        self.creep_fraction = instance.creep_fraction
        self.kinetic = instance.transfer_friction * np.asarray(TRANSFERS_PER_FOOT[:n], dtype=float)
        self.offsets = np.asarray(instance.marker_offsets, dtype=float)
        self.cos_a, self.sin_a = math.cos(instance.mocap_angle), math.sin(instance.mocap_angle)
        self.shift = np.asarray(instance.mocap_offset, dtype=float)
        self.reset(np.zeros((n, 2)))

    def reset(self, feet: Array) -> None:
        n = feet.shape[0]
        self.played = np.zeros(n)
        self.crept = np.zeros(n)
        self.anchors = feet.copy()
        self.limits = self.kinetic * self.instance.stiction_ratio  # at rest every foot sticks
        self.frames: list[Array] = []


class SimBatch(PeriodBatch):
    """Simulated arms sharing period buffers, rolled out in one ``mujoco.rollout`` call.

    The batching contract for another physics engine (a batched GPU simulator such as MuJoCo Warp)
    is this class's :meth:`rollout`: every arm's :meth:`SimBackend.begin_period` has written its
    initial state and moment sequence into :attr:`buffers` (the drive units, the rig effects and the
    moments, all reused), and :meth:`SimBackend.end_period` reads the recorded states and sensors
    back (the mocap model, the health checks and the measurement, all reused). A subclass that
    overrides :meth:`rollout`, and a ``SimBackend`` subclass whose :meth:`~SimBackend.batch` returns
    it, are the whole new backend (``tests/test_extension.py`` has one that steps with ``mj_step``).
    """

    def __init__(self, backends: Sequence[SimBackend], num_threads: int) -> None:
        self.backends = list(backends)
        first = self.backends[0]
        self.buffers = PeriodBuffers.allocate(first.model, len(self.backends), first.physics_steps)
        for i, backend in enumerate(self.backends):
            backend.attach(self.buffers.arm(i))
        self.models = [b.model for b in self.backends]
        self.num_threads = num_threads
        self.pool = rollout.Rollout(nthread=0 if num_threads == 1 else num_threads)
        self.scratch = [mujoco.MjData(first.model) for _ in range(num_threads)]

    def begin(self, arm: int) -> None:
        self.backends[arm].begin_period()

    def run(self) -> None:
        self.rollout()

    def rollout(self) -> None:
        """Step every arm of :attr:`buffers` from ``initial_state`` through ``control``, recording
        ``states`` and ``sensordata`` after each physics step; arms that do not step this period
        are rolled out too, and ignored."""
        rollout_period(self.pool, self.models, self.scratch, self.buffers)

    def end(self, arm: int) -> Measurement:
        return self.backends[arm].end_period()

    def close(self) -> None:
        self.pool.close()


class SimBackend(BatchedBackend):
    """The simulated rig. Deterministic given the generator passed to :meth:`reset`.

    ``rig_model=True`` builds the rig-grade model (ball-transfer friction actuators);
    :meth:`apply_instance` sets the non-idealities and physical spread of a
    :class:`~softarm_gym.realism.RigInstance`. Without an instance (or with the ideal
    one) the backend runs the ideal model.
    """

    supports_instances = True

    def __init__(
        self, params: SystemParams | None = None, control_period: float = 0.05, rig_model: bool = False
    ) -> None:
        self.params = params = params or SystemParams()
        steps = control_period / params.model.timestep
        if control_period <= 0 or abs(steps - round(steps)) > 1e-9:
            raise ValueError(
                f"control_period ({control_period} s) must be a positive multiple of the "
                f"physics timestep ({params.model.timestep} s)"
            )
        self.n_segments = params.arm.n_segments
        self.segment_length = params.arm.segment_length
        self.base_angle = params.arm.base_angle
        self.stroke = params.cylinder.stroke
        self.control_period = control_period
        self.physics_steps = round(steps)
        self._timestep = params.model.timestep
        self.rig_model = bool(rig_model)
        self.model = build_model(params.arm, params.model, friction=self.rig_model)
        self.data = mujoco.MjData(self.model)
        self.drive = DriveBank(params.cylinder, params.pid, self.n_cylinders)
        moment_ids = [self.model.actuator(f"seg{i}_moment").id for i in range(self.n_segments)]
        # The moment actuators are the model's first n, so a period's moments are control[:, :n].
        if moment_ids != list(range(self.n_segments)):
            raise AssertionError("the model's first actuators must be the segment moments")
        self._marker_sensors = self._sensor_block([f"marker{m}_pos" for m in range(self.n_segments + 1)])
        self._bend_sensors = self._sensor_block([f"seg{i}_bend_angle" for i in range(self.n_segments)])
        if (
            self._marker_sensors.stop - self._marker_sensors.start != 3 * (self.n_segments + 1)
            or self._bend_sensors.stop - self._bend_sensors.start != self.n_segments
        ):
            raise AssertionError("marker sensors must be 3-D positions and bend sensors scalars")
        self._ticks = params.ticks_per_physics_step
        self._read_sensors(np.zeros(self.model.nsensordata))
        self._pool = rollout.Rollout(nthread=0)  # rolls out on the calling thread, into self.data
        self.attach(PeriodBuffers.allocate(self.model, 1, self.physics_steps))
        self._nominal = {
            "jnt_stiffness": self.model.jnt_stiffness.copy(),
            "dof_damping": self.model.dof_damping.copy(),
            "body_mass": self.model.body_mass.copy(),
            "body_inertia": self.model.body_inertia.copy(),
            "actuator_biasprm": self.model.actuator_biasprm.copy(),
        }
        n = self.n_segments
        self._drag_ids = np.array(
            [self.model.actuator(f"marker{m}_drag_{a}").id for m in range(1, n + 1) for a in "xy"]
        )
        if self.rig_model:
            friction_ids = [self.model.actuator(f"marker{m}_friction_{a}").id for m in range(1, n + 1) for a in "xy"]
            if friction_ids != list(range(3 * n, 5 * n)):
                raise AssertionError("the friction actuators must follow the moments and the drags")
        self._rig: _RigState | None = None
        self._cylinder = params.cylinder
        self._set_moment_scale(1.0)
        self._targets = np.zeros(self.n_cylinders)
        self._voltages: Array | None = None
        self._enabled: NDArray[np.bool_] | None = None  # None: every motor on
        self._rng = np.random.default_rng(0)
        self.time = 0.0

    # ----------------------------------------------------------- commands
    def _sensor_block(self, names: list[str]) -> slice:
        """The slice of ``sensordata`` that holds the named sensors, which must be consecutive."""
        sensors = [self.model.sensor(k) for k in names]
        start = int(sensors[0].adr[0])
        stop = start
        for sensor in sensors:
            if int(sensor.adr[0]) != stop:
                raise AssertionError(f"sensors {names} are not consecutive in sensordata")
            stop += int(sensor.dim[0])
        return slice(start, stop)

    def attach(self, buffers: PeriodBuffers) -> None:
        """Use ``buffers`` (one arm's views, leading dimension 1) for the control periods.

        A batch owner (the native vector env) hands each arm its row of shared
        buffers and then rolls out all arms in one call; see :meth:`begin_period`.
        """
        if buffers.control.shape != (1, self.physics_steps, self.model.nu):
            raise ValueError(
                f"period buffers have control shape {buffers.control.shape}, "
                f"need {(1, self.physics_steps, self.model.nu)}"
            )
        self._io = buffers

    def reset(self, rng: np.random.Generator) -> Measurement:
        self._rng = rng
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self._read_sensors(self.data.sensordata)
        if self._rig is not None:
            self._rig.reset(self._true_markers[1:])
        self.drive.reset()
        self._targets = np.zeros(self.n_cylinders)
        self._voltages = None
        self._enabled = None
        self.time = 0.0
        return self._measure()

    def set_piston_targets(self, targets: ArrayLike) -> Array:
        targets = np.asarray(targets, dtype=float)
        clipped = checked_clip(targets, 0.0, self.stroke) if targets.shape == (self.n_cylinders,) else None
        if clipped is None:
            raise ValueError(f"piston targets must be {self.n_cylinders} finite values (m), got {targets!r}")
        self._targets = clipped
        self._voltages = None
        return clipped.copy()

    def set_motors_enabled(self, enabled: ArrayLike | None) -> None:
        """Per-cylinder motor on/off (off = 0 V, as a jrk after Motor Off); None = all on."""
        self._enabled = None if enabled is None else np.asarray(enabled, dtype=bool).copy()

    def set_voltages(self, voltages: ArrayLike) -> Array:
        voltages = np.asarray(voltages, dtype=float)
        limit = self.params.cylinder.max_voltage
        clipped = checked_clip(voltages, -limit, limit) if voltages.shape == (self.n_cylinders,) else None
        if clipped is None:
            raise ValueError(f"voltages must be {self.n_cylinders} finite values (V), got {voltages!r}")
        self._voltages = clipped
        return clipped.copy()

    def advance(self) -> Measurement:
        self.begin_period()
        # Rolled out in place: self.data ends in the final state, with the sensors of the last step.
        rollout_period(self._pool, [self.model], [self.data], self._io, record=False)
        return self._finish_period(self.data.time, self.data.sensordata)

    def begin_period(self) -> None:
        """First half of :meth:`advance`: run the drive units through the period and
        write the arm's initial state and moment sequence into its period buffers."""
        total = self._ticks * self.physics_steps
        if self._voltages is None and self._enabled is not None:
            p1 = self.drive.run_mixed(self._targets, self._enabled, total)
        elif self._voltages is None:
            p1 = self.drive.run_pid(self._targets, total)
        else:
            p1 = self.drive.run_voltages(self._voltages, total)
        rig = self._rig
        if rig is None:
            _period_moments(p1, self._ticks, self._gain, self._saturation, self._io.control[0])
        else:
            control = self._io.control[0]
            _rig_moments(
                p1,
                self._ticks,
                rig.gain_agonist,
                rig.gain_antagonist,
                rig.limit,
                rig.band,
                rig.creep_alpha,
                rig.creep_fraction,
                rig.played,
                rig.crept,
                control,
            )
            if self.rig_model:
                n = self.n_segments
                control[:, 3 * n : 5 * n] = rig.anchors.ravel()
                limits = np.repeat(rig.limits, 2)
                self.model.actuator_forcerange[3 * n : 5 * n, 0] = -limits
                self.model.actuator_forcerange[3 * n : 5 * n, 1] = limits
        mujoco.mj_getState(self.model, self.data, self._io.initial_state[0], _FULL_STATE)

    def end_period(self) -> Measurement:
        """Second half of :meth:`advance`, after the batch rollout recorded this arm's period
        in its buffers: take the final state, check it, measure."""
        io = self._io
        final = io.states[0, -1]
        mujoco.mj_setState(self.model, self.data, final, _FULL_STATE)
        return self._finish_period(final[0], io.sensordata[0, -1])  # the full physics state begins with the time

    def _finish_period(self, end_time: float, sensordata: Array) -> Measurement:
        self.time += self.control_period
        try:
            self._check_health(end_time, self._io.initial_state[0, 0])
        except SimulationDiverged:
            self._read_sensors(sensordata)
            raise
        # The truth and the mocap frame of it in one compiled call (the per-step form of
        # _read_sensors + measure_markers; the same random stream).
        n = self.n_segments
        sensor = self.params.sensor
        normal, uniform = draw_mocap_noise(self._rng, n + 1)
        self._true_markers, self._true_curvatures, markers = np.empty((n + 1, 2)), np.empty(n), np.empty((n + 1, 2))
        if self._rig is not None:
            return self._finish_rig_period(sensordata, normal, uniform, markers)
        _read_and_measure(
            sensordata,
            self._marker_sensors.start,
            self._bend_sensors.start,
            self.segment_length,
            self._true_markers,
            self._true_curvatures,
            normal,
            uniform,
            sensor.noise_std,
            sensor.dropout_prob,
            sensor.outlier_prob,
            sensor.outlier_magnitude,
            markers,
        )
        return self._measurement(markers)

    def _finish_rig_period(self, sensordata: Array, normal: Array, uniform: Array, markers: Array) -> Measurement:
        """The period end of a rig instance: truth, friction slip, where the mocap sees the
        markers, its noise, and its latency (the same random stream as the ideal model)."""
        rig = self._rig
        assert rig is not None
        _read_truth(
            sensordata,
            self._marker_sensors.start,
            self._bend_sensors.start,
            self.segment_length,
            self._true_markers,
            self._true_curvatures,
        )
        if self.rig_model:
            _update_friction(
                self._true_markers[1:],
                rig.anchors,
                rig.limits,
                rig.kinetic,
                rig.instance.stiction_ratio,
                FRICTION_STIFFNESS,
            )
        return self._measurement(self._seen_markers(normal, uniform, markers))

    def _seen_markers(self, normal: Array, uniform: Array, out: Array) -> Array:
        """The rig's marker pipeline, at reset and at every period end: where the mocap sees the true
        markers (offsets, frame registration), its noise from the pre-drawn numbers, its latency."""
        rig, sensor = self._rig, self.params.sensor
        assert rig is not None
        placed = np.empty_like(out)
        _place_markers(
            self._true_markers,
            self._true_curvatures * self.segment_length,
            self.base_angle,
            rig.offsets,
            rig.cos_a,
            rig.sin_a,
            rig.shift,
            placed,
        )
        apply_mocap_model(
            placed,
            normal,
            uniform,
            sensor.noise_std,
            sensor.dropout_prob,
            sensor.outlier_prob,
            sensor.outlier_magnitude,
            out,
        )
        return self._delayed(out)

    def _delayed(self, markers: Array) -> Array:
        """The frame ``latency`` periods old (the first frames repeat the one at reset)."""
        rig = self._rig
        if rig is None or rig.instance.latency == 0:
            return markers
        frames = rig.frames
        frames.append(markers)
        while len(frames) < rig.instance.latency + 1:
            frames.insert(0, markers)
        return frames.pop(0)

    def _read_sensors(self, sensordata: Array) -> None:
        """Keep the truth of this measurement (new arrays): marker positions (x, y of the
        ``marker{m}_pos`` sensors) and segment curvatures (``seg{i}_bend_angle`` / L)."""
        self._true_markers = np.empty((self.n_segments + 1, 2))
        self._true_curvatures = np.empty(self.n_segments)
        _read_truth(
            sensordata,
            self._marker_sensors.start,
            self._bend_sensors.start,
            self.segment_length,
            self._true_markers,
            self._true_curvatures,
        )

    @classmethod
    def batch(cls, backends: Sequence[BatchedBackend], num_threads: int) -> PeriodBatch:
        """The arms' periods in one ``mujoco.rollout`` call on ``num_threads`` threads."""
        sims = [b for b in backends if isinstance(b, SimBackend)]
        if len(sims) != len(backends):
            raise TypeError("a simulator batch takes SimBackend arms only")
        return SimBatch(sims, num_threads)

    def describe(self) -> dict[str, Any]:
        instance = self.rig_instance
        return {
            "backend": type(self).__name__,
            "params": self.params.to_dict(),
            "rig_instance": None if instance is None else instance.to_dict(),
        }

    def scene(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        self.sync_derived()
        return self.model, self.data

    def sync_derived(self) -> None:
        """Recompute the data's derived quantities (body poses, ...) at the current state, for
        rendering: after a rollout they belong to the start of the last physics step. Does
        not change the state or the measurements."""
        mujoco.mj_forward(self.model, self.data)

    @property
    def rig_instance(self) -> RigInstance | None:
        """The rig instance in force (None: the ideal model)."""
        return None if self._rig is None else self._rig.instance

    def apply_instance(self, instance: RigInstance | None) -> None:
        """Give the simulated arm the values of ``instance`` (None or ideal: the ideal model).

        Call before :meth:`reset`. Factors scale the nominal model: stiffness per
        segment (its material damping follows it) and a common damping factor,
        link mass and inertia, ball-transfer drag, per-channel c_m, and the
        cylinders' tube resistance and channel compliance. Friction needs the
        rig-grade model (``rig_model=True``).
        """
        if instance is not None and instance.n_segments != self.n_segments:
            raise ValueError(f"rig instance is for {instance.n_segments} segments; the model has {self.n_segments}")
        if instance is not None and instance.has_friction and not self.rig_model:
            raise ValueError("ball-transfer friction needs the rig-grade model (SimBackend(rig_model=True))")
        if instance is None:
            instance = RigInstance.ideal(self.n_segments)
        m, nominal, n = self.model, self._nominal, self.n_segments
        per_joint = np.repeat(np.asarray(instance.stiffness), m.njnt // n)
        m.jnt_stiffness[:] = nominal["jnt_stiffness"] * per_joint
        m.dof_damping[:] = nominal["dof_damping"] * per_joint * instance.damping
        m.body_mass[:] = nominal["body_mass"] * instance.mass
        m.body_inertia[:] = nominal["body_inertia"] * instance.mass
        m.actuator_biasprm[self._drag_ids] = nominal["actuator_biasprm"][self._drag_ids] * instance.drag
        mujoco.mj_setConst(m, self.data)
        c = self.params.cylinder
        cylinder = replace(
            c,
            tube_resistance=c.tube_resistance * instance.tube_resistance,
            channel_compliance=c.channel_compliance * instance.channel_compliance,
        )
        if cylinder != self._cylinder:
            self.drive = DriveBank(cylinder, self.params.pid, self.n_cylinders)
            self._cylinder = cylinder
        self._rig = None if instance.is_ideal() and not self.rig_model else _RigState(self, instance)

    # ------------------------------------------------------------ queries
    def segment_moments(self) -> Array:
        """Bending moment on each segment from its current channel pressures, N m (SPEC 1.3)."""
        if self._rig is not None:  # the elastomer's memory: the moment of the last physics step
            return self._io.control[0, -1, : self.n_segments].copy()
        moments = np.zeros((1, self.n_segments))
        _period_moments(self.drive.channel_pressure[None], 1, self._gain, self._saturation, moments)
        return moments[0]

    def _set_moment_scale(self, scale: float) -> None:
        """Sets ``_gain`` (N m per Pa) and ``_saturation`` (N m; inf for the linear map) of the ideal model."""
        arm = self.params.arm
        self._gain = scale * arm.moment_per_pascal
        self._saturation = self._gain * arm.pressure_saturation

    def true_marker_positions(self) -> Array:
        """Exact marker positions at the last measurement (sensors ``marker{m}_pos``), m, shape (n+1, 2)."""
        return self._true_markers.copy()

    def true_curvatures(self) -> Array:
        """Mean curvature of each segment at the last measurement: its bend angle
        (sensor ``seg{i}_bend_angle``, the tendon length) / L, 1/m."""
        return self._true_curvatures.copy()

    def ground_truth(self) -> tuple[Array, Array]:
        """``(true curvatures, true marker positions)``: what the env's info needs each step
        (new arrays every period, shared with the measurement: read, do not modify)."""
        return self._true_curvatures, self._true_markers

    def privileged_state(self) -> dict[str, Array]:
        c = self.drive
        return {
            "curvatures": self.true_curvatures(),
            "markers": self.true_marker_positions(),
            "piston_positions": c.position.copy(),
            "piston_velocities": c.velocity.copy(),
            "channel_pressures": c.channel_pressure.copy(),
            "cylinder_pressures": c.cylinder_pressure.copy(),
            "voltages": self.drive.last_voltages.copy(),
            "moments": self.segment_moments(),
        }

    # ----------------------------------------------------------- internals
    def _measure(self) -> Measurement:
        if self._rig is None:
            return self._measurement(_mocap_frame(self._true_markers, self.params.sensor, self._rng))
        normal, uniform = draw_mocap_noise(self._rng, self.n_segments + 1)
        return self._measurement(self._seen_markers(normal, uniform, np.empty((self.n_segments + 1, 2))))

    def _measurement(self, markers: Array) -> Measurement:
        return Measurement(
            time=self.time,
            markers=markers,
            piston_positions=self.drive.feedback(),
            piston_targets=self._targets.copy(),
        )

    def _check_health(self, end_time: float, start_time: float) -> None:
        # MuJoCo checks every step for NaN or huge positions, velocities and accelerations
        # (non-finite moments from the drive end up there too) and then warns and resets
        # the data; mujoco.rollout stops an arm at its first warning. So a healthy period
        # is one whose clock advanced all the way: one comparison instead of scanning the state.
        dt = self._timestep
        if not abs(end_time - (start_time + self.physics_steps * dt)) < 0.5 * dt:
            raise SimulationDiverged(
                f"simulation diverged at t={self.time:.3f} s: MuJoCo stopped the physics after "
                f"{end_time - start_time:.4f} s of the {self.control_period} s period (a warning: "
                f"non-finite or huge state)"
            )
