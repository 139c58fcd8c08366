"""Marker sources: where the rig backend gets its mocap frames.

The wire format of :class:`UdpMarkerSource` (one datagram per frame, little endian)::

    magic  b"SAMK"   4 bytes
    frame  uint32    frame counter (increments by one per frame)
    time   float64   sender's timestamp, s
    count  uint8     number of markers m
    xy     m x 2 float32, m (mocap frame); NaN = marker not seen

A NatNet (OptiTrack) source can implement the same interface later.

Datagrams are untrusted (docs/security.md). :class:`UdpMarkerSource` binds to
loopback unless told otherwise, takes datagrams only from its allowed senders
(an IP address, or an exact (ip, port); binding beyond loopback requires naming
them), and rejects, with a count per reason in ``rejected``, datagrams from
elsewhere, oversize or malformed ones, non-finite or implausible coordinates
(NaN alone means "not seen"), frames with no marker seen, and frame counters
that do not follow on. A bridge that restarts (its counter starts over) or a
stray counter far ahead is followed once ``resync_after`` consecutive frames
agree on the new count; the counter wraps at 2**32 without a resync. Arrival
times are the kernel's (``SO_TIMESTAMPNS`` where it exists), so a backlog read
late is seen as old, not fresh.
"""

from __future__ import annotations

import abc
import ipaddress
import math
import platform
import socket
import struct
import sys
import time
from dataclasses import dataclass, replace

import numpy as np

__all__ = [
    "MarkerFrame",
    "MarkerSource",
    "UdpMarkerSource",
    "pack_frame",
    "unpack_frame",
    "MarkerFormatError",
    "MAX_MARKERS",
    "MAX_COORDINATE",
    "ip_literal",
]

MAGIC = b"SAMK"
_HEADER = struct.Struct("<4sIdB")
MAX_MARKERS = 64
"""The largest marker count a frame may carry (the arm has 7)."""
MAX_COORDINATE = 10.0
"""m: a marker farther than this from the mocap origin is implausible (no mocap volume is that large)."""
MAX_DATAGRAM = _HEADER.size + 8 * MAX_MARKERS


class MarkerFormatError(ValueError):
    """A datagram that is not a marker frame; ``reason`` is the key it is counted under."""

    def __init__(self, message: str, reason: str = "malformed") -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class MarkerFrame:
    frame: int
    """Sender's frame counter."""
    stamp: float
    """Sender's timestamp, s."""
    received: float
    """Local monotonic time of arrival, s."""
    markers: np.ndarray
    """(m, 2) positions in the mocap frame, m; NaN where not seen."""
    seq: int = 0
    """Local count of accepted frames (increases by one per frame, across sender restarts)."""


def pack_frame(frame: int, stamp: float, markers: np.ndarray) -> bytes:
    markers = np.asarray(markers, dtype="<f4").reshape(-1, 2)
    return _HEADER.pack(MAGIC, frame & 0xFFFFFFFF, stamp, markers.shape[0]) + markers.tobytes()


def unpack_frame(data: bytes, received: float) -> MarkerFrame:
    """Decode one datagram; :class:`MarkerFormatError` (its ``reason`` a short key) for anything but
    a well-formed frame of at most :data:`MAX_MARKERS` finite-or-NaN, plausible coordinates."""
    if len(data) > MAX_DATAGRAM:
        raise MarkerFormatError(f"marker datagram too long ({len(data)} bytes)", "oversize")
    if len(data) < _HEADER.size:
        raise MarkerFormatError(f"marker datagram too short ({len(data)} bytes)", "malformed")
    magic, frame, stamp, count = _HEADER.unpack_from(data)
    if magic != MAGIC or len(data) != _HEADER.size + 8 * count:
        raise MarkerFormatError("not a softarm marker frame (bad magic or length)", "malformed")
    if not math.isfinite(stamp):
        raise MarkerFormatError(f"non-finite timestamp {stamp!r}", "non_finite")
    xy = np.frombuffer(data, dtype="<f4", offset=_HEADER.size).reshape(count, 2).astype(float)
    seen = ~np.isnan(xy)
    if not np.all(np.isfinite(xy[seen])):
        raise MarkerFormatError("infinite marker coordinate", "non_finite")
    if np.any(np.abs(xy[seen]) > MAX_COORDINATE):
        raise MarkerFormatError(f"marker coordinate beyond {MAX_COORDINATE} m", "implausible")
    return MarkerFrame(frame, stamp, received, xy)


