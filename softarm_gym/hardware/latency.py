"""Measure the rig path on the emulator: serial round trip of a control step, and fault-to-safe times.

    python -m softarm_gym.hardware.latency [--steps 200]

Prints JSON: the serial I/O time of one control step (12 feedback reads and 3
error-flag reads over the pty; median and 99th percentile) and, for each
injected fault, the time from the rig detecting it to the last of the 12
emulated jrks receiving Motor Off.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from softarm_gym.hardware.emulator import RigEmulator
from softarm_gym.hardware.markers import UdpMarkerSource
from softarm_gym.hardware.rig import make_rig_env


def _rig():
    markers = UdpMarkerSource(("127.0.0.1", 0))
    emulator = RigEmulator(marker_address=markers.bound_address).start()
    return emulator, make_rig_env("SoftArm-Reach-v0", emulator.port, markers, emulator.true_calibration)


def step_io(steps: int) -> dict:
    emulator, env = _rig()
    try:
        env.reset(seed=0)
        serial = []
        for _ in range(steps):
            _, _, terminated, _, info = env.step(np.zeros(6, np.float32))
            if terminated:
                raise RuntimeError(info["fault"])
            serial.append(info["serial_time_s"])
        return {
            "serial_ms_median": 1e3 * float(np.median(serial)),
            "serial_ms_p99": 1e3 * float(np.percentile(serial, 99)),
            "overruns": int(info["overruns"]),
            "steps": steps,
        }
    finally:
        env.close()
        emulator.stop()


def fault_to_safe() -> dict:
    out = {}
    for fault in ("mute", "corrupt", "markers", "power", "watchdog"):
        emulator, env = _rig()
        try:
            env.reset(seed=0)
            for _ in range(5):
                env.step(np.zeros(6, np.float32))
            f = emulator.faults
            if fault == "mute":
                f.mute_devices.add(emulator.devices[3])
            elif fault == "corrupt":
                f.corrupt_reply_prob = 1.0
            elif fault == "markers":
                f.markers_stopped = True
            elif fault == "power":
                f.power_lost = True
            if fault == "watchdog":
                time.sleep(0.3)
            else:
                for _ in range(20):
                    if env.step(np.zeros(6, np.float32))[2]:
                        break
            backend = env.unwrapped.backend
            deadline = time.monotonic() + 1.0
            while not emulator.motors_off().all() and time.monotonic() < deadline:
                time.sleep(0.001)
            # negative: the motors were already off when the rig noticed (a power loss stops the jrks)
            out[fault] = {"reason": backend.fault, "ms": 1e3 * (max(emulator.motor_off_at) - backend.fault_time)}
        finally:
            env.close()
            emulator.stop()
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=200)
    args = p.parse_args(argv)
    print(json.dumps({"control_step": step_io(args.steps), "fault_to_safe": fault_to_safe()}, indent=2))


if __name__ == "__main__":
    main()
