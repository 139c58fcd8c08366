"""Rig emulator: 12 jrk motor controllers on a pseudo-terminal plus a mocap stream, backed by the simulator.

    python -m softarm_gym.emulation.emulator --markers 127.0.0.1:9870 --write-calibration rig.json
    softarm-gym rig-emulator ...            (the same)

It prints the serial port path (a pty) and the marker address, then runs in
real time until Ctrl-C. Each emulated jrk answers the original jrk protocol
(compact and Pololu protocol with its device number, optional CRC-7, reply
latency), keeps error flags, and drives one simulated cylinder: its target
and feedback are in counts, ``counts = rest + gain * x_mm`` per actuator
(slightly different for each, like real potentiometers), and Motor Off
leaves the piston unpowered. The simulated markers go out over UDP at 20 Hz
in the mocap frame (rotated and shifted from the arm frame).

``rig_instance=`` (``--realism rig`` on the command line: a rig instance drawn
with ``--seed``) runs rig-grade physics: friction, hysteresis, channel gains,
marker offsets and misregistration (docs/realism.md).

Fault injection (``Faults``): dropped, corrupted, delayed and doubled replies
(sent by their own thread at their due time, so a late or doubled reply lands
while later requests are answered, as on a real bus), a device that stops
answering (it still obeys commands: a dead TX line), marker dropouts or a
stopped marker stream, and a rig that loses motor power (every
jrk raises No Power and stops). Every byte in and out is logged with its time
(``log``), and every decoded command too (``commands``).
"""

from __future__ import annotations

import heapq
import itertools
import math
import os
import select
import signal
import socket
import threading
import time
import tty
from dataclasses import dataclass, field, replace

import numpy as np

from softarm_gym._cli import command_parser
from softarm_gym.hardware import jrk
from softarm_gym.hardware.calibration import Calibration
from softarm_gym.hardware.markers import pack_frame
from softarm_gym.params import SensorParams, SystemParams
from softarm_gym.realism import RigInstance, draw_instance

__all__ = ["Faults", "RigEmulator", "main"]


@dataclass
class Faults:
    """What goes wrong on the emulated rig (change fields while it runs)."""

    drop_reply_prob: float = 0.0
    """Probability that a reply byte is not sent."""
    corrupt_reply_prob: float = 0.0
    """Probability that a reply's high byte gets its top bits set (an impossible > 4095 value)."""
    reply_delay: float = 0.0
    """Extra delay before each reply, s."""
    delayed_reply_prob: float = 0.0
    """Probability that a reply is held back a further uniform(0, ``max_reply_delay``] s."""
    max_reply_delay: float = 0.2
    duplicate_reply_prob: float = 0.0
    """Probability that a reply is sent a second time, uniform(``min_duplicate_delay``, ``duplicate_delay``) s later."""
    duplicate_delay: float = 0.03
    min_duplicate_delay: float = 0.0005
    mute_devices: set = field(default_factory=set)
    """Device numbers that stop answering (they still obey commands)."""
    marker_dropout_prob: float = 0.0
    """Extra probability of a marker missing in a frame."""
    markers_stopped: bool = False
    """No more marker frames are sent."""
    power_lost: bool = False
    """Motor power gone: every jrk reports No Power and drives nothing."""


