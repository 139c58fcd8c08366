"""Twelve jrk motor controllers on one serial line (pyserial), Pololu protocol with device numbers.

Every failure is a :class:`JrkError` subclass with a clear message: no reply
(:class:`JrkTimeout`), a short or malformed reply (:class:`JrkReplyError`),
error flags set (:class:`JrkFlagsError`), or the port gone (:class:`JrkPortError`).
Reads are retried ``retries`` times. The jrk protocol carries no request ids,
so a reply can only be matched to its request by time, and time alone is not
enough: a reply that a device sends twice, or late, lands in the read of the
next request and looks like an answer from the wrong jrk (a swapped feedback is
off by about a millimetre, too little for any plausibility check). So:

* every position read asks twice (``verify``): the answers must agree within what
  a piston can move between them (``max_rate``, plus 2 counts) and no stray
  byte may come before, between or right after them; otherwise the attempt is
  void, the line is settled (flushed until it stays quiet for ``guard_time``)
  and the read retried. Flag reads are asked once (reading clears latched
  errors on the jrk), and a read on its own waits ``quiet_time`` for a stray
  (``noisy_quiet_time`` while the line has been noisy in the last 0.5 s);
* :meth:`ActuatorBus.sweep` reads a period's feedbacks and flags as one unit:
  every reply the bus did not consume arrives later as a stray byte, so a sweep
  during which any stray appeared (or that one shows up in ``quiet_time`` after
  it) is read again after the line settles; a pair asked again with no stray in
  sight (``suspects``: a moving arm makes them) is not one;
* an answer that repeats another jrk's reply of the last ``_RECENT_S`` (on a noisy line,
  or in a pair that differs) has the shape of a doubled reply and is asked
  again at once. Two jrks of one arm can read the same count, though: a read
  whose every retry was suspect with no stray in sight gets one fresh round
  after the line settles (a settled line holds no doubled reply of an earlier
  answer, so the answers it remembers are forgotten).

A stale reply is taken only if it repeats itself at the right two moments and
the replies it displaced never arrive. ``strays`` counts the stray bytes and
void pairs, ``resweeps`` the sweeps read again. Reading twice doubles the
serial time of a period (docs/hardware.md gives the figures). Values are
checked per variable (a position or target above 4095 is refused).
Every byte written is kept in ``sent`` (the command actually sent).
"""

from __future__ import annotations

import abc
import math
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


class _Suspect(JrkReplyError):
    """Two answers with no stray byte in sight that still do not settle it: they differ by more than a
    piston moves between them, or one repeats another jrk's recent reply. Asked again at once."""


WRITE_TIMEOUT = 0.25
"""s: how long one write may take before the line counts as stuck. Longer than a reply's timeout: pyserial
measures it in wall time around the write, so a host thread descheduled for a moment spends it."""

_POSITIONS = (jrk.GET_FEEDBACK, jrk.GET_SCALED_FEEDBACK, jrk.GET_TARGET)
_RECENT_S = 0.3
"""s: how long a reply may come back doubled or late (doubles seen up to 30 ms, delays up to 200 ms)."""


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

    def sweep(self, feedback: Sequence[int], flags: Sequence[int]) -> tuple[list[int], list[jrk.ErrorFlags]]:
        """One period's reads: the feedback of controllers ``feedback`` and the error flags of
        ``flags``. A bus that can tell a sweep was disturbed reads it again (:class:`JrkBus`)."""
        return [self.feedback(i) for i in feedback], [self.error_flags_halting(i) for i in flags]


