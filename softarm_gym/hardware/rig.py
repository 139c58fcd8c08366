"""The real rig behind the same :class:`~softarm_gym.backend.Backend` interface as the simulator.

    from softarm_gym.envs.rig import make_rig_env
    env = make_rig_env("SoftArm-Reach-v0", port="/dev/ttyACM0",
                       markers=UdpMarkerSource(("0.0.0.0", 9870), allowed_senders=("192.0.2.10",)),
                       calibration="rig.json")      # the mocap bridge's address; loopback needs none

    with RigBackend("/dev/ttyACM0", ("127.0.0.1", 9870), "rig.json", RigConfig(max_speed=0.02)) as rig:
        rig.reset(rng)                              # connected on entering, Motor Off on leaving

A :class:`RigBackend` opens nothing until :meth:`RigBackend.connect` (or ``with``); its
settings are one validated :class:`RigConfig`, and its actuators any
:class:`~softarm_gym.hardware.bus.ActuatorBus` (a port name opens a :class:`JrkBus`).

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
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike

from softarm_gym.backend import Backend, BackendFault, Measurement
from softarm_gym.hardware import jrk
from softarm_gym.hardware.bus import WRITE_TIMEOUT, ActuatorBus, JrkBus, JrkError, JrkReplyError
from softarm_gym.hardware.calibration import Calibration
from softarm_gym.hardware.markers import MarkerFrame, MarkerSource, UdpMarkerSource
from softarm_gym.params import ArmParams, CylinderParams

__all__ = ["RigFault", "RigConfig", "RigBackend"]

_FLAGS_THAT_STOP = ~int(jrk.ErrorFlags.AWAITING_COMMAND) & 0xFFFF


class RigFault(BackendFault):
    """The rig was put in its safe state (all motors off); ``reason`` says why."""


def _arm() -> ArmParams:
    return ArmParams()


@dataclass(frozen=True)
class RigConfig:
    """The rig's settings besides its calibration (defaults: the paper's rig), validated."""

    control_period: float = 0.05
    """s: the outer loop and mocap rate (20 Hz)."""
    n_segments: int = field(default_factory=lambda: _arm().n_segments)
    segment_length: float = field(default_factory=lambda: _arm().segment_length)
    """m"""
    base_angle: float = field(default_factory=lambda: _arm().base_angle)
    """rad"""
    max_speed: float = 0.04
    """m/s: targets move at most this fast (rate limit)."""
    pressure_limit: float = 16.5e3
    """Pa: targets are held below the piston position whose steady channel pressure this is."""
    marker_timeout: float = 0.15
    """s: older marker data is a fault."""
    reset_marker_wait: float = 0.5
    """s: how long reset() waits for a fresh marker frame (a bridge that just restarted resyncs meanwhile)."""
    watchdog: float = 0.1
    """s: longer without a control step (once armed) is a fault."""
    flag_reads_per_step: int = 3
    """jrks whose error flags are read each period (round robin)."""
    max_feedback_jump: float = 0.004
    """m: a larger feedback change in one period is a fault (in proportion for a period that overran)."""
    serial_timeout: float = 0.02
    """s: per reply on the serial line."""
    write_timeout: float = WRITE_TIMEOUT
    """s: per write on the serial line: a stuck line or adapter (:data:`softarm_gym.hardware.bus.WRITE_TIMEOUT`)."""
    cylinder: CylinderParams = field(default_factory=CylinderParams)
    """For the pressure limit's volume balance."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "cylinder":
                if not isinstance(value, CylinderParams):
                    raise TypeError(f"RigConfig.cylinder must be CylinderParams, got {type(value).__name__}")
            elif f.name in ("n_segments", "flag_reads_per_step"):
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise ValueError(f"RigConfig.{f.name} must be a positive int, got {value!r}")
            elif f.name == "base_angle":
                if not (isinstance(value, (int, float)) and math.isfinite(value)):
                    raise ValueError(f"RigConfig.base_angle must be finite, got {value!r}")
            elif (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value > 0)
            ):
                raise ValueError(f"RigConfig.{f.name} must be a positive number, got {value!r}")
        self._check_consistent()

    @classmethod
    def load(cls, path: str | Path) -> RigConfig:
        """Settings from a JSON object of field names, every one but ``cylinder`` (``{"serial_timeout": 0.05}``
        for a slow adapter); an unknown name is refused with the file named."""
        from softarm_gym._files import read_json_object

        settings = read_json_object(path, "rig config")
        unknown = sorted(set(settings) - {f.name for f in fields(cls) if f.name != "cylinder"})
        if unknown:
            raise ValueError(f"rig config {path}: unknown settings {unknown}")
        return cls(**settings)

    def _check_consistent(self) -> None:
        """Settings that are each valid but cannot work together."""
        period = self.control_period
        if not 0.005 <= period <= 1.0:
            raise ValueError(f"RigConfig.control_period must be within [0.005, 1] s, got {period!r}")
        for name in ("watchdog", "marker_timeout"):
            if getattr(self, name) <= period:
                raise ValueError(
                    f"RigConfig.{name} ({getattr(self, name)} s) must exceed control_period ({period} s): "
                    "it would fire between two healthy steps"
                )
        if self.max_feedback_jump < self.max_speed * period:
            raise ValueError(
                f"RigConfig.max_feedback_jump ({self.max_feedback_jump} m) is below one period's allowed travel "
                f"(max_speed * control_period = {self.max_speed * period} m)"
            )
        if self.n_segments > 16 or self.flag_reads_per_step > 2 * self.n_segments:
            raise ValueError(
                f"RigConfig: at most 16 segments and 2 * n_segments flag reads per step, got "
                f"{self.n_segments} and {self.flag_reads_per_step}"
            )


