"""The real rig behind the same :class:`~softarm_gym.backend.Backend` interface as the simulator.

    from softarm_gym.hardware import make_rig_env
    env = make_rig_env("SoftArm-Reach-v0", port="/dev/ttyACM0",
                       markers=UdpMarkerSource(("0.0.0.0", 9870), allowed_senders=("192.0.2.10",)),
                       calibration="rig.json")      # the mocap bridge's address; loopback needs none

The host runs the outer PI and the main control algorithm exactly as in
simulation (they live in the env); the jrks run the 1 kHz piston PIDs. Each
:meth:`RigBackend.advance` waits for the period boundary (overruns are counted
and reported), reads the 12 feedbacks and a round-robin share of the error
flags, and takes the newest mocap frame, which must be newer than the last
one and fresh.

Safety: targets are clamped to the calibrated stroke, rate-limited
(``max_speed``), and limited by an estimated channel pressure
(``pressure_limit``, from the steady volume balance). On any fault (serial
timeout, bad or impossible reply, jrk error flags, stale or invalid marker
data, an exception in :meth:`advance`, SIGINT, a watchdog timeout because
nobody called :meth:`advance`, :meth:`close` or garbage collection) every
actuator gets Motor Off at once, the fault is kept in ``fault``, and a
:class:`RigFault` (a ``BackendFault``: the env ends the episode and reports it)
is raised. Nothing is sent after a fault until :meth:`reset`.
"""

from __future__ import annotations

import math
import signal
import threading
import time
import weakref
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from softarm_gym.backend import Backend, BackendFault, Measurement
from softarm_gym.params import CylinderParams
from softarm_gym.hardware import jrk
from softarm_gym.hardware.bus import JrkBus, JrkError, JrkReplyError
from softarm_gym.hardware.calibration import Calibration
from softarm_gym.hardware.markers import MarkerSource, UdpMarkerSource

__all__ = ["RigFault", "RigBackend", "make_rig_env"]

_FLAGS_THAT_STOP = ~int(jrk.ErrorFlags.AWAITING_COMMAND) & 0xFFFF


class RigFault(BackendFault):
    """The rig was put in its safe state (all motors off); ``reason`` says why."""