class RigEmulator:
    """The emulated rig. ``start()`` opens the pty and starts the serial and physics threads."""

    def __init__(
        self,
        devices: list[int] | None = None,
        marker_address: tuple[str, int] = ("127.0.0.1", 9870),
        crc: bool = False,
        latency: float = 3e-4,
        seed: int = 0,
        params: SystemParams | None = None,
        faults: Faults | None = None,
        rig_instance: RigInstance | None = None,
    ) -> None:
        self.devices = list(devices or range(11, 23))
        self.crc = crc
        self.latency = latency
        self.faults = faults or Faults()
        self.marker_address = marker_address
        rng = np.random.default_rng(seed)
        # Hidden truths the calibration routine has to find.
        self.counts_at_rest = rng.uniform(60, 160, len(self.devices))
        self.counts_per_mm = rng.uniform(74.0, 79.0, len(self.devices))
        self.mocap_angle = float(rng.uniform(-0.5, 0.5))
        self.mocap_offset = rng.uniform(-0.3, 0.3, 2)
        self._rng = rng
        from softarm_gym.physics.sim import SimBackend  # here: `rig-emulator --help` needs no MuJoCo

        self.backend = SimBackend(
            params or SystemParams(sensor=SensorParams()), control_period=0.01, rig_model=rig_instance is not None
        )
        if rig_instance is not None:
            # Rig-grade physics and marker placement; the latency is the real stream's, not a modelled one.
            self.backend.apply_instance(replace(rig_instance, latency=0))
        self.backend.set_motors_enabled(np.zeros(2 * self.backend.n_segments, bool))
        self.backend.advance()  # compile / load the drive kernel before real time starts
        self.backend.reset(np.random.default_rng(seed + 1))
        rest = self.backend.drive.position.copy()
        self._tick = (rest, rest, time.monotonic())  # (position at the tick's start, at its end, when it ended)
        n = len(self.devices)
        self.targets: list[int | None] = [None] * n  # None: motor off
        self.flags = [int(jrk.ErrorFlags.AWAITING_COMMAND)] * n
        self.occurred = [0] * n
        self.motor_off_at: list[float | None] = [time.monotonic()] * n
        self.log: list[tuple[float, str, bytes]] = []
        self.commands: list[tuple[float, int | None, jrk.Command]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._outbox: list[tuple[float, int, bytes]] = []  # (due time, order, bytes): replies in flight
        self._outbox_ready = threading.Condition()
        self._order = itertools.count()
        self.frame = 0
        self.marker_sender: tuple[str, int] | None = None
        """The (host, port) marker frames are sent from, once started (name it in ``allowed_senders``)."""

    # ---------------------------------------------------------- truth
    @property
    def true_calibration(self) -> Calibration:
        """What a perfect calibration of this rig would find (for tests and ``--write-calibration``)."""
        a = -self.mocap_angle
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        return Calibration(
            devices=self.devices,
            counts_at_rest=self.counts_at_rest.tolist(),
            counts_per_mm=self.counts_per_mm.tolist(),
            stroke_mm=50.0,
            mocap_to_arm={"angle": a, "offset": (-(R @ self.mocap_offset)).tolist()},
            crc=self.crc,
        )

    def feedback_counts(self) -> np.ndarray:
        """What the jrks read now. The physics runs in 10 ms ticks; a jrk samples its potentiometer at
        1 kHz, so the position it shows moves linearly over a tick's length towards the newest tick's end,
        from where it was shown when that tick came (continuous even when a late thread ticks early)."""
        x_mm = self._shown_position(time.monotonic()) * 1e3
        return np.clip(np.rint(self.counts_at_rest + self.counts_per_mm * x_mm), 0, 4095).astype(int)

    def _shown_position(self, now: float) -> np.ndarray:
        start, end, tick = self._tick
        f = min(max((now - tick) / self.backend.control_period, 0.0), 1.0)
        return start + f * (end - start)

    def motors_off(self) -> np.ndarray:
        return np.array([t is None for t in self.targets])

    # ---------------------------------------------------------- threads
    def start(self) -> RigEmulator:
        self._master, slave = os.openpty()
        tty.setraw(slave)
        self.port = os.ttyname(slave)
        self._slave = slave
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self.marker_sender = self._sock.getsockname()
        for target in (self._serial_loop, self._reply_loop, self._physics_loop):
            t = threading.Thread(target=target, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self) -> None:
        if not self._threads:
            return  # never started
        self._stop.set()
        with self._outbox_ready:
            self._outbox_ready.notify_all()
        for t in self._threads:
            t.join(timeout=2)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._sock.close()

    def __enter__(self) -> RigEmulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _serial_loop(self) -> None:
        parser = jrk.CommandParser(self.crc)
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.01)
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:
                return
            now = time.monotonic()
            self.log.append((now, "in", data))
            for item in parser.feed(data):
                if isinstance(item, jrk.ProtocolError):
                    bit = jrk.ErrorFlags.SERIAL_CRC if "CRC" in str(item) else jrk.ErrorFlags.SERIAL_PROTOCOL
                    with self._lock:
                        for i in range(len(self.devices)):
                            self.occurred[i] |= int(bit)
                    continue
                self._handle(item, now)

    def _handle(self, cmd: jrk.Command, now: float) -> None:
        indices = (
            range(len(self.devices))
            if cmd.device is None
            else ([self.devices.index(cmd.device)] if cmd.device in self.devices else [])
        )
        for i in indices:
            self.commands.append((now, self.devices[i], cmd))
            with self._lock:
                if cmd.target is not None:
                    self.targets[i] = cmd.target
                    self.flags[i] &= ~int(jrk.ErrorFlags.AWAITING_COMMAND)
                elif cmd.command == jrk.MOTOR_OFF:
                    if self.targets[i] is not None or self.motor_off_at[i] is None:
                        self.motor_off_at[i] = now
                    self.targets[i] = None
                    self.flags[i] |= int(jrk.ErrorFlags.AWAITING_COMMAND)
            if cmd.command in jrk.READ_COMMANDS and cmd.device is not None:
                self._reply(i, cmd.command)

    def _reply(self, i: int, command: int) -> None:
        f = self.faults
        if self.devices[i] in f.mute_devices:
            return
        with self._lock:
            if command == jrk.GET_FEEDBACK or command == jrk.GET_SCALED_FEEDBACK:
                value = int(self.feedback_counts()[i])
            elif command == jrk.GET_TARGET:
                value = self.targets[i] or 0
            elif command == jrk.GET_ERROR_FLAGS_HALTING:
                value = self.flags[i] | (int(jrk.ErrorFlags.NO_POWER) if f.power_lost else 0)
            else:
                value, self.occurred[i] = self.occurred[i] | self.flags[i], 0
        raw = bytearray([value & 0xFF, (value >> 8) & 0xFF])
        if self._rng.random() < f.corrupt_reply_prob:
            raw[1] |= 0xF0
        reply = bytes(b for b in raw if self._rng.random() >= f.drop_reply_prob)
        due = time.monotonic() + self.latency + f.reply_delay
        if self._rng.random() < f.delayed_reply_prob:
            due += self._rng.uniform(0.0, f.max_reply_delay)
        self._schedule(due, reply)
        if self._rng.random() < f.duplicate_reply_prob:
            self._schedule(due + self._rng.uniform(f.min_duplicate_delay, f.duplicate_delay), reply)

    def _schedule(self, due: float, data: bytes) -> None:
        with self._outbox_ready:
            heapq.heappush(self._outbox, (due, next(self._order), data))
            self._outbox_ready.notify()

    def _reply_loop(self) -> None:
        """Writes each scheduled reply at its due time (replies in flight overtake nothing but time)."""
        while not self._stop.is_set():
            with self._outbox_ready:
                if not self._outbox:
                    self._outbox_ready.wait(0.05)
                    continue
                wait = self._outbox[0][0] - time.monotonic()
                if wait > 0:
                    self._outbox_ready.wait(wait)
                    continue
                _, _, data = heapq.heappop(self._outbox)
            try:
                os.write(self._master, data)
            except OSError:
                return
            self.log.append((time.monotonic(), "out", data))

    def _physics_loop(self) -> None:
        period = self.backend.control_period
        sub = 0
        next_tick = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                if self.faults.power_lost:
                    for i in range(len(self.targets)):
                        if self.targets[i] is not None:
                            self.motor_off_at[i] = time.monotonic()
                        self.targets[i] = None
                enabled = ~self.motors_off()
                counts = np.array([t if t is not None else 0 for t in self.targets], dtype=float)
                # a target beyond a stop just drives the piston against it
                x = np.clip((counts - self.counts_at_rest) / self.counts_per_mm * 1e-3, 0.0, self.backend.stroke)
            self.backend.set_piston_targets(x)
            self.backend.set_motors_enabled(enabled)
            measurement = self.backend.advance()
            now = time.monotonic()
            self._tick = (self._shown_position(now), self.backend.drive.position.copy(), now)  # one assignment
            sub += 1
            if sub % 5 == 0:
                self._send_markers(measurement.markers)
            next_tick += period
            delay = next_tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_tick = time.monotonic()  # fell behind: do not try to catch up

    def _send_markers(self, arm_markers: np.ndarray) -> None:
        f = self.faults
        if f.markers_stopped:
            return
        a = self.mocap_angle
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        mocap = arm_markers @ R.T + self.mocap_offset
        drop = self._rng.random(len(mocap)) < f.marker_dropout_prob
        mocap[drop] = np.nan
        self.frame += 1
        try:
            self._sock.sendto(pack_frame(self.frame, time.monotonic(), mocap), self.marker_address)
        except OSError:
            pass

    # ---------------------------------------------------------- log queries
    def sent_targets(self) -> list[tuple[float, int | None, int]]:
        """Every Set Target received: (time, device, target counts)."""
        return [(t, d, c.target) for t, d, c in self.commands if c.target is not None]


