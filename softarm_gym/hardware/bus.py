"""Twelve jrk motor controllers on one serial line (pyserial), Pololu protocol with device numbers.

Every failure is a :class:`JrkError` subclass with a clear message: no reply
(:class:`JrkTimeout`), a short or malformed reply (:class:`JrkReplyError`),
error flags set (:class:`JrkFlagsError`), or the port gone (:class:`JrkPortError`).
Reads are retried ``retries`` times. The jrk protocol carries no request ids,
so a reply is matched to its request by time: after any attempt that got no
reply or a short one, the bus waits ``guard_time`` and flushes its input
(before a retry, before giving up, and after a retry that succeeded), so a
late reply to one request is discarded, never read as the answer to another;
``discarded`` counts the bytes thrown away. Values are checked per variable
(a position or target above 4095 is refused).
Every byte written is kept in ``sent`` (the command actually sent).
"""

from __future__ import annotations

import abc
import threading
import time
from collections import deque
from collections.abc import Sequence

import numpy as np

from softarm_gym.hardware import jrk

__all__ = ["JrkError", "JrkTimeout", "JrkReplyError", "JrkFlagsError", "JrkPortError", "ActuatorBus", "JrkBus"]


class JrkError(RuntimeError):
    """A failure talking to the jrks."""


class JrkTimeout(JrkError):
    """A jrk did not answer in time."""


class JrkReplyError(JrkError):
    """A reply of the wrong length or content."""


class JrkFlagsError(JrkError):
    """A jrk reports error flags that stop (or would stop) its motor."""

    def __init__(self, device: int, flags: jrk.ErrorFlags) -> None:
        super().__init__(f"jrk {device} reports errors: {flags!r}")
        self.device, self.flags = device, flags


class JrkPortError(JrkError):
    """The serial port could not be opened or went away."""


def _plausible(device: int, command: int, value: int) -> int:
    """Refuse a value its variable cannot take (positions and targets are 12-bit)."""
    if command in (jrk.GET_FEEDBACK, jrk.GET_SCALED_FEEDBACK, jrk.GET_TARGET) and value > jrk.TARGET_MAX:
        raise JrkReplyError(f"jrk {device}: impossible value {value} for command {command:#04x}")
    if command in (jrk.GET_ERROR_FLAGS_HALTING, jrk.GET_ERROR_FLAGS_OCCURRED) and value >> 13:
        raise JrkReplyError(f"jrk {device}: undefined error bits in {value:#06x}")
    return value


class ActuatorBus(abc.ABC):
    """What the rig backend needs of its actuator bus: one position controller per cylinder,
    addressed by index, with 12-bit targets and feedback. :class:`JrkBus` is the paper's
    (Pololu jrk 21v3 on one serial line); another motor controller is one subclass."""

    @abc.abstractmethod
    def set_targets(self, targets: Sequence[int] | np.ndarray) -> bytes:
        """Every controller's target (counts), in cylinder order, at once."""

    @abc.abstractmethod
    def motor_off_all(self) -> bytes:
        """Every motor off now (the safe state: the pistons stop where they are)."""

    @abc.abstractmethod
    def feedback(self, index: int) -> int:
        """Controller ``index``'s position feedback (counts)."""

    @abc.abstractmethod
    def error_flags_halting(self, index: int) -> jrk.ErrorFlags:
        """Controller ``index``'s error flags that stop its motor."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the line."""