class RigBackend(Backend):
    """Serial jrk bus + marker source + calibration, at the control rate."""

    def __init__(self, port: str, markers: MarkerSource | tuple[str, int], calibration: Calibration | str | Path,
                 control_period: float = 0.05, n_segments: int = 6, segment_length: float = 0.033,
                 base_angle: float = math.pi / 2, max_speed: float = 0.04, pressure_limit: float = 16.5e3,
                 marker_timeout: float = 0.15, watchdog: float = 0.1, flag_reads_per_step: int = 3,
                 max_feedback_jump: float = 0.004, cylinder: CylinderParams | None = None,
                 serial_timeout: float = 0.02) -> None:
        self.calibration = calibration if isinstance(calibration, Calibration) else Calibration.load(calibration)
        c = self.calibration
        if len(c.devices) != 2 * n_segments:
            raise ValueError(f"calibration lists {len(c.devices)} jrks; {n_segments} segments need {2 * n_segments}")
        self.n_segments, self.segment_length, self.base_angle = n_segments, segment_length, base_angle
        self.stroke = c.stroke_mm * 1e-3
        self.control_period = control_period
        self.max_step = max_speed * control_period
        cyl = cylinder or CylinderParams()
        self.max_position = min(self.stroke, pressure_limit / cyl.steady_pressure_per_metre)
        self.marker_timeout, self.watchdog_timeout = marker_timeout, watchdog
        self.flag_reads_per_step, self.max_feedback_jump = flag_reads_per_step, max_feedback_jump
        self.fault: str | None = None
        self.fault_time: float | None = None
        self.overruns = 0
        self.repeated_frames = 0
        self.unconfirmed_flags = 0
        """Error-flag replies with a stop bit that a second read did not confirm."""
        self._closed = True  # until both the port and the marker source are open
        self._bus = JrkBus(port, c.devices, c.baudrate, serial_timeout, crc=c.crc)
        try:
            self._markers = markers if isinstance(markers, MarkerSource) else UdpMarkerSource(markers)
        except Exception:
            self._bus.close()  # a failed start leaks neither the port nor a socket
            raise
        self._sent = np.zeros(self.n_cylinders)
        self._feedback = np.zeros(self.n_cylinders)
        self._last_frame = -1
        self._flag_cursor = 0
        self._deadline = 0.0
        self._alive = time.monotonic()
        self._active = False
        self._in_step = False
        self._closed = False
        self._lock = threading.RLock()
        self._watchdog_stop = threading.Event()
        # The watchdog holds only a weak reference, so a dropped backend is collected (and closed).
        self._watchdog = threading.Thread(target=_watch, args=(weakref.ref(self), self._watchdog_stop,
                                                                 watchdog / 4), daemon=True)
        self._watchdog.start()
        self._previous_sigint = None
        if threading.current_thread() is threading.main_thread():
            self._previous_sigint = signal.signal(signal.SIGINT, _sigint_handler(weakref.ref(self)))

    # ------------------------------------------------------------- safety
    def safe(self, reason: str) -> None:
        """Motor Off to every actuator now, and remember why (idempotent)."""
        with self._lock:
            self._active = False
            if self.fault is None:
                self.fault, self.fault_time = reason, time.monotonic()
            try:
                self._bus.motor_off_all()
            except JrkError:
                pass  # the port itself failed: nothing more can be sent

    def _fail(self, reason: str, err: Exception | None = None) -> None:
        self.safe(reason)
        raise RigFault(f"rig stopped (all motors off): {reason}") from err

    def safe_stop(self, reason: str) -> None:
        """The Backend interface's safe stop: Motor Off to every actuator (:meth:`safe`)."""
        self.safe(reason)

    def _check_watchdog(self) -> None:
        # Watches the time *between* control steps (a stalled or crashed caller);
        # a step in progress bounds itself with the serial and marker timeouts.
        if self._active and not self._in_step and time.monotonic() - self._alive > self.watchdog_timeout:
            self.safe(f"watchdog: no control step for {self.watchdog_timeout * 1e3:.0f} ms")

    def _on_sigint(self, signum, frame) -> None:
        self.safe("SIGINT")
        previous = self._previous_sigint
        if callable(previous):
            previous(signum, frame)
        else:
            raise KeyboardInterrupt

    # ------------------------------------------------------------- commands
    def reset(self, rng: np.random.Generator) -> Measurement:
        """Clear a past fault, send every piston to rest and wait for it, then measure."""
        with self._lock:
            self.fault, self.fault_time = None, None
            rest = np.zeros(self.n_cylinders)
            try:
                self._bus.set_targets(self.calibration.counts(rest))
                deadline = time.monotonic() + 10.0
                while True:
                    fb = self.calibration.position([self._bus.feedback(i) for i in range(self.n_cylinders)])
                    if np.all(fb < 5e-4) or time.monotonic() > deadline:
                        break
                    time.sleep(0.05)
            except JrkError as err:
                self._fail(f"serial failure during reset: {err}", err)
            if np.any(fb >= 5e-4):
                self._fail(f"pistons did not reach rest in 10 s (feedback {np.round(fb * 1e3, 2)} mm)")
            self._sent, self._feedback = rest, fb
            self._last_frame = -1
            self._deadline = time.monotonic()
            self._alive = time.monotonic()
            # The watchdog is armed by the first command, not here: between reset and the first
            # step the pistons hold at rest, and the caller may still be loading (JIT, a policy).
            self._active = False
            self.time = 0.0
        return self._measure(first=True)

    def set_piston_targets(self, targets: ArrayLike) -> np.ndarray:
        """Clamp, rate-limit, pressure-limit and send; returns the targets actually sent (m)."""
        targets = np.asarray(targets, dtype=float)
        if targets.shape != (self.n_cylinders,) or not np.all(np.isfinite(targets)):
            self._fail(f"invalid piston targets {targets!r}")
        if self.fault is not None:
            raise RigFault(f"rig is in its safe state ({self.fault}); reset() first")
        x = np.clip(targets, 0.0, self.max_position)
        x = np.clip(x, self._sent - self.max_step, self._sent + self.max_step)
        with self._lock:
            try:
                self._bus.set_targets(self.calibration.counts(x))
            except JrkError as err:
                self._fail(f"serial failure sending targets: {err}", err)
            self._sent = x
            self._alive = time.monotonic()
            if not self._active:  # the first command of an episode arms the watchdog
                self._active = True
                self._deadline = time.monotonic()
        return x.copy()

    def advance(self) -> Measurement:
        if self.fault is not None:
            raise RigFault(f"rig is in its safe state ({self.fault}); reset() first")
        self._deadline += self.control_period
        wait = self._deadline - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        else:
            self.overruns += 1
            self._deadline = time.monotonic()  # start the next period now
        self.time += self.control_period
        self._in_step = True
        try:
            return self._measure()
        except RigFault:
            raise
        except Exception as err:  # noqa: BLE001 - any failure while measuring is a fault
            self._fail(f"{type(err).__name__}: {err}", err)
        finally:
            self._in_step = False
            self._alive = time.monotonic()

    # ------------------------------------------------------------- measuring
    def _measure(self, first: bool = False) -> Measurement:
        started = time.monotonic()
        counts = []
        try:
            for i in range(self.n_cylinders):
                value = self._bus.feedback(i)
                if value > jrk.TARGET_MAX:
                    raise JrkReplyError(f"jrk {self.calibration.devices[i]}: impossible feedback {value}")
                counts.append(value)
            for _ in range(self.flag_reads_per_step):
                i = self._flag_cursor
                self._flag_cursor = (i + 1) % self.n_cylinders
                flags = self._bus.error_flags_halting(i)
                if int(flags) & _FLAGS_THAT_STOP:
                    # A stop is confirmed by a second read: one reply alone could be a stray
                    # (a late feedback reply reads as plausible flags: both fit in 13 bits).
                    again = self._bus.error_flags_halting(i)
                    if int(again) & _FLAGS_THAT_STOP:
                        self._fail(f"jrk {self.calibration.devices[i]} error flags: {again!r}")
                    self.unconfirmed_flags += 1
        except JrkError as err:
            self._fail(f"serial: {err}", err)
        serial_time = time.monotonic() - started
        feedback = self.calibration.position(counts)
        jump = np.max(np.abs(feedback - self._feedback))
        if not first and jump > self.max_feedback_jump:
            self._fail(f"implausible feedback jump of {jump * 1e3:.1f} mm in one period")
        self._feedback = feedback
        frame = self._markers.latest(timeout=self.marker_timeout if first else 0.0)
        # Mocap and control both run near 20 Hz without a common clock: wait a little
        # for a frame newer than the last one; a repeat is fine while it is fresh.
        wait_until = time.monotonic() + self.control_period / 2
        while frame is not None and frame.seq <= self._last_frame and time.monotonic() < wait_until:
            time.sleep(0.001)
            frame = self._markers.latest(timeout=0.0)
        now = time.monotonic()
        if frame is None or now - frame.received > self.marker_timeout:
            age = "none" if frame is None else f"{(now - frame.received) * 1e3:.0f} ms old"
            self._fail(f"stale marker data (newest frame: {age}, limit {self.marker_timeout * 1e3:.0f} ms)")
        if frame.seq <= self._last_frame:
            self.repeated_frames += 1
        if frame.markers.shape != (self.n_segments + 1, 2):
            self._fail(f"marker frame holds {frame.markers.shape[0]} markers, expected {self.n_segments + 1}")
        self._last_frame = frame.seq
        self._alive = time.monotonic()
        return Measurement(
            time=self.time, markers=self.calibration.to_arm(frame.markers), piston_positions=feedback,
            piston_targets=self._sent.copy(),
            extras={"overruns": self.overruns, "repeated_frames": self.repeated_frames,
                    "serial_time_s": serial_time, "io_time_s": time.monotonic() - started,
                    "marker_frame": frame.frame},
        )

    # ------------------------------------------------------------- lifetime
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.safe("closed")
        self._watchdog_stop.set()
        if self._previous_sigint is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, self._previous_sigint)
        self._bus.close()
        self._markers.close()

    def __enter__(self) -> RigBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finalizer
            pass


