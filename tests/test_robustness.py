"""Rig robustness and input validation: one test per finding of the hostile-user review
(issue 14; the pickle findings are in test_security.py), and fuzz tests of the two parsers
that read bytes from elsewhere."""

import gc
import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import textwrap
import time

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from softarm_gym.backend import Backend, Measurement
from softarm_gym.envs.rig import make_rig_env
from softarm_gym.envs.vector import WorkerError
from softarm_gym.hardware import Calibration, RigFault, jrk
from softarm_gym.hardware.bus import JrkError, _plausible
from softarm_gym.hardware.markers import (
    MAX_COORDINATE,
    MAX_MARKERS,
    MarkerFormatError,
    UdpMarkerSource,
    pack_frame,
    unpack_frame,
)

from _rig import ManualClock, make_env, rig_bus


def rest_steps(env, n):
    obs, info = env.reset(seed=0)
    for _ in range(n):
        obs, reward, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        if terminated:
            return info, True
    return info, False


def send(address, payload, source=("127.0.0.1", 0)):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(source)
        s.sendto(payload, address)


STRAIGHT = np.stack([np.zeros(7), 0.033 * np.arange(7)], 1)


# 2. ------------------------------------------------------------- marker input
def test_marker_input_binds_loopback_and_takes_only_allowed_senders():
    source = UdpMarkerSource(("127.0.0.1", 0))
    assert source.bound_address[0] == "127.0.0.1"
    with pytest.raises(ValueError, match="allowed_senders"):
        UdpMarkerSource(("0.0.0.0", 0))
    send(source.bound_address, pack_frame(1, 0.0, STRAIGHT), source=("127.0.0.2", 0))  # another host
    assert source.latest(timeout=0.2) is None and source.rejected == {"sender": 1}
    send(source.bound_address, pack_frame(1, 0.0, STRAIGHT))
    assert source.latest(timeout=1.0).frame == 1
    source.close()
    assert UdpMarkerSource.__init__.__defaults__[0] == ("127.0.0.1", 9870)


def test_marker_input_rejects_bad_frames_with_counts():
    source = UdpMarkerSource(("127.0.0.1", 0))
    bad = STRAIGHT.copy()
    send(source.bound_address, b"x" * 5000)  # oversize
    send(source.bound_address, b"SAMK" + bytes(3))  # malformed
    bad[3] = [np.inf, 0.0]
    send(source.bound_address, pack_frame(1, 0.0, bad))  # non-finite
    bad[3] = [50.0, 0.0]
    send(source.bound_address, pack_frame(2, 0.0, bad))  # implausible
    send(source.bound_address, pack_frame(3, 0.0, STRAIGHT))
    frame = source.latest(timeout=1.0)
    deadline = time.monotonic() + 1.0
    while sum(source.rejected.values()) < 4 and time.monotonic() < deadline:
        source.latest(0.0)
    assert frame is not None and frame.frame == 3
    assert source.rejected == {"oversize": 1, "malformed": 1, "non_finite": 1, "implausible": 1}
    source.close()


def test_a_stray_huge_counter_and_a_junk_flood_do_not_stop_the_rig(rig):
    emulator, markers = rig
    env = make_env(emulator, markers)
    env.reset(seed=0)
    send(markers.bound_address, pack_frame(0xFFFFFFFF, 0.0, STRAIGHT))
    for _ in range(200):
        send(markers.bound_address, os.urandom(40))
    info, terminated = rest_steps(env, 20)
    assert not terminated, info
    assert markers.rejected.get("counter", 0) >= 1 and markers.rejected.get("malformed", 0) >= 100
    env.close()


# 3. ------------------------------------------------------------- bridge restart
def test_a_restarted_marker_bridge_is_followed_and_the_rig_resets(rig):
    emulator, markers = rig
    env = make_env(emulator, markers)
    rest_steps(env, 5)
    emulator.frame = 0  # the bridge restarts: its counter starts over
    info, terminated = rest_steps(env, 10)  # reset() works and the rig runs on the new counter
    assert not terminated, info
    assert markers.resyncs == 1 and info["marker_frame"] < 40
    env.close()


# 4. ------------------------------------------------------------- bus framing
# delay and drop run 38-50 s each (the bus waits out its timeouts): slow, to keep the default suite in budget;
# test_hardening's doubled-and-late test covers a late reply by default
_SLOW = pytest.mark.slow


