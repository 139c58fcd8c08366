"""Measure the rig path on the emulator: serial round trip of a control step, fault-to-safe times,
and how often a doubled or late reply is read as another jrk's.

    python -m softarm_gym.emulation.latency [--steps 200] [--bus-faults 3000 [--sweeps]]

Prints JSON: the serial I/O time of one control step (12 feedback reads and 3
error-flag reads over the pty; median and 99th percentile), with the bus's
read-twice check and without it, measured in the same run; for each injected
fault, the time from the rig detecting it to the last of the 12 emulated jrks
receiving Motor Off; and with ``--bus-faults N``, N feedback reads on a bus
that doubles 15 % of replies (0.5-30 ms later) and delays 15 % (up to 200 ms):
the wrong-device reads with the check and, for contrast, without it (``--sweeps``: read as a control
step reads, in sweeps of 12 feedbacks and 3 error flags, at 2 % doubled and 2 % delayed).
"""

from __future__ import annotations

import json
import time

import numpy as np

from softarm_gym._cli import command_parser
from softarm_gym.emulation.emulator import RigEmulator
from softarm_gym.envs.rig import make_rig_env
from softarm_gym.hardware.markers import UdpMarkerSource


def _rig():
    markers = UdpMarkerSource(("127.0.0.1", 0))
    emulator = RigEmulator(marker_address=markers.bound_address).start()
    return emulator, make_rig_env("SoftArm-Reach-v0", emulator.port, markers, emulator.true_calibration)


def step_io(steps: int, verify: bool = True) -> dict:
    emulator, env = _rig()
    try:
        env.unwrapped.backend._bus.verify = verify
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


def bus_faults(reads: int, verify: bool = True, seed: int = 0, sweeps: bool = False, prob: float = 0.15) -> dict:
    """``reads`` feedback reads (the jrks in turn, pistons at rest) on a bus that doubles ``prob`` of the replies
    and delays ``prob``; ``sweeps``: read as control steps do, 12 feedbacks and 3 error flags per
    :meth:`JrkBus.sweep` (at 15 % nearly every sweep of 27 replies is disturbed: measure it at 2 %)."""
    from softarm_gym.hardware.bus import JrkBus, JrkError

    emulator = RigEmulator(marker_address=("127.0.0.1", 9), seed=seed).start()
    f = emulator.faults
    f.duplicate_reply_prob, f.delayed_reply_prob, f.max_reply_delay = prob, prob, 0.2
    bus = JrkBus(emulator.port, emulator.devices, timeout=0.02, verify=verify)
    truth = emulator.feedback_counts()  # motors off at rest: each jrk's value is its own
    n = len(emulator.devices)
    wrong = failed = 0
    start = time.perf_counter()
    try:
        for k in range(0, reads, n if sweeps else 1):
            try:
                if sweeps:
                    values, _ = bus.sweep(range(n), [(k // n * 3 + j) % n for j in range(3)])
                    wrong += int(np.sum(np.abs(np.array(values) - truth) > 1))
                else:
                    wrong += abs(bus.feedback(k % n) - int(truth[k % n])) > 1
            except JrkError:
                failed += n if sweeps else 1
    finally:
        bus.close()
        emulator.stop()
    return {
        "reads": reads, "wrong_device": wrong, "failed_reads": failed, "voided_pairs": bus.disagreements,
        "resweeps": bus.resweeps, "wall_s": round(time.perf_counter() - start, 1),
    }  # fmt: skip


def main(argv=None) -> None:
    p = command_parser("python -m softarm_gym.emulation.latency", __doc__)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--bus-faults", type=int, default=0, metavar="N", help="N reads on a doubling, delaying bus")
    p.add_argument("--sweeps", action="store_true", help="--bus-faults reads in control-step sweeps")
    args = p.parse_args(argv)
    report: dict = {
        "control_step": step_io(args.steps),
        "control_step_without_read_twice": step_io(args.steps, verify=False),
        "fault_to_safe": fault_to_safe(),
    }
    if args.bus_faults:
        prob = 0.02 if args.sweeps else 0.15
        report["bus_faults"] = bus_faults(args.bus_faults, sweeps=args.sweeps, prob=prob)
        report["bus_faults_without_read_twice"] = bus_faults(min(args.bus_faults, 300), False, 0, args.sweeps, prob)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