class MarkerSource(abc.ABC):
    """Delivers the newest mocap frame."""

    @abc.abstractmethod
    def latest(self, timeout: float) -> MarkerFrame | None:
        """The newest frame received so far (waiting up to ``timeout`` s for a first one), or None."""

    def close(self) -> None:
        pass


Sender = tuple[str, int | None]
"""An allowed sender: an IP address and a port, or None for any port of that address."""


def ip_literal(host: str, what: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address:
    """An IP address literal ("localhost" means 127.0.0.1); host names are refused, not resolved
    (a name is whatever the resolver says it is)."""
    if not isinstance(host, str):
        raise TypeError(f"{what} must be an IP address string, got {type(host).__name__}")
    try:
        return ipaddress.ip_address("127.0.0.1" if host == "localhost" else host)
    except ValueError:
        raise ValueError(f"{what} must be an IP address, got {host!r} (host names are not resolved)") from None


def parse_senders(allowed: object) -> frozenset[Sender]:
    """Validate an allowlist: a list or tuple of IP addresses (any port) and ``(ip, port)`` pairs."""
    if isinstance(allowed, (str, bytes)):
        raise TypeError(
            f"allowed_senders must be a list or tuple of addresses, got the string {allowed!r}: write ({allowed!r},)"
        )
    if not isinstance(allowed, (list, tuple, set, frozenset)):
        raise TypeError(f"allowed_senders must be a list or tuple of addresses, got {type(allowed).__name__}")
    out: set[Sender] = set()
    for entry in allowed:
        if isinstance(entry, str):
            out.add((str(ip_literal(entry, "allowed_senders entry")), None))
            continue
        if not (isinstance(entry, tuple) and len(entry) == 2):
            raise TypeError(f"allowed_senders entry must be an IP address or (ip, port), got {entry!r}")
        host, port = entry
        if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
            raise ValueError(f"allowed_senders entry {entry!r}: port must be an int in 1..65535")
        out.add((str(ip_literal(host, "allowed_senders entry")), port))
    if not out:
        raise ValueError("allowed_senders is empty: every datagram would be dropped")
    return frozenset(out)


# Linux's SO_TIMESTAMPNS (asm-generic value; Python's socket module does not name it). Elsewhere
# arrival is when the datagram is read.
_SO_TIMESTAMPNS = 35 if sys.platform == "linux" and platform.machine() in ("x86_64", "aarch64", "riscv64") else None


def _kernel_timestamps(sock: socket.socket) -> bool:
    """Ask the kernel to stamp each datagram's arrival, so a backlog read late is seen as old."""
    if _SO_TIMESTAMPNS is None:
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return True


class UdpMarkerSource(MarkerSource):
    """Frames from UDP datagrams on ``address`` (host, port), by default loopback port 9870.

    ``address``: an IPv4 or IPv6 address literal (``"::1"`` binds IPv6 loopback).
    ``allowed_senders``: the senders datagrams are taken from, each an IP address (any
    port) or an ``(ip, port)`` pair; name the bridge's (ip, port) to refuse every other
    process on its host. Default: the loopback address of ``address``'s family, any port,
    and then only a loopback ``address`` is allowed (to listen on another interface name
    the mocap bridge). ``resync_after``: consecutive frames that must agree before a counter
    that starts over (a restarted bridge) is followed; at 20 Hz the default 2 takes 100 ms,
    inside the rig's 150 ms marker timeout. ``max_gap``: how far ahead of the last frame a
    counter may jump and still follow on (frames lost in between); the counter wraps at 2**32.
    """

    def __init__(
        self,
        address: tuple[str, int] = ("127.0.0.1", 9870),
        allowed_senders: object = None,
        resync_after: int = 2,
        max_gap: int = 100,
    ) -> None:
        if not (isinstance(address, tuple) and len(address) == 2):
            raise TypeError(f"address must be (host, port), got {address!r}")
        ip = ip_literal(address[0], "the marker address")
        port = address[1]
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port < 65536:
            raise ValueError(f"the marker port must be an int in 0..65535, got {port!r}")
        if allowed_senders is None:
            if not ip.is_loopback:
                raise ValueError(
                    f"listening on {address[0]!r} reaches beyond this machine: name the mocap bridge "
                    "in allowed_senders (docs/security.md)"
                )
            allowed_senders = ("::1",) if ip.version == 6 else ("127.0.0.1",)
        for name, value, low in (("resync_after", resync_after, 1), ("max_gap", max_gap, 1)):
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 10_000:
                raise ValueError(f"{name} must be an int in {low}..10000, got {value!r}")
        self.address = (str(ip), port)
        self.allowed_senders = parse_senders(allowed_senders)
        self.resync_after, self.max_gap = resync_after, max_gap
        self._sock = socket.socket(socket.AF_INET6 if ip.version == 6 else socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(self.address)
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self._stamped = _kernel_timestamps(self._sock)
        self._latest: MarkerFrame | None = None
        self._candidate: list[MarkerFrame] = []
        self._seq = 0
        self.rejected: dict[str, int] = {}
        """Rejected datagrams per reason: ``sender``, ``oversize``, ``malformed``, ``non_finite``,
        ``implausible``, ``empty`` (no marker seen: not a fresh measurement), ``counter`` (a
        counter that does not follow on, while no resync took it)."""
        self.resyncs = 0

    @property
    def bound_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def _reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def _allowed(self, sender: tuple) -> bool:
        try:
            host = str(ipaddress.ip_address(sender[0]))
        except ValueError:
            return False
        return (host, None) in self.allowed_senders or (host, int(sender[1])) in self.allowed_senders

    def _receive(self) -> tuple[bytes, tuple, float]:
        """One datagram, its sender and its arrival time (monotonic clock)."""
        if not self._stamped:
            data, sender = self._sock.recvfrom(MAX_DATAGRAM + 1)
            return data, sender, time.monotonic()
        data, ancillary, _, sender = self._sock.recvmsg(MAX_DATAGRAM + 1, 64)
        now_wall, now = time.time(), time.monotonic()
        for level, kind, payload in ancillary:
            if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(payload) >= 16:
                seconds, nanoseconds = struct.unpack_from("@qq", payload)
                return data, sender, now - max(0.0, now_wall - (seconds + nanoseconds * 1e-9))
        return data, sender, now

    def _drain(self) -> None:
        while True:
            try:
                data, sender, received = self._receive()
            except (BlockingIOError, InterruptedError):
                return
            if not self._allowed(sender):
                self._reject("sender")
                continue
            try:
                frame = unpack_frame(data, received)
            except MarkerFormatError as err:
                self._reject(err.reason)
                continue
            if frame.markers.size and np.isnan(frame.markers).all():
                self._reject("empty")
                continue
            self._accept(frame)

    def _accept(self, frame: MarkerFrame) -> None:
        last = self._latest
        if last is None or 0 < (frame.frame - last.frame) % 2**32 <= self.max_gap:
            self._take(frame)
            self._candidate.clear()
            return
        # A counter that went down (a restarted bridge) or far ahead: follow it only once
        # resync_after consecutive frames agree on it.
        if self._candidate and frame.frame == (self._candidate[-1].frame + 1) % 2**32:
            self._candidate.append(frame)
        else:
            self._candidate = [frame]
        self._reject("counter")
        if len(self._candidate) >= self.resync_after:
            self.resyncs += 1
            self._take(self._candidate[-1])
            self._candidate.clear()

    def _take(self, frame: MarkerFrame) -> None:
        self._seq += 1
        self._latest = replace(frame, seq=self._seq)

    def latest(self, timeout: float) -> MarkerFrame | None:
        deadline = time.monotonic() + timeout
        self._drain()
        while self._latest is None and time.monotonic() < deadline:
            time.sleep(0.001)
            self._drain()
        return self._latest

    def close(self) -> None:
        self._sock.close()