def main(argv: list[str] | None = None) -> None:
    p = command_parser("softarm-gym rig-emulator", __doc__)
    p.add_argument("--markers", default="127.0.0.1:9870", help="host:port the marker frames are sent to")
    p.add_argument("--crc", action="store_true", help="require CRC-7 on commands")
    p.add_argument("--latency", type=float, default=3e-4, help="reply latency, s")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--realism",
        choices=["ideal", "rig"],
        default="ideal",
        help="rig: rig-grade physics, a rig instance drawn with --seed",
    )
    p.add_argument("--write-calibration", default=None, help="write the emulator's true calibration here")
    args = p.parse_args(argv)
    host, port = args.markers.rsplit(":", 1)
    # SIGTERM stops it as Ctrl-C does (a shell starts a background job with SIGINT ignored); set before the port
    # is printed: whoever reads it may stop the emulator at once
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    instance = draw_instance(np.random.default_rng(args.seed), 1.0) if args.realism == "rig" else None
    emulator = RigEmulator(
        marker_address=(host, int(port)), crc=args.crc, latency=args.latency, seed=args.seed, rig_instance=instance
    )
    try:
        emulator.start()
        if args.write_calibration:
            emulator.true_calibration.save(args.write_calibration)
        print(f"serial port: {emulator.port}", flush=True)
        print(f"markers to: {host}:{port} (UDP)", flush=True)
        print(f"devices: {emulator.devices}" + ("; CRC on" if args.crc else ""), flush=True)
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()


if __name__ == "__main__":
    main()
