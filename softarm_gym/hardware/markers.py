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
(binding beyond loopback requires naming them), and rejects, with a count per
reason in ``rejected``, datagrams from elsewhere, oversize or malformed ones,
non-finite or implausible coordinates (NaN alone means "not seen"), and frame
counters that do not follow on. A bridge that restarts (its counter starts
over) or a stray counter far ahead is followed once ``resync_after``
consecutive frames agree on the new count.
"""

from __future__ import annotations

import abc
import math
import socket
import struct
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


class UdpMarkerSource(MarkerSource):
    """Frames from UDP datagrams on ``address`` (host, port), by default loopback port 9870.

    ``allowed_senders``: the host addresses datagrams are taken from (default: the
    loopback addresses, and then only a loopback ``address`` is allowed; to listen on
    another interface name the mocap bridge's address). ``max_gap``: how far ahead of
    the last frame a counter may jump and still follow on (frames lost in between).
    """

    def __init__(
        self,
        address: tuple[str, int] = ("127.0.0.1", 9870),
        allowed_senders: tuple[str, ...] | None = None,
        resync_after: int = 5,
        max_gap: int = 100,
    ) -> None:
        host = address[0]
        loopback = host in ("127.0.0.1", "localhost", "::1") or host.startswith("127.")
        if allowed_senders is None:
            if not loopback:
                raise ValueError(
                    f"listening on {host!r} reaches beyond this machine: name the mocap bridge "
                    "in allowed_senders (docs/security.md)"
                )
            allowed_senders = ("127.0.0.1",)
        self.address = address
        self.allowed_senders = frozenset(allowed_senders)
        self.resync_after, self.max_gap = int(resync_after), int(max_gap)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(address)
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self._latest: MarkerFrame | None = None
        self._candidate: list[MarkerFrame] = []
        self._seq = 0
        self.rejected: dict[str, int] = {}
        """Rejected datagrams per reason: ``sender``, ``oversize``, ``malformed``, ``non_finite``,
        ``implausible``, ``counter`` (a counter that does not follow on, while no resync took it)."""
        self.resyncs = 0

    @property
    def bound_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def _reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def _drain(self) -> None:
        while True:
            try:
                data, sender = self._sock.recvfrom(MAX_DATAGRAM + 1)
            except (BlockingIOError, InterruptedError):
                return
            if sender[0] not in self.allowed_senders:
                self._reject("sender")
                continue
            try:
                frame = unpack_frame(data, time.monotonic())
            except MarkerFormatError as err:
                self._reject(err.reason)
                continue
            self._accept(frame)

    def _accept(self, frame: MarkerFrame) -> None:
        last = self._latest
        if last is None or 0 < frame.frame - last.frame <= self.max_gap:
            self._take(frame)
            self._candidate.clear()
            return
        # A counter that went down (a restarted bridge) or far ahead: follow it only once
        # resync_after consecutive frames agree on it.
        if self._candidate and frame.frame == self._candidate[-1].frame + 1:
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
