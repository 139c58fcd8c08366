"""A bridge from the motion-capture systems labs already run to the rig's marker stream.

``softarm-gym mocap-bridge`` reads frames through `motioncapture <https://pypi.org/project/motioncapture/>`_
(libmotioncapture: one interface to Vicon, OptiTrack, Qualisys, VRPN, NOKOV, Motion Analysis and
FZMotion; the ``mocap`` extra) and sends each as one datagram of the rig's own marker format
(:func:`~softarm_gym.hardware.markers.pack_frame`) to the :class:`~softarm_gym.hardware.markers.UdpMarkerSource`
of the rig backend. So the rig applies the same checks to a bridged stream as to any other: the
sender allowlist, the frame counter (a restarted bridge starts over and is followed after
``resync_after`` agreeing frames), plausibility, and the staleness of the newest frame.

Each of the arm's n+1 markers is tracked as a rigid body of its own (one marker each, base first),
named on the command line; a body the system does not report in a frame is a lost marker (NaN).
Positions are libmotioncapture's, in metres; two of their axes span the arm's plane (``--plane``).

    softarm-gym mocap-bridge --system vicon --host 192.168.10.2 --allow-host 192.168.10.2 \\
        --markers base m1 m2 m3 m4 m5 tip                       # -> 127.0.0.1:9870

The mocap host is an IP address literal (a host name is whatever the resolver says); one beyond
loopback must also be named with ``--allow-host``, and the marker stream goes to loopback unless
``--to`` names another address and ``--allow-send`` allows it (docs/security.md).
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from softarm_gym._cli import command_parser
from softarm_gym.hardware.markers import MAX_MARKERS, ip_literal, pack_frame

__all__ = ["SYSTEMS", "PLANES", "BridgeSettings", "MocapBridge", "main"]

SYSTEMS = ("vicon", "optitrack", "optitrack_closed_source", "qualisys", "vrpn", "nokov", "motionanalysis", "fzmotion",
           "mock")  # fmt: skip
"""libmotioncapture's system names; ``mock`` is its own test backend (fixed rigid bodies, no network)."""
PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
"""The two mocap axes that span the arm's plane."""


@dataclass(frozen=True)
class BridgeSettings:
    """What the bridge reads and where it sends it; checked on construction."""

    system: str
    markers: tuple[str, ...]
    """The rigid bodies that are the arm's markers, base first."""
    host: str | None = None
    """The mocap system's address (``hostname`` in libmotioncapture's configuration; none for ``mock``)."""
    allowed_hosts: tuple[str, ...] = ()
    """Mocap addresses beyond loopback that may be used."""
    plane: str = "xy"
    send_to: tuple[str, int] = ("127.0.0.1", 9870)
    allowed_send: tuple[str, ...] = ()
    """Marker-stream addresses beyond loopback that may be sent to."""
    options: dict[str, str] = field(default_factory=dict)
    """Further libmotioncapture configuration (``{"rigid_bodies": ...}`` for the mock)."""

    def __post_init__(self) -> None:
        if self.system not in SYSTEMS:
            raise ValueError(f"--system must be one of {list(SYSTEMS)}, got {self.system!r}")
        if not 1 <= len(self.markers) <= MAX_MARKERS or len(set(self.markers)) != len(self.markers):
            raise ValueError(f"--markers must name 1..{MAX_MARKERS} distinct rigid bodies, got {list(self.markers)}")
        if self.plane not in PLANES:
            raise ValueError(f"--plane must be one of {list(PLANES)}, got {self.plane!r}")
        if self.host is None and self.system != "mock":
            raise ValueError(f"--host: the {self.system} system's address is needed")
        if self.host is not None:
            host = ip_literal(self.host.rsplit(":", 1)[0] if self.host.count(":") == 1 else self.host, "--host")
            allowed = {ip_literal(h, "--allow-host") for h in self.allowed_hosts}
            if not host.is_loopback and host not in allowed:
                raise ValueError(f"--host {self.host} is beyond this machine: name it with --allow-host too")
        target = ip_literal(self.send_to[0], "--to")
        if not target.is_loopback and target not in {ip_literal(h, "--allow-send") for h in self.allowed_send}:
            raise ValueError(f"--to {self.send_to[0]} is beyond this machine: name it with --allow-send too")