class JrkBus(ActuatorBus):
    """A serial line with several jrks (device numbers ``devices``)."""

    def __init__(
        self,
        port: str,
        devices: list[int],
        baudrate: int = 115200,
        timeout: float = 0.02,
        retries: int = 3,
        crc: bool = False,
        guard_time: float | None = None,
        verify: bool = True,
        max_rate: float = 4000.0,
        quiet_time: float = 0.002,
        noisy_quiet_time: float = 0.035,
        write_timeout: float = WRITE_TIMEOUT,
    ) -> None:
        import serial

        self.devices = list(devices)
        self.crc = crc
        self.retries = retries
        self.verify = verify
        """Ask twice and require agreement (the default; off only to measure what it costs)."""
        self.max_rate = float(max_rate)
        """counts/s a position can change (50 mm/s at 80 counts/mm; the paper's cylinders reach about 36):
        two answers may differ by what it moves between them, up to 10 ms apart, plus 2 counts of noise."""
        self.quiet_time = float(quiet_time)
        """s: how long after a read or sweep a reply it displaced may still arrive."""
        self.noisy_quiet_time = float(noisy_quiet_time)
        """s: the same while the line is noisy (a stray in the last 0.5 s): a doubled reply comes up to 30 ms late."""
        self._noisy_until = 0.0
        self._ask_times: deque[float] = deque(maxlen=64)
        self._doubtful = False  # an answer since the last quiet check was a slow copy of another jrk's reply
        self._recent: deque[tuple[float, int, bytes]] = deque(maxlen=64)
        """(time, device, reply) of the answers read in the last ``_RECENT_S``: a doubled reply is a copy of one."""
        self.disagreements = 0
        """Read attempts voided because the two answers differed or a stray byte came with them."""
        self.suspects = 0
        """Of those, the ones asked again at once with no stray in sight (answers farther apart than motion
        allows, or a copy of another jrk's reply): a moving piston makes them too, so they void no sweep."""
        self.resweeps = 0
        """Sweeps read again because a stray byte appeared during or right after them."""
        self.echoes = 0
        """Bytes thrown away as copies of the answer just read (a jrk that sent it twice)."""
        self.fresh_rounds = 0
        """Reads whose every attempt was suspect with no stray in sight, asked again after the line settled."""
        self.guard_time = max(3 * timeout, 0.25) if guard_time is None else float(guard_time)
        """After a failed attempt the line must stay quiet this long before it is trusted again, s
        (late replies land in it; a USB-serial adapter has been seen to hold one for 200 ms)."""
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
            self._port = serial.serial_for_url(port, baudrate=baudrate, timeout=timeout, write_timeout=write_timeout)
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

    def _settle_line(self, rounds: int = 4) -> None:
        """After a failed attempt: let late replies arrive and throw them away, until a guard
        time passes with nothing on the line (at most ``rounds`` guard times)."""
        for _ in range(rounds):
            self._flush()
            time.sleep(self.guard_time)
            if not self._port.in_waiting:
                self._recent.clear()  # quiet for a guard time: no doubled or late reply of an earlier answer is left
                break
        self._flush()

    def _ask(self, request: bytes, length: int, device: int, command: int) -> bytes | JrkError:
        """One request and its reply, or the error that says why there is none; a stray byte
        waiting before the request is counted (``discarded``) and voids nothing by itself."""
        self._flush()
        self._write(request)
        reply = self._port.read(length)
        if len(reply) == length:
            return reply
        if not reply:
            return JrkTimeout(f"jrk {device} did not answer command {command:#04x}")
        return JrkReplyError(f"jrk {device}: short reply {reply.hex()} to command {command:#04x}")

    def _attempt(self, request: bytes, device: int, command: int) -> bytes | JrkError:
        """One verified read: two answers that agree, with no stray byte before, between or after."""
        length = jrk.REPLY_LENGTH[command]
        strays = self.discarded
        asked = time.monotonic()
        first = self._ask(request, length, device, command)
        first_at = time.monotonic()
        if isinstance(first, JrkError) or not self.verify or command not in _POSITIONS:
            return first  # flag reads clear latched errors on the jrk: a second one may rightly differ
        second = self._ask(request, length, device, command)
        if isinstance(second, JrkError):
            return second
        slowest = max(first_at - asked, time.monotonic() - first_at)
        slow = slowest > max(0.002, 3 * self._typical_ask())
        self._ask_times.append(slowest)
        apart = abs(jrk.decode_u16(second) - jrk.decode_u16(first))
        # Capped: a long gap between the answers is what a late reply makes, not leave to differ more
        # (10 ms: what a loaded host stretches an honest pair to; a stale copy is caught below anyway).
        allowed = 2 + math.ceil(self.max_rate * min(time.monotonic() - first_at, 0.01))
        if self.discarded != strays or self._port.in_waiting:
            self.disagreements += 1
            return JrkReplyError(
                f"jrk {device}: stray bytes came with the answers to command {command:#04x} (a late or doubled reply)"
            )
        if apart > allowed:
            self.disagreements += 1
            self.suspects += 1
            return _Suspect(
                f"jrk {device}: answers {first.hex()} and {second.hex()} to command {command:#04x} disagree"
            )
        # A copy of another jrk's reply is asked again when the pair differs or the line is noisy (a copy that
        # persists gets a fresh round: see _read); doubtful (the quiet check waits 0.3 s for the late replies a copy
        # leaves behind) when identical and slow; and fine when identical on a prompt, quiet line.
        noisy = time.monotonic() < self._noisy_until
        if (apart or slow or noisy) and self._echoes_another(device, first, second):
            if not (apart or noisy):
                self._doubtful = True
            else:
                self.disagreements += 1
                self.suspects += 1
                return _Suspect(f"jrk {device}: an answer to {command:#04x} repeats another jrk's recent reply")
        self._remember(device, first)
        self._remember(device, second)
        return second  # the newer of two that agree

    def _typical_ask(self) -> float:
        """s: the median time of the last verified pairs' slower answer (1 ms before there are any)."""
        return float(np.median(self._ask_times)) if self._ask_times else 0.001

    def _remember(self, device: int, reply: bytes) -> None:
        self._recent.append((time.monotonic(), device, reply))

    def _echoes_another(self, device: int, *answers: bytes) -> bool:
        """Two answers that differ a little, one of them a byte copy of another jrk's reply of the last
        ``_RECENT_S``: the shape of a doubled reply filling the slot of a late one."""
        since = time.monotonic() - _RECENT_S
        return any(t >= since and d != device and r in answers for t, d, r in self._recent)

    @property
    def strays(self) -> int:
        """Stray bytes and void pairs so far: any increase means the line carried a reply nobody asked for."""
        return self.discarded + self.disagreements

    @property
    def _noise(self) -> int:
        """Stray bytes, and pairs voided by one: what a displaced reply leaves, where a suspect pair alone need
        not (two jrks of a moving arm pass each other's counts; a displaced chain ends in a stray all the same)."""
        return self.discarded + self.disagreements - self.suspects

    def _wait_quiet(self, strays_before: int, own: tuple[bytes, ...] = (), doubt: bool = True) -> bool:
        """Wait for a displaced reply to show; True if the line stayed quiet (and nothing stray came
        meanwhile). Copies of ``own`` (this read's answers, sent twice by the jrk) are thrown away as harmless.
        After a doubtful answer (a slow copy of another jrk's reply) the wait is the whole ``_RECENT_S``."""
        now = time.monotonic()
        wait = self.noisy_quiet_time if now < self._noisy_until else self.quiet_time
        time.sleep(_RECENT_S if self._doubtful and doubt else wait)
        self._doubtful = False
        quiet = self._noise == strays_before and not self._port.in_waiting
        if not quiet and own and self._noise == strays_before:
            data = self._port.read(self._port.in_waiting)
            pieces = [data[k : k + 2] for k in range(0, len(data), 2)]
            quiet = len(data) % 2 == 0 and all(piece in own for piece in pieces)
            self.echoes += len(data) if quiet else 0
            self.discarded += 0 if quiet else len(data)
        if not quiet:
            self._noisy_until = time.monotonic() + 0.5
        return quiet

    def sweep(self, feedback: Sequence[int], flags: Sequence[int]) -> tuple[list[int], list[jrk.ErrorFlags]]:
        last: JrkError | None = None
        with self._lock:
            for attempt in range(self.retries + 1):
                if attempt:
                    self.resweeps += 1
                    self._settle_line()
                before = self._noise
                values = [self._read(i, jrk.GET_FEEDBACK, quiet=False) for i in feedback]
                halting = [jrk.ErrorFlags(self._read(i, jrk.GET_ERROR_FLAGS_HALTING, quiet=False)) for i in flags]
                # a reply this sweep displaced would land now; a doubtful copy is left to this check (a 0.3 s
                # wait inside the control period would stretch it)
                if self._wait_quiet(before, doubt=False):
                    return values, halting
                last = JrkReplyError("stray replies on the line during every sweep (a late or doubled reply)")
        assert last is not None
        raise last

    def _read(self, index: int, command: int, quiet: bool = True) -> int:
        """One verified value; ``quiet``: also wait ``quiet_time`` for a reply the pair displaced
        (a read on its own; a sweep checks once for all its reads)."""
        import serial

        device = self.devices[index]
        request = jrk.read_command(command, device, self.crc)
        with self._lock:
            try:
                value = self._attempts(request, device, command, quiet)
                if isinstance(value, _Suspect):
                    # Every retry suspect, nothing stray in sight: two jrks of a moving arm at one count, or a fast
                    # piston. A settled line holds no doubled reply of an earlier answer (and forgets them): again.
                    self.fresh_rounds += 1
                    self._settle_line()
                    value = self._attempts(request, device, command, quiet)
            except (serial.SerialException, OSError) as err:
                raise JrkPortError(f"serial port {self.port_name!r} failed: {err}") from err
        if isinstance(value, JrkError):
            raise value
        return value

    def _attempts(self, request: bytes, device: int, command: int, quiet: bool) -> int | JrkError:
        """Up to ``retries + 1`` verified attempts: the value, or the last attempt's error."""
        last: JrkError = JrkTimeout(f"jrk {device} was not asked")
        troubled = False  # an attempt failed for a reason other than motion: replies may still be on their way
        for attempt in range(self.retries + 1):
            if attempt:
                self.retried += 1
            before = self._noise
            reply = self._attempt(request, device, command)
            own = tuple(r for _, d, r in list(self._recent)[-2:] if d == device)
            if quiet and self.verify and not isinstance(reply, JrkError) and not self._wait_quiet(before, own):
                self.disagreements += 1
                reply = JrkReplyError(f"jrk {device}: a stray reply came with the answer to {command:#04x}")
            if isinstance(reply, _Suspect) and not self._port.in_waiting:
                last = reply  # no stray in sight (motion, or a copy without its late original): ask again now
                continue
            if isinstance(reply, JrkError):
                self._noisy_until = time.monotonic() + 0.5
                last, troubled = reply, True
                self._settle_line()
                continue
            if troubled:  # replies to the failed attempts may still be on their way
                self._settle_line()
            return _plausible(device, command, jrk.decode_u16(reply))
        return last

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