class RigBackend(Backend):
    """Actuator bus + marker source + calibration, at the control rate.

    ``port``: a serial port name (a :class:`JrkBus` is opened on it at :meth:`connect`) or
    an :class:`ActuatorBus`; ``markers``: a :class:`MarkerSource` or a loopback
    ``(host, port)`` to bind at :meth:`connect`; ``calibration``: the rig's
    :class:`Calibration` or its file; ``config``: :class:`RigConfig`; ``watchdog_clock``: the
    watchdog's clock (default ``time.monotonic``; a test passes one it advances by hand).
    """

    def __init__(
        self,
        port: str | ActuatorBus,
        markers: MarkerSource | tuple[str, int],
        calibration: Calibration | str | Path,
        config: RigConfig | None = None,
        watchdog_clock: Callable[[], float] | None = None,
    ) -> None:
        self.watchdog_clock = watchdog_clock or time.monotonic
        """What the watchdog measures the time between steps with (tests drive it instead of racing it)."""
        self.calibration = calibration if isinstance(calibration, Calibration) else Calibration.load(calibration)
        self.config = cfg = config if config is not None else RigConfig()
        if not isinstance(cfg, RigConfig):
            raise TypeError(f"config must be a RigConfig, got {type(cfg).__name__}")
        c = self.calibration
        if len(c.devices) != 2 * cfg.n_segments:
            raise ValueError(
                f"calibration lists {len(c.devices)} jrks; {cfg.n_segments} segments need {2 * cfg.n_segments}"
            )
        self.n_segments, self.segment_length, self.base_angle = cfg.n_segments, cfg.segment_length, cfg.base_angle
        self.stroke = c.stroke_mm * 1e-3
        self.control_period = cfg.control_period
        self.max_step = cfg.max_speed * cfg.control_period
        self.max_position = min(self.stroke, cfg.pressure_limit / cfg.cylinder.steady_pressure_per_metre)
        self.marker_timeout, self.watchdog_timeout = cfg.marker_timeout, cfg.watchdog
        self.flag_reads_per_step, self.max_feedback_jump = cfg.flag_reads_per_step, cfg.max_feedback_jump
        self.fault: str | None = None
        self.fault_time: float | None = None
        self.overruns = 0
        self.repeated_frames = 0
        self.unconfirmed_flags = 0
        """Error-flag replies with a stop bit that a second read did not confirm."""
        self._port, self._marker_arg = port, markers
        self._bus: ActuatorBus | None = None
        self._markers: MarkerSource | None = None
        self._closed = True  # until connect() has opened both the bus and the marker source
        self._connected = False
        self._sent = np.zeros(self.n_cylinders)
        self._feedback = np.zeros(self.n_cylinders)
        self._feedback_time = time.monotonic()
        self._last_frame = -1
        self._flag_cursor = 0
        self._deadline = 0.0
        self._alive = self.watchdog_clock()
        self._active = False
        self._in_step = False
        self._lock = threading.RLock()
        self._watchdog_stop = threading.Event()

    # ------------------------------------------------------------- lifetime
    def connect(self) -> RigBackend:
        """Open the bus and the marker source, start the watchdog and the SIGINT handler; returns self."""
        if self._connected:
            return self
        c = self.calibration
        self._bus = (
            self._port
            if isinstance(self._port, ActuatorBus)
            else JrkBus(
                self._port,
                c.devices,
                c.baudrate,
                self.config.serial_timeout,
                crc=c.crc,
                write_timeout=self.config.write_timeout,
            )
        )
        try:
            self._markers = (
                self._marker_arg if isinstance(self._marker_arg, MarkerSource) else UdpMarkerSource(self._marker_arg)
            )
        except Exception:
            self._bus.close()  # a failed start leaks neither the port nor a socket
            self._bus = None
            raise
        self._connected = True
        self._start()
        return self

    @property
    def connected(self) -> bool:
        return self._connected and not self._closed

    def describe(self) -> dict[str, Any]:
        port = self._port if isinstance(self._port, str) else type(self._port).__name__
        return {
            "backend": type(self).__name__,
            "backend_detail": {"port": port, "devices": list(self.calibration.devices)},
        }

    def _require_connected(self) -> tuple[ActuatorBus, MarkerSource]:
        if not self.connected or self._bus is None or self._markers is None:
            raise RuntimeError("the rig is not connected: call connect() (or use it as a context manager)")
        return self._bus, self._markers

    def _start(self) -> None:
        watchdog = self.config.watchdog
        self._alive = self.watchdog_clock()
        self._closed = False
        # The watchdog holds only a weak reference, so a dropped backend is collected (and closed).
        self._watchdog = threading.Thread(
            target=_watch, args=(weakref.ref(self), self._watchdog_stop, watchdog / 4), daemon=True
        )
        self._watchdog.start()
        _SIGINT.add(self)

    # ------------------------------------------------------------- safety
    def safe(self, reason: str) -> None:
        """Motor Off to every actuator now, and remember why (idempotent)."""
        with self._lock:
            self._active = False
            if self.fault is None:
                self.fault, self.fault_time = reason, time.monotonic()
            if self._bus is None:
                return  # never connected: no actuator was ever driven
            try:
                self._bus.motor_off_all()
            except JrkError:
                pass  # the port itself failed: nothing more can be sent

    def _fail(self, reason: str, err: Exception | None = None) -> NoReturn:
        self.safe(reason)
        raise RigFault(f"rig stopped (all motors off): {reason}") from err

    def safe_stop(self, reason: str) -> None:
        """The Backend interface's safe stop: Motor Off to every actuator (:meth:`safe`)."""
        self.safe(reason)

    def _watchdog_due(self) -> bool:
        return self._active and not self._in_step and self.watchdog_clock() - self._alive > self.watchdog_timeout

    def _check_watchdog(self) -> None:
        # Watches the time *between* control steps (a stalled or crashed caller);
        # a step in progress bounds itself with the serial and marker timeouts.
        if not self._watchdog_due():
            return
        with self._lock:  # reset() disarms under this lock: check again once it is ours
            if self._watchdog_due():
                self.safe(f"watchdog: no control step for {self.watchdog_timeout * 1e3:.0f} ms")

    # ------------------------------------------------------------- commands
    def reset(self, rng: np.random.Generator) -> Measurement:
        """Clear a past fault, send every piston to rest and wait for it, then measure."""
        bus, _ = self._require_connected()
        with self._lock:
            # Disarm first: waiting for rest is not a stalled caller (the pistons are commanded).
            self._active = False
            self.fault, self.fault_time = None, None
            rest = np.zeros(self.n_cylinders)
            try:
                bus.set_targets(self.calibration.counts(rest))
                deadline = time.monotonic() + 10.0
                while True:
                    fb = self.calibration.position(np.array([bus.feedback(i) for i in range(self.n_cylinders)]))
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
            self._alive = self.watchdog_clock()
            # The watchdog is armed by the first command, not here: between reset and the first
            # step the pistons hold at rest, and the caller may still be loading (JIT, a policy).
            self.time = 0.0
        return self._measure(first=True)

    def set_piston_targets(self, targets: ArrayLike) -> np.ndarray:
        """Clamp, rate-limit, pressure-limit and send; returns the targets actually sent (m)."""
        bus, _ = self._require_connected()
        targets = np.asarray(targets, dtype=float)
        if targets.shape != (self.n_cylinders,) or not np.all(np.isfinite(targets)):
            self._fail(f"invalid piston targets {targets!r}")
        if self.fault is not None:
            raise RigFault(f"rig is in its safe state ({self.fault}); reset() first")
        x = np.clip(targets, 0.0, self.max_position)
        x = np.clip(x, self._sent - self.max_step, self._sent + self.max_step)
        with self._lock:
            try:
                bus.set_targets(self.calibration.counts(x))
            except JrkError as err:
                self._fail(f"serial failure sending targets: {err}", err)
            self._sent = x
            self._alive = self.watchdog_clock()
            if not self._active:  # the first command of an episode arms the watchdog
                self._active = True
                self._deadline = time.monotonic()
        return x.copy()

    def advance(self) -> Measurement:
        self._require_connected()
        if self.fault is not None:
            raise RigFault(f"rig is in its safe state ({self.fault}); reset() first")
        self._in_step = True  # waiting for the period boundary is part of the step
        try:
            self._deadline += self.control_period
            wait = self._deadline - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            else:
                self.overruns += 1
                self._deadline = time.monotonic()  # start the next period now
            self.time += self.control_period
            return self._measure()
        except RigFault:
            raise
        except Exception as err:
            self._fail(f"{type(err).__name__}: {err}", err)
        finally:
            self._in_step = False
            self._alive = self.watchdog_clock()

    # ------------------------------------------------------------- measuring
    def _measure(self, first: bool = False) -> Measurement:
        bus, markers = self._require_connected()
        started = time.monotonic()
        flagged = [(self._flag_cursor + k) % self.n_cylinders for k in range(self.flag_reads_per_step)]
        self._flag_cursor = (self._flag_cursor + self.flag_reads_per_step) % self.n_cylinders
        try:
            counts, halting = bus.sweep(range(self.n_cylinders), flagged)
            for i, value in enumerate(counts):
                if value > jrk.TARGET_MAX:
                    raise JrkReplyError(f"jrk {self.calibration.devices[i]}: impossible feedback {value}")
            for i, flags in zip(flagged, halting, strict=True):
                if int(flags) & _FLAGS_THAT_STOP:
                    # A stop is confirmed by a second read: one reply alone could be a stray
                    # (a late feedback reply reads as plausible flags: both fit in 13 bits).
                    again = bus.error_flags_halting(i)
                    if int(again) & _FLAGS_THAT_STOP:
                        self._fail(f"jrk {self.calibration.devices[i]} error flags: {again!r}")
                    self.unconfirmed_flags += 1
        except JrkError as err:
            self._fail(f"serial: {err}", err)
        serial_time = time.monotonic() - started
        feedback = self.calibration.position(np.array(counts))
        jump = np.max(np.abs(feedback - self._feedback))
        # A speed limit: an overrun period (a loaded host, a line that had to settle) allows a longer move;
        # the reads span from the last sweep's start to this one's end.
        periods = max(1.0, (started + serial_time - self._feedback_time) / self.control_period)
        if not first and jump > self.max_feedback_jump * periods:
            self._fail(f"implausible feedback jump of {jump * 1e3:.1f} mm in {periods:.1f} period(s)")
        self._feedback, self._feedback_time = feedback, started
        frame = self._first_frame(markers) if first else markers.latest(timeout=0.0)
        # Mocap and control both run near 20 Hz without a common clock: wait a little
        # for a frame newer than the last one; a repeat is fine while it is fresh.
        wait_until = time.monotonic() + self.control_period / 2
        while frame is not None and frame.seq <= self._last_frame and time.monotonic() < wait_until:
            time.sleep(0.001)
            frame = markers.latest(timeout=0.0)
        now = time.monotonic()
        if frame is None or now - frame.received > self.marker_timeout:
            age = "none" if frame is None else f"{(now - frame.received) * 1e3:.0f} ms old"
            self._fail(f"stale marker data (newest frame: {age}, limit {self.marker_timeout * 1e3:.0f} ms)")
        assert frame is not None  # _fail raised otherwise
        if frame.seq <= self._last_frame:
            self.repeated_frames += 1
        if frame.markers.shape != (self.n_segments + 1, 2):
            self._fail(f"marker frame holds {frame.markers.shape[0]} markers, expected {self.n_segments + 1}")
        self._last_frame = frame.seq
        self._alive = self.watchdog_clock()
        return Measurement(
            time=self.time,
            markers=self.calibration.to_arm(frame.markers),
            piston_positions=feedback,
            piston_targets=self._sent.copy(),
            extras={
                "overruns": self.overruns,
                "repeated_frames": self.repeated_frames,
                "serial_time_s": serial_time,
                "io_time_s": time.monotonic() - started,
                "marker_frame": frame.frame,
            },
        )

    def _first_frame(self, markers: MarkerSource) -> MarkerFrame | None:
        """At reset: the newest frame once it is fresh, waiting up to ``reset_marker_wait``."""
        deadline = time.monotonic() + self.config.reset_marker_wait
        frame = markers.latest(timeout=self.config.reset_marker_wait)
        while (frame is None or time.monotonic() - frame.received > self.marker_timeout) and (
            time.monotonic() < deadline
        ):
            time.sleep(0.002)
            frame = markers.latest(timeout=0.0)
        return frame

    # ------------------------------------------------------------- lifetime
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.safe("closed")
        self._watchdog_stop.set()
        _SIGINT.discard(self)
        if self._bus is not None:
            self._bus.close()
        if self._markers is not None:
            self._markers.close()

    def __enter__(self) -> RigBackend:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