def _sigint_handler(ref: weakref.ReferenceType[RigBackend]):
    """A SIGINT handler that holds the backend weakly (a handler is a global: it would keep it alive)."""

    def handler(signum, frame) -> None:
        backend = ref()
        if backend is None:
            raise KeyboardInterrupt
        backend._on_sigint(signum, frame)

    return handler


def _watch(ref: weakref.ReferenceType[RigBackend], stop: threading.Event, interval: float) -> None:
    """The watchdog thread: checks the backend while it exists and is not closed."""
    while not stop.wait(interval):
        backend = ref()
        if backend is None:
            return
        backend._check_watchdog()
        del backend  # no strong reference between checks


def make_rig_env(env_id: str, port: str, markers, calibration, **kwargs):
    """``gym.make(env_id, backend=RigBackend(...))``: the same env API on the real rig.

    Rig options (``control_period``, ``max_speed``, ``pressure_limit``,
    ``marker_timeout``, ``watchdog``) go to the backend, the rest to the env.
    """
    import gymnasium as gym

    rig_keys = {"control_period", "max_speed", "pressure_limit", "marker_timeout", "watchdog", "serial_timeout"}
    rig_kwargs = {k: kwargs.pop(k) for k in list(kwargs) if k in rig_keys}
    backend = RigBackend(port, markers, calibration, **rig_kwargs)
    try:
        return gym.make(env_id, backend=backend, **kwargs)
    except Exception:
        backend.close()  # releases the port and the marker socket; the actuators are off
        raise