class JrkBus(ActuatorBus):
    """A serial line with several jrks (device numbers ``devices``)."""

    def __init__(
        self,
        port: str,
        devices: list[int],
        baudrate: int = 115200,
        timeout: float = 0.02,
        retries: int = 2,
        crc: bool = False,
        guard_time: float | None = None,
    ) -> None:
        import serial

        self.devices = list(devices)
        self.crc = crc
        self.retries = retries
        self.guard_time = 3 * timeout if guard_time is None else float(guard_time)
        """Wait after a failed attempt before the line is trusted again, s (late replies land in it)."""
        self.discarded = 0
        """Bytes flushed as late or stray replies."""
        self.sent: deque[tuple[float, bytes]] = deque(maxlen=10_000)
        self.retried = 0
        """Reads that needed a retry (a lost or short reply)."""
        # Reentrant: a SIGINT handler (which runs on the main thread, possibly while that thread
        # is inside a write) must still be able to send Motor Off. Handlers run between
        # bytecodes, so its bytes follow the interrupted write's complete packet.
        self._lock = threading.RLock()
        try:
            self._port = serial.serial_for_url(port, baudrate=baudrate, timeout=timeout, write_timeout=timeout)
        except (serial.SerialException, OSError) as err:
            raise JrkPortError(f"cannot open serial port {port!r}: {err}") from err
        self.port_name = port
        # "UART, detect baud rate" mode needs one 0xAA before the first command (0J38 Sec. 4.c).
        self._write(bytes([jrk.POLOLU_START]))

    # --------------------------------------------------------------- writing
    def _write(self, packet: bytes) -> None:
        import serial

        try:
            self._port.write(packet)
            self._port.flush()
        except (serial.SerialException, OSError) as err:
            raise JrkPortError(f"serial port {self.port_name!r} failed: {err}") from err
        self.sent.append((time.monotonic(), packet))

    def set_target(self, index: int, target: int) -> bytes:
        """Set actuator ``index``'s 12-bit target; returns the bytes sent."""
        packet = jrk.set_target(int(target), self.devices[index], self.crc)
        with self._lock:
            self._write(packet)
        return packet

    def set_targets(self, targets: Sequence[int] | np.ndarray) -> bytes:
        """All targets in one write (one packet per device)."""
        packet = b"".join(jrk.set_target(int(t), d, self.crc) for d, t in zip(self.devices, targets, strict=True))
        with self._lock:
            self._write(packet)
        return packet

    def motor_off_all(self) -> bytes:
        """Motor Off to every jrk: one compact-protocol byte (obeyed by all) plus one addressed
        command per device, in one write."""
        packet = jrk.motor_off(None, self.crc) + b"".join(jrk.motor_off(d, self.crc) for d in self.devices)
        with self._lock:
            self._write(packet)
        return packet

    # --------------------------------------------------------------- reading
    def _flush(self) -> None:
        """Throw away whatever is waiting (a stray or late reply)."""
        waiting = self._port.in_waiting
        if waiting:
            self.discarded += waiting
        self._port.reset_input_buffer()

    def _settle_line(self) -> None:
        """After a failed attempt: let late replies arrive, then throw them away."""
        time.sleep(self.guard_time)
        self._flush()

    def _read(self, index: int, command: int) -> int:
        import serial

        device = self.devices[index]
        request = jrk.read_command(command, device, self.crc)
        last: Exception | None = None
        with self._lock:
            try:
                for attempt in range(self.retries + 1):
                    if attempt:
                        self.retried += 1
                    self._flush()
                    self._write(request)
                    reply = self._port.read(jrk.REPLY_LENGTH[command])
                    if len(reply) != jrk.REPLY_LENGTH[command]:
                        last = (
                            JrkTimeout(f"jrk {device} did not answer command {command:#04x}")
                            if not reply
                            else JrkReplyError(f"jrk {device}: short reply {reply.hex()} to command {command:#04x}")
                        )
                        self._settle_line()
                        continue
                    value = jrk.decode_u16(reply)
                    if attempt:  # replies to the failed attempts may still be on their way
                        self._settle_line()
                    return _plausible(device, command, value)
            except (serial.SerialException, OSError) as err:
                raise JrkPortError(f"serial port {self.port_name!r} failed: {err}") from err
        assert last is not None
        raise last

    def feedback(self, index: int) -> int:
        """Raw feedback (0..4095) of actuator ``index``."""
        return self._read(index, jrk.GET_FEEDBACK)

    def scaled_feedback(self, index: int) -> int:
        return self._read(index, jrk.GET_SCALED_FEEDBACK)

    def target(self, index: int) -> int:
        return self._read(index, jrk.GET_TARGET)

    def error_flags_halting(self, index: int) -> jrk.ErrorFlags:
        return jrk.ErrorFlags(self._read(index, jrk.GET_ERROR_FLAGS_HALTING))

    def error_flags_occurred(self, index: int) -> jrk.ErrorFlags:
        return jrk.ErrorFlags(self._read(index, jrk.GET_ERROR_FLAGS_OCCURRED))

    def close(self) -> None:
        try:
            self._port.close()
        except Exception:
            pass