class _SigintGuard:
    """One process-wide SIGINT handler for every connected rig: Ctrl-C puts each of them in its safe
    state, then does what the handler before it did. It holds the backends weakly (a handler is a
    global: it would keep them alive) and is uninstalled when the last one closes, so closing one
    of two rigs leaves the other guarded. A rig that connects while another handler holds SIGINT
    installs it again, in front of that one."""

    def __init__(self) -> None:
        self._backends: weakref.WeakSet[RigBackend] = weakref.WeakSet()
        self._replaced: list[Any] = []  # the handlers ours went in front of, oldest first; [] = not installed
        self._depth = 0

    def add(self, backend: RigBackend) -> None:
        self._backends.add(backend)
        # Installed once is not enough: a handler set since (the caller's own) may have taken SIGINT over.
        if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) != self._handle:
            self._replaced.append(signal.signal(signal.SIGINT, self._handle))

    def discard(self, backend: RigBackend) -> None:
        self._backends.discard(backend)
        if self._replaced and not self._backends and threading.current_thread() is threading.main_thread():
            if signal.getsignal(signal.SIGINT) == self._handle:  # someone else's handler since: keep it
                signal.signal(signal.SIGINT, self._replaced[-1])
            self._replaced = []

    def _handle(self, signum, frame) -> None:
        for backend in list(self._backends):
            backend.safe("SIGINT")
        # A handler that calls the one it replaced (ours) gets the one before it: no loop.
        depth = self._depth
        previous = self._replaced[-1 - depth] if depth < len(self._replaced) else None
        if not callable(previous):
            raise KeyboardInterrupt
        self._depth += 1
        try:
            previous(signum, frame)
        finally:
            self._depth = depth


_SIGINT = _SigintGuard()


def _watch(ref: weakref.ReferenceType[RigBackend], stop: threading.Event, interval: float) -> None:
    """The watchdog thread: checks the backend while it exists and is not closed."""
    while not stop.wait(interval):
        backend = ref()
        if backend is None:
            return
        backend._check_watchdog()
        del backend  # no strong reference between checks


def __getattr__(name: str) -> object:
    from softarm_gym import _compat  # make_rig_env moved to envs/

    return _compat.moved_name(__name__, name)