@pytest.mark.parametrize("fault", [pytest.param("delay", marks=_SLOW), pytest.param("drop", marks=_SLOW), "duplicate"])
def test_a_late_lost_or_doubled_reply_is_never_read_as_another_jrks(rig, fault):
    emulator, _ = rig
    if fault == "delay":
        emulator.faults.reply_delay = 0.05  # beyond the 20 ms timeout
    elif fault == "drop":
        emulator.faults.drop_reply_prob = 0.3
    else:
        emulator.faults.duplicate_reply_prob = 1.0
    # 20 ms: the delayed replies come too late for it; otherwise a timeout a loaded machine cannot trip
    bus = rig_bus(emulator, timeout=0.02) if fault == "delay" else rig_bus(emulator)
    answered = 0
    for _sweep in range(2):
        for i in range(len(emulator.devices)):
            truth = emulator.feedback_counts()[i]  # the pistons rest: every jrk's value is its own rest count
            try:
                value = bus.feedback(i)
            except JrkError:
                continue
            answered += 1
            assert abs(value - truth) <= 1, (emulator.devices[i], value, truth)
    bus.close()
    if fault == "duplicate":
        assert answered == 24 and bus.discarded > 0


def test_error_flags_must_be_confirmed_and_values_plausible():
    with pytest.raises(JrkError, match="impossible"):
        _plausible(11, jrk.GET_FEEDBACK, 4096)
    with pytest.raises(JrkError, match="undefined"):
        _plausible(11, jrk.GET_ERROR_FLAGS_HALTING, 1 << 14)
    assert _plausible(11, jrk.GET_FEEDBACK, 4095) == 4095


