"""Test-wide setup: headless rendering must be chosen before mujoco is first imported; the
emulated rig fixture shared by the hardware and robustness tests."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("SOFTARM_GYM_PROGRESS", "0")  # progress bars are for people; test logs stay short
# Ray starts its workers at nice 15: beside other load the leaderboard and sweep tests' cells starved (38 min+)
os.environ.setdefault("RAY_worker_niceness", "0")

import pytest


@pytest.fixture
def rig():
    """A running rig emulator and the marker source its frames go to (loopback)."""
    from softarm_gym.emulation.emulator import RigEmulator
    from softarm_gym.hardware.markers import UdpMarkerSource

    from _rig import close_rig_envs

    markers = UdpMarkerSource(("127.0.0.1", 0))
    emulator = RigEmulator(marker_address=markers.bound_address).start()
    yield emulator, markers
    close_rig_envs()  # a test that failed before its env.close() leaves no rig (nor its SIGINT guard) open
    emulator.stop()
