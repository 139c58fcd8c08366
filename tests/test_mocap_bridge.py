"""The mocap bridge against libmotioncapture's own test backend, over loopback, into the rig's marker source."""

import subprocess
import sys

import numpy as np
import pytest

from softarm_gym.hardware.markers import UdpMarkerSource
from softarm_gym.hardware.mocap_bridge import BridgeSettings, MocapBridge

# three markers of the arm as rigid bodies in a 3-D mocap frame (m); "m1" is not reported (occluded)
BODIES = "base(0.10,0.50,0.20,1,0,0,0);m2(0.12,0.50,0.25,1,0,0,0);far(20,0,0,1,0,0,0)"


def bridge_to(source, markers=("base", "m1", "m2"), bodies=BODIES, plane="xz"):
    settings = BridgeSettings(
        "mock", tuple(markers), plane=plane, send_to=source.bound_address,
        options={"rate": "200", "rigid_bodies": bodies},
    )  # fmt: skip
    return MocapBridge(settings)


def frames(source, count):
    """The next ``count`` frames the source accepts (each bridged datagram is on loopback at once)."""
    seen = []
    for _ in range(count * 50):
        frame = source.latest(0.05)
        if frame is not None and (not seen or frame.seq != seen[-1].seq):
            seen.append(frame)
        if len(seen) == count:
            break
    return seen


def test_bridged_frames_arrive_as_the_rigs_markers_in_the_arms_plane():
    source = UdpMarkerSource(("127.0.0.1", 0))
    try:
        with bridge_to(source) as bridge:
            xy = bridge.step()
            frame = frames(source, 1)[0]
            np.testing.assert_allclose(frame.markers[0], [0.10, 0.20], atol=1e-6)  # x and z of "base"
            assert np.isnan(frame.markers[1]).all()  # the occluded body is a lost marker
            np.testing.assert_allclose(frame.markers[2], [0.12, 0.25], atol=1e-6)
            np.testing.assert_array_equal(np.isnan(xy), np.isnan(frame.markers))
            bridge.run(4)
            assert [f.frame for f in frames(source, 1)] == [4] and source.rejected_total == 0
    finally:
        source.close()


def test_the_marker_sources_checks_hold_for_a_bridged_stream():
    source = UdpMarkerSource(("127.0.0.1", 0), resync_after=2)
    try:
        with bridge_to(source) as bridge:
            bridge.run(5)
            last = frames(source, 1)[0]
        # a restarted bridge counts from 0 again: followed once two frames agree on the new count
        with bridge_to(source) as restarted:
            restarted.run(3)
            assert frames(source, 1)[0].frame == 2 and source.resyncs == 1
        # no new frame: the newest one keeps its arrival time, so the rig's marker timeout sees it age
        newest = source.latest(0.0)
        assert newest.received == source.latest(0.0).received and newest.seq == last.seq + 2
        # an implausible body (20 m from the mocap origin) is refused like any datagram
        with bridge_to(source, markers=("base", "far"), plane="xy") as far:
            far.step()
            source.latest(0.05)
        assert source.rejected.get("implausible") == 1
    finally:
        source.close()
    strict = UdpMarkerSource(("127.0.0.1", 0), allowed_senders=(("127.0.0.1", 9),))
    try:
        with bridge_to(strict) as other:  # not the sender the allowlist names
            other.step()
            strict.latest(0.05)
        assert strict.latest(0.0) is None and strict.rejected == {"sender": 1}
    finally:
        strict.close()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"system": "nope"}, "--system must be one of"),
        ({"system": "vicon"}, "--host: the vicon system's address is needed"),
        ({"system": "vicon", "host": "mocap.lab"}, "host names are not resolved"),
        ({"system": "vicon", "host": "192.0.2.7"}, "--host 192.0.2.7 is beyond this machine"),
        ({"send_to": ("192.0.2.8", 9870)}, "--to 192.0.2.8 is beyond this machine"),
        ({"markers": ("a", "a")}, "distinct rigid bodies"),
        ({"plane": "xw"}, "--plane must be one of"),
    ],
)
def test_bad_bridge_settings_are_refused_naming_the_option(kwargs, message):
    given = {"system": "mock", "markers": ("a", "b"), **kwargs}
    with pytest.raises(ValueError, match=message):
        BridgeSettings(**given)
    allowed = BridgeSettings("vicon", ("a",), host="192.0.2.7", allowed_hosts=("192.0.2.7",))
    assert allowed.host == "192.0.2.7"  # named beyond loopback: allowed


def test_the_bridge_command_sends_its_frames(tmp_path):
    source = UdpMarkerSource(("127.0.0.1", 0))
    try:
        host, port = source.bound_address
        proc = subprocess.run(
            [sys.executable, "-m", "softarm_gym", "mocap-bridge", "--system", "mock", "--markers", "base", "m2",
             "--plane", "xz", "--option", f"rigid_bodies={BODIES}", "--frames", "3", "--to", f"{host}:{port}"],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert proc.returncode == 0 and "sent 3 frames" in proc.stdout, proc.stderr[-2000:]
        frame = source.latest(1.0)
        assert frame.frame == 2 and frame.markers.shape == (2, 2) and source.rejected_total == 0
        bad = subprocess.run(
            [sys.executable, "-m", "softarm_gym", "mocap-bridge", "--system", "vicon", "--host", "192.0.2.7",
             "--markers", "a"], capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert bad.returncode == 2 and "--host 192.0.2.7 is beyond this machine" in bad.stderr
    finally:
        source.close()