# 5. ------------------------------------------------------------- first reset in a fresh process
def test_the_first_reset_in_a_fresh_process_does_not_trip_the_watchdog(rig, tmp_path):
    emulator, markers = rig
    address = markers.bound_address
    markers.close()  # the child process takes the marker port
    cal = tmp_path / "rig.json"
    emulator.true_calibration.save(cal)
    code = textwrap.dedent(f"""
        import numpy as np
        from softarm_gym.envs.rig import make_rig_env
        # a watchdog of 2 s: a loaded machine's hiccup stays below it, a JIT compile after
        # reset (10-15 s on a cold cache) would not, were the watchdog armed by reset
        env = make_rig_env("SoftArm-Reach-v0", {emulator.port!r}, {tuple(address)!r}, {str(cal)!r},
                           watchdog=2.0, marker_timeout=2.5, serial_timeout=0.2)
        env.reset(seed=0)
        for _ in range(5):
            _, _, terminated, _, info = env.step(np.zeros(6, np.float32))
            assert not terminated, info
        env.close()
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


def test_reset_loads_the_kernels_a_step_runs_after_its_command():
    """A kernel's first call compiles it (seconds, after an install) or loads it. On the rig the watchdog runs
    from the first command: a kernel first called after it (the estimator's, in measure) tripped it on a cold
    cache. In a fresh process, reset must leave nothing of that part of the step to load."""
    code = textwrap.dedent("""
        import gymnasium as gym, numpy as np, softarm_gym
        from softarm_gym import arrays
        from softarm_gym.control import loops
        kernels = [loops._integrity_kernel, loops._fused_kernel, loops._chained_curvatures, arrays.concatenate_clipped]
        env = gym.make("SoftArm-Reach-v0")
        env.reset(seed=0)
        after_reset = [list(k.signatures) for k in kernels]
        env.step(np.zeros(6, np.float32))
        assert after_reset[1], after_reset  # the estimator's kernel loaded by reset (the one it calls: cached or not)
        assert [list(k.signatures) for k in kernels] == after_reset  # and the step loaded no more of them
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


# 6. ------------------------------------------------------------- faults inside step end the episode
def test_watchdog_and_safe_state_faults_end_the_episode_instead_of_raising(rig):
    emulator, markers = rig
    clock = ManualClock()
    env = make_env(emulator, markers, watchdog_clock=clock)
    env.reset(seed=0)
    env.step(np.zeros(6, np.float32))  # armed
    clock.advance(0.5)  # nobody steps: the watchdog stops the rig
    env.unwrapped.backend._check_watchdog()
    _, reward, terminated, _, info = env.step(np.zeros(6, np.float32))
    assert terminated and "watchdog" in info["fault"] and reward < 0
    _, _, terminated, _, info = env.step(np.zeros(6, np.float32))  # still in the safe state
    assert terminated and "safe state" in info["fault"]
    info, terminated = rest_steps(env, 3)  # reset clears it
    assert not terminated
    env.close()


# 7. ------------------------------------------------------------- non-finite measurements
class _CoincidentMarkers(Backend):
    """Every marker at the base: Alg. 1 divides by a zero chord."""

    n_segments, segment_length, base_angle, stroke, control_period = 6, 0.033, math.pi / 2, 0.05, 0.05

    def __init__(self) -> None:
        self.stopped: list[str] = []
        self.t = 0.0

    def _m(self) -> Measurement:
        return Measurement(self.t, np.zeros((7, 2)), np.zeros(12), np.zeros(12))

    def reset(self, rng):
        self.t = 0.0
        return Measurement(0.0, STRAIGHT.copy(), np.zeros(12), np.zeros(12))

    def set_piston_targets(self, targets):
        return np.asarray(targets, dtype=float)

    def advance(self):
        self.t += self.control_period
        return self._m()

    def safe_stop(self, reason: str) -> None:
        self.stopped.append(reason)


def test_non_finite_measurements_are_a_fault_never_a_nan_observation():
    backend = _CoincidentMarkers()
    env = gym.make("SoftArm-Reach-v0", backend=backend)
    env.reset(seed=0)
    for _ in range(20):
        obs, reward, terminated, _, info = env.step(np.zeros(6, np.float32))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)
        if terminated:
            break
    assert terminated and "non-finite" in info["fault"] and backend.stopped


# 8. ------------------------------------------------------------- lifetime
def test_a_dropped_rig_env_is_collected_and_releases_its_port_and_socket(rig):
    emulator, markers = rig
    address = markers.bound_address  # where the emulator sends: the env binds it itself
    markers.close()
    env = make_env(emulator, address)
    env.reset(seed=0)
    env.step(np.zeros(6, np.float32))
    import weakref

    ref = weakref.ref(env.unwrapped.backend)
    del env
    gc.collect()
    assert ref() is None
    UdpMarkerSource(address).close()  # the marker port is free again
    # The emulator reads the pty on its own thread: wait for it to have seen the Motor Offs.
    deadline = time.monotonic() + 5.0
    while not emulator.motors_off().all() and time.monotonic() < deadline:
        time.sleep(0.005)
    assert emulator.motors_off().all()


def test_a_failed_make_rig_env_releases_its_port_and_socket(rig):
    emulator, markers = rig
    address = markers.bound_address
    markers.close()
    with pytest.raises(ValueError):
        make_rig_env("SoftArm-Reach-v0", emulator.port, address, emulator.true_calibration, randomize=2.0)
    gc.collect()
    UdpMarkerSource(address).close()
    with make_rig_env("SoftArm-Reach-v0", emulator.port, address, emulator.true_calibration).unwrapped.backend:
        pass  # the backend is a context manager


# 9. ------------------------------------------------------------- calibration files
@pytest.mark.parametrize(
    "field, value",
    [
        ("counts_at_rest", [float("nan")] + [100.0] * 11),
        ("stroke_mm", -50.0),
        ("stroke_mm", float("nan")),
        ("mocap_to_arm", {"angle": float("nan"), "offset": [0.0, 0.0]}),
        ("devices", [11.0, *list(range(12, 23))]),
        ("counts_per_mm", [0.0] * 12),
        ("crc", "yes"),
        ("mocap_to_arm", {"angle": 0.0}),
    ],
)
def test_a_bad_calibration_file_names_its_field(tmp_path, field, value):
    data = {"devices": list(range(11, 23)), "counts_at_rest": [100.0] * 12, "counts_per_mm": [78.0] * 12, field: value}
    path = tmp_path / "rig.json"
    path.write_text(json.dumps(data).replace("NaN", "NaN"))
    with pytest.raises(ValueError, match=field.split(".")[0]):
        Calibration.load(path)


# 10. ------------------------------------------------------------ vector env workers
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_a_dead_or_stalled_vector_worker_is_named_and_the_rest_shut_down(sig):
    envs = gym.make_vec("SoftArm-Reach-v0", num_envs=4, workers=2)
    envs.reset(seed=0)
    envs.unwrapped.worker_timeout = 3.0  # after the start: under load, workers take longer than that to start
    worker = envs.unwrapped._processes[0]
    os.kill(worker.pid, sig)
    with pytest.raises(WorkerError, match=f"worker 0 \\(pid {worker.pid}\\)"):
        for _ in range(3):
            envs.step(envs.action_space.sample())
    assert not any(p.is_alive() for p in envs.unwrapped._processes)
    envs.close()


# 11. ------------------------------------------------------------ validation at make and step
@pytest.mark.parametrize(
    "kwargs",
    [
        {"reward_pos_weight": float("nan")},
        {"privileged_obs": "no"},
        {"width": 0},
        {"width": 10_000},
        {"height": 12.5},
        {"divergence_penalty": -1.0},
        {"control_period": float("nan")},
        {"randomize": 1.5},
        {"target": (5.0, 5.0, 0.0)},
        {"point": (9, 0.01)},
        {"sample_range": -1.0},
        {"integrity": "x"},
        {"params": 3},  # a path is a parameter file (tests/test_sysid.py)
        {"realism_ranges": "x"},
    ],
)
def test_bad_make_kwargs_fail_at_make_time(kwargs):
    with pytest.raises((ValueError, TypeError)):
        gym.make("SoftArm-Reach-v0", **kwargs)


def test_bad_step_and_reset_input():
    env = gym.make("SoftArm-Reach-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="real numbers"):
        env.step(np.zeros(6, np.complex128))
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"goal": (0.1, 0.1, 0.0)})
    with pytest.raises(ValueError, match="finite"):
        env.reset(options={"target": (0.1, np.nan, 0.0)})
    with pytest.raises(TypeError, match="num_envs must be an int"):
        gym.make_vec("SoftArm-Reach-v0", num_envs=1.5)