class MocapBridge:
    """Reads frames from a motion-capture system and sends them as marker datagrams (module docstring).
    ``clock``: the sender's timestamp of each frame."""

    def __init__(self, settings: BridgeSettings, clock: Callable[[], float] = time.time) -> None:
        from softarm_gym._extras import require

        require("motioncapture", "mocap")
        import motioncapture

        self.settings = settings
        config = dict(settings.options)
        if settings.host is not None:
            config["hostname"] = settings.host
        try:
            self._system: Any = motioncapture.connect(settings.system, config)
        except RuntimeError as err:  # libmotioncapture's one error type: no system there, a bad setting
            raise ValueError(f"--system {settings.system}: cannot connect ({err})") from None
        self._axes = PLANES[settings.plane]
        self._clock = clock
        family = socket.AF_INET6 if ip_literal(settings.send_to[0], "--to").version == 6 else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self.frames = 0

    @property
    def address(self) -> tuple[str, int]:
        """The bridge's own (ip, port): what a strict ``allowed_senders`` names."""
        return self._sock.getsockname()[:2]

    def markers(self) -> np.ndarray:
        """The newest frame's markers, ``(n + 1, 2)`` m in the arm's plane; NaN for a body not reported."""
        bodies = self._system.rigidBodies
        out = np.full((len(self.settings.markers), 2), np.nan)
        for i, name in enumerate(self.settings.markers):
            body = bodies.get(name)
            if body is not None:
                position = np.asarray(body.position, dtype=float)
                out[i] = position[list(self._axes)]
        return out

    def step(self) -> np.ndarray:
        """Wait for the next mocap frame and send it; returns its markers."""
        self._system.waitForNextFrame()
        xy = self.markers()
        self._sock.sendto(pack_frame(self.frames, self._clock(), xy), self.settings.send_to)
        self.frames += 1
        return xy

    def run(self, frames: int | None = None) -> None:
        """Bridge ``frames`` more frames (None: until interrupted)."""
        end = None if frames is None else self.frames + frames
        while end is None or self.frames < end:
            self.step()

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> MocapBridge:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _options(pairs: Sequence[str]) -> dict[str, str]:
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--option expects KEY=VALUE, got {pair!r}")
        out[key] = value
    return out


def main(argv: list[str] | None = None) -> None:
    p = command_parser("softarm-gym mocap-bridge", __doc__)
    p.add_argument("--system", required=True, choices=SYSTEMS, help="the motion-capture system (libmotioncapture)")
    p.add_argument("--host", default=None, help="its IP address (VRPN: ip:port)")
    p.add_argument("--allow-host", action="append", default=[], help="allow a mocap address beyond loopback")
    p.add_argument("--markers", nargs="+", required=True, help="the rigid bodies that are the markers, base first")
    p.add_argument("--plane", choices=sorted(PLANES), default="xy", help="the mocap axes of the arm's plane")
    p.add_argument("--to", default="127.0.0.1:9870", help="host:port of the rig's marker stream")
    p.add_argument("--allow-send", action="append", default=[], help="allow a --to address beyond loopback")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE", help="more libmotioncapture settings")
    p.add_argument("--frames", type=int, default=None, help="stop after this many frames (default: run until ^C)")
    args = p.parse_args(argv)
    host, _, port = args.to.rpartition(":")
    if not port.isdigit():
        raise ValueError(f"--to expects host:port, got {args.to!r}")
    settings = BridgeSettings(
        args.system, tuple(args.markers), args.host, tuple(args.allow_host), args.plane, (host, int(port)),
        tuple(args.allow_send), _options(args.option),
    )  # fmt: skip
    with MocapBridge(settings) as bridge:
        print(f"bridging {args.system} ({len(args.markers)} markers) to {args.to}", flush=True)
        bridge.run(args.frames)
    print(f"sent {bridge.frames} frames")


if __name__ == "__main__":
    main()