# 12. ------------------------------------------------------------ output paths
@pytest.mark.parametrize(
    "command", [["-m", "softarm_gym", "benchmark", "--quick"], ["baselines/compare.py", "--quick"]]
)
def test_a_bad_output_path_fails_before_the_run(tmp_path, command):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    out = subprocess.run(
        [sys.executable, *command, "--out", str(blocker / "results")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=os.path.dirname(os.path.dirname(__file__)),
    )
    assert out.returncode != 0 and "results: cannot write" in out.stderr + out.stdout
    assert "running" not in out.stdout  # nothing ran


# 14. ------------------------------------------------------------ no timing decides a test
def test_no_test_asserts_a_wall_clock_figure():
    import ast
    import pathlib

    # wall-clock figures (a modelled latency in frames, e.g. RigInstance.latency, is physics, not timing)
    timing = (
        "overrun",
        "elapsed",
        "perf_counter",
        "monotonic",
        "process_time",
        "time.time",
        "wall_time",
        "serial_time",
        "io_time",
        "latency_s",
    )
    found = []
    for path in sorted(pathlib.Path(__file__).parent.glob("test_*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Assert):
                text = ast.unparse(node.test).lower()
                found += [f"{path.name}:{node.lineno}: {text}" for word in timing if word in text]
    assert found == [], (
        "timing figures belong in benchmarks (softarm_gym.evaluation.speed, hardware.latency), not tests"
    )


# 13. ------------------------------------------------------------ emulator CRC resync
def test_in_crc_mode_a_command_byte_in_the_crc_slot_starts_the_next_command():
    parser = jrk.CommandParser(crc=True)
    items = list(parser.feed(jrk.set_target(2000, 11, crc=False) + jrk.set_target(1000, 12, crc=True)))
    assert isinstance(items[0], jrk.ProtocolError) and "CRC missing" in str(items[0])
    assert [(c.device, c.target) for c in items[1:]] == [(12, 1000)]


# ------------------------------------------------------------------ fuzzing the parsers
@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=700))
def test_fuzz_marker_datagrams_decode_or_are_refused(data):
    try:
        frame = unpack_frame(data, 0.0)
    except MarkerFormatError as err:
        assert err.reason in {"oversize", "malformed", "non_finite", "implausible"}
        return
    seen = ~np.isnan(frame.markers)
    assert frame.markers.shape[0] <= MAX_MARKERS and np.all(np.abs(frame.markers[seen]) <= MAX_COORDINATE)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0xFFFFFFFF), st.lists(st.tuples(st.floats(width=32), st.floats(width=32)), max_size=80))
def test_fuzz_marker_frames_with_any_numbers(counter, xy):
    data = struct.pack("<4sIdB", b"SAMK", counter, 0.0, len(xy) % 256) + np.asarray(xy, "<f4").tobytes()
    try:
        frame = unpack_frame(data, 0.0)
    except MarkerFormatError:
        return
    assert frame.frame == counter and np.all(np.isfinite(frame.markers) | np.isnan(frame.markers))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=4), st.sampled_from(jrk.READ_COMMANDS))
def test_fuzz_bus_replies_decode_to_a_plausible_value_or_are_refused(reply, command):
    try:
        value = _plausible(11, command, jrk.decode_u16(reply))
    except (jrk.ProtocolError, JrkError):
        return
    assert (
        0
        <= value
        <= (jrk.TARGET_MAX if command in (jrk.GET_FEEDBACK, jrk.GET_SCALED_FEEDBACK, jrk.GET_TARGET) else (1 << 13) - 1)
    )


def test_rig_fault_is_a_backend_fault():
    from softarm_gym.backend import BackendFault

    assert issubclass(RigFault, BackendFault)
