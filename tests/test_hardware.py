"""Hardware adapter: jrk protocol (Pololu's documented examples, property tests), and the rig
backend over a real pseudo-terminal against the emulator (no mocks of pyserial)."""

import os
import re
import signal
import threading
import time

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from softarm_gym.control.calibration import calibrate as calibrate_arm
from softarm_gym.control.classical import ClassicalPolicy
from softarm_gym.emulation.emulator import RigEmulator
from softarm_gym.evaluation.suite import target_pose
from softarm_gym.hardware import Calibration, RigFault, calibrate_rig, jrk
from softarm_gym.hardware.bus import JrkReplyError, JrkTimeout
from softarm_gym.hardware.markers import MarkerFormatError, UdpMarkerSource, pack_frame, unpack_frame

from _rig import RIG_TEST_SETTINGS, ManualClock, make_env, rig_bus

# ----------------------------------------------------------------- protocol


def test_documented_examples():
    assert jrk.set_target(3229) == bytes([0xDD, 0x64])  # 0J38 Sec. 4.e
    assert jrk.crc7(bytes([0x83, 0x01])) == 0x17  # 0J38 Sec. 4.d
    assert jrk.encode(0x83, bytes([0x01]), crc=True) == bytes([0x83, 0x01, 0x17])
    assert jrk.set_target(3229, device=12) == bytes([0xAA, 12, 0x5D, 0x64])  # 0x40 + low 5 bits
    assert jrk.motor_off() == b"\xff" and jrk.motor_off(3) == bytes([0xAA, 3, 0x7F])
    assert jrk.read_command(jrk.GET_FEEDBACK, 5) == bytes([0xAA, 5, 0x25])
    assert jrk.decode_u16(bytes([0xFE, 0x0F])) == 4094


@pytest.mark.parametrize("crc", [False, True])
@pytest.mark.parametrize("device", [None, 0, 11, 127])
def test_every_command_round_trips(crc, device):
    packets = [jrk.set_target(t, device, crc) for t in (0, 1, 31, 32, 2048, 4095)]
    packets += [jrk.motor_off(device, crc)] + [jrk.read_command(c, device, crc) for c in jrk.READ_COMMANDS]
    decoded = list(jrk.CommandParser(crc).feed(b"".join(packets)))
    assert all(isinstance(c, jrk.Command) for c in decoded) and len(decoded) == len(packets)
    assert [c.target for c in decoded[:6]] == [0, 1, 31, 32, 2048, 4095]
    assert all(c.device == device for c in decoded)
    assert decoded[6].command == jrk.MOTOR_OFF and [c.command for c in decoded[7:]] == list(jrk.READ_COMMANDS)


def test_bad_encodings_raise():
    with pytest.raises(ValueError, match=r"0\.\.4095"):
        jrk.set_target(4096)
    with pytest.raises(ValueError, match="device"):
        jrk.set_target(1, device=200)
    with pytest.raises(jrk.ProtocolError, match="2-byte"):
        jrk.decode_u16(b"\x01")


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=64))
def test_reply_parser_never_returns_a_wrong_value(data):
    if len(data) == 2:
        assert jrk.decode_u16(data) == int.from_bytes(data, "little")
    else:
        with pytest.raises(jrk.ProtocolError):
            jrk.decode_u16(data)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), st.booleans())
def test_command_parser_survives_any_stream(data, crc):
    out = list(jrk.CommandParser(crc).feed(data))  # terminates: every loop consumes bytes
    assert all(isinstance(x, (jrk.Command, jrk.ProtocolError)) for x in out)


def _wrong_commands(targets, where, xor, crc=True):
    """Commands a jrk would read from a stream of set-target packets with one byte corrupted
    that are not among those sent (device 11)."""
    stream = bytearray(b"".join(jrk.set_target(t, 11, crc=crc) for t in targets))
    stream[where % len(stream)] ^= xor
    good = {(11, t) for t in targets}
    return [
        (c.device, c.target)
        for c in jrk.CommandParser(crc=crc).feed(bytes(stream))
        if isinstance(c, jrk.Command) and (c.device, c.target) not in good
    ]


def test_crc_rejects_almost_every_corrupted_stream():
    # CRC-7 cannot reject everything: after a corrupted header the parser (as a jrk) resyncs
    # on the next command byte, and a misframed packet passes a 7-bit CRC 1 time in 128.
    # One such case (found by Hypothesis): the device byte 0x0B ^ 0xD9 = 0xD2 reads as a
    # compact-protocol set-target (every jrk) whose CRC happens to match.
    assert _wrong_commands([260], 1, 217) == [(None, 2194)]
    rng = np.random.default_rng(0)
    trials, bad_streams, addressed = 5000, 0, 0
    for _ in range(trials):
        targets = rng.integers(0, 4096, rng.integers(1, 9)).tolist()
        wrong = _wrong_commands(targets, int(rng.integers(10_000)), int(rng.integers(1, 256)))
        bad_streams += bool(wrong)
        addressed += sum(device is not None for device, _ in wrong)
    # measured: 2 of 5000 (0.04 %), none addressed to a device; without CRC every
    # corrupted data byte is a wrong target.
    assert bad_streams / trials < 0.002 and addressed == 0
    assert all(_wrong_commands([1000, 2000], 3, xor, crc=False) for xor in range(1, 128))


def test_marker_frames_round_trip_and_reject_garbage():
    m = np.array([[0.0, 0.0], [0.01, 0.03], [np.nan, np.nan]])
    f = unpack_frame(pack_frame(7, 1.5, m), received=2.0)
    assert f.frame == 7 and f.stamp == 1.5
    np.testing.assert_allclose(f.markers, m.astype(np.float32), equal_nan=True)
    with pytest.raises(MarkerFormatError):
        unpack_frame(b"JUNK" + bytes(20), 0.0)


def test_calibration_file_round_trip_and_validation(tmp_path):
    cal = Calibration(devices=list(range(12)), counts_at_rest=[100.0] * 12, counts_per_mm=[78.0] * 12)
    cal.save(tmp_path / "rig.json")
    again = Calibration.load(tmp_path / "rig.json")
    np.testing.assert_array_equal(again.counts(np.array([0.0, 0.05] * 6)), cal.counts(np.array([0.0, 0.05] * 6)))
    assert again.counts(np.array([1.0] * 12)).max() == 100 + 78 * 50  # clamped to the stroke
    with pytest.raises(FileNotFoundError):
        Calibration.load(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"bad\.json is not valid JSON"):
        Calibration.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match=r"0\.\.4095"):
        Calibration(devices=list(range(12)), counts_at_rest=[100.0] * 12, counts_per_mm=[90.0] * 12)


# ----------------------------------------------------------------- over the pty


def assert_all_off(emulator):
    """Every actuator got Motor Off and no target after it. How fast is a timing figure, measured by
    ``python -m softarm_gym.emulation.latency`` (docs/hardware.md), never asserted: these machines are shared."""

    def last_motor_off() -> dict:
        return {device: t for t, device, command in list(emulator.commands) if command.command == jrk.MOTOR_OFF}

    deadline = time.monotonic() + 5.0
    while (
        not (emulator.motors_off().all() and set(last_motor_off()) == set(emulator.devices))
        and time.monotonic() < deadline
    ):
        time.sleep(0.005)
    assert emulator.motors_off().all()
    last_off = last_motor_off()
    assert set(last_off) == set(emulator.devices)
    assert not [(t, d) for t, d, _ in emulator.sent_targets() if t > last_off[d]]


def assert_targets_within_stroke(emulator):
    low, high = emulator.true_calibration.count_limits()
    index = {d: i for i, d in enumerate(emulator.devices)}
    for _, device, counts in emulator.sent_targets():
        i = index[device]
        assert low[i] <= counts <= high[i], (device, counts)


def sim_calibration():
    """The emulator's arm is the default simulated arm: calibrate that in simulation (the same
    procedure on the emulator takes 72 s of real time; docs/hardware.md)."""
    return calibrate_arm(gym.make("SoftArm-Reach-v0"))


def run_policy(env, policy, steps):
    obs, info = env.reset(seed=0)
    for i in range(steps):
        action, _ = policy.predict(obs, episode_start=[i == 0])
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            break
    return info, terminated


def test_baseline_reaches_b_on_the_emulated_rig_like_in_simulation(rig):
    emulator, markers = rig
    env = make_env(emulator, markers, target=target_pose("B"))
    cal = sim_calibration()
    info, terminated = run_policy(env, ClassicalPolicy(env, cal), 120)
    assert not terminated, info
    rig_error = np.linalg.norm(emulator.backend.true_marker_positions()[-1] - np.array(target_pose("B"))[:2])
    sim = gym.make("SoftArm-Reach-v0", target=target_pose("B"))
    sim_info, _ = run_policy(sim, ClassicalPolicy(sim, cal), 120)
    assert rig_error <= 2 * max(sim_info["true_pos_error_m"], 1e-3)
    env.close()
    assert_all_off(emulator)
    assert_targets_within_stroke(emulator)


def test_the_emulator_runs_rig_grade_physics_and_the_baseline_sees_it():
    from dataclasses import replace as dc_replace

    from softarm_gym.realism import draw_instance

    instance = dc_replace(draw_instance(np.random.default_rng(5), 1.0), latency=0)
    markers = UdpMarkerSource(("127.0.0.1", 0))
    emulator = RigEmulator(marker_address=markers.bound_address, rig_instance=instance).start()
    try:
        assert emulator.backend.rig_instance.transfer_friction == instance.transfer_friction > 0
        sim = gym.make("SoftArm-Reach-v0", realism="rig", rig_instance=instance, target=target_pose("B"))
        cal = calibrate_arm(sim)  # the instance's own map, calibrated in simulation
        sim_info, _ = run_policy(sim, ClassicalPolicy(sim, cal), 200)
        # rig-grade physics makes the emulator's thread slower to read the pty: on a loaded machine a
        # 20 ms write timeout can expire (a timing figure, not what this test checks)
        env = make_env(emulator, markers, target=target_pose("B"), serial_timeout=0.2)
        info, terminated = run_policy(env, ClassicalPolicy(env, cal), 200)
        assert not terminated, info
        rig_error = np.linalg.norm(emulator.backend.true_marker_positions()[-1] - np.array(target_pose("B"))[:2])
        # The same rig-grade arm behind the serial bus and the UDP stream ends near where the simulated one
        # does, at the 10th second. Where stick-slip leaves it depends on when the commands land, which the
        # real-time emulator does not repeat step for step: the tuned stack ends 1.2 mm from B in simulation and
        # 3-4 mm on the emulated rig (the default stack: 15 and 14 mm, stuck short in both).
        assert abs(rig_error - sim_info["true_pos_error_m"]) <= max(sim_info["true_pos_error_m"], 4e-3)
        env.close()
    finally:
        emulator.stop()


def test_the_same_calibration_procedure_runs_on_the_rig_backend(rig):
    from softarm_gym.control.calibration import CalibrationSettings

    emulator, markers = rig
    env = make_env(emulator, markers)
    # A short program (real time on the emulator: 8 levels x 2.5 s); the default takes 72 s.
    cal = calibrate_arm(env, CalibrationSettings(settle=2.0, average=0.5))
    assert cal.source == "RigBackend"
    gains = np.array([*cal.gain_agonist, *cal.gain_antagonist])
    # The emulated arm's map is 700 (1/m)/m; the short program leaves the arm short of settled.
    assert np.all((gains > 0.8 * 700) & (gains < 1.2 * 700)), gains
    env.close()
    assert_all_off(emulator)


def test_the_calibrate_command_runs_on_the_emulated_rig_with_its_settings_file(rig, tmp_path, capsys):
    import json

    from softarm_gym.cli import main
    from softarm_gym.control.calibration import ArmCalibration

    emulator, markers = rig
    host, port = markers.bound_address
    markers.close()  # the rig backend binds the marker port itself
    emulator.true_calibration.save(tmp_path / "rig.json")
    args = ["calibrate", "--port", emulator.port, "--markers", f"{host}:{port}"]
    args += ["--rig-calibration", str(tmp_path / "rig.json"), "--settle", "2.0", "--average", "0.5"]  # as above
    (tmp_path / "bad.json").write_text('{"serial_timout": 0.2}')
    with pytest.raises(SystemExit) as stopped:  # a user's mistake: one line naming the file, exit code 2
        main([*args, "--rig-config", str(tmp_path / "bad.json"), "--out", str(tmp_path / "never.json")])
    assert stopped.value.code == 2
    assert re.search(r"bad\.json: unknown settings \['serial_timout'\]", capsys.readouterr().err)
    assert not (tmp_path / "never.json").exists()
    (tmp_path / "slow.json").write_text(json.dumps({**RIG_TEST_SETTINGS, "watchdog": 2.0}))
    main([*args, "--rig-config", str(tmp_path / "slow.json"), "--out", str(tmp_path / "arm.json")])
    cal = ArmCalibration.load(tmp_path / "arm.json")
    assert cal.source == "RigBackend" and all(g > 0 for g in cal.gain_agonist)
    assert_all_off(emulator)


def test_a_trained_policy_runs_through_the_same_path(rig, tmp_path):
    from softarm_gym.policies.learned import SHIPPED_POLICY, LearnedPolicy, find_model, policy_env_kwargs

    emulator, markers = rig
    env = make_env(emulator, markers, **policy_env_kwargs(find_model(SHIPPED_POLICY)[3]))  # its stack and obs
    policy = LearnedPolicy(env, SHIPPED_POLICY, calibration=sim_calibration())
    info, terminated = run_policy(env, policy, 20)
    assert not terminated and np.isfinite(info["pos_error_m"])
    env.close()


@pytest.mark.parametrize("fault", ["mute", "corrupt", "markers", "power"])
def test_faults_stop_every_actuator(rig, fault):
    emulator, markers = rig
    env = make_env(emulator, markers)
    policy = ClassicalPolicy(env, sim_calibration())
    obs, _ = env.reset(seed=0)
    for _i in range(10):
        obs, *_ = env.step(policy.predict(obs)[0])
    if fault == "mute":
        emulator.faults.mute_devices.add(emulator.devices[4])
    elif fault == "corrupt":
        emulator.faults.corrupt_reply_prob = 1.0
    elif fault == "markers":
        emulator.faults.markers_stopped = True
    else:
        emulator.faults.power_lost = True
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0])
        if terminated:
            break
    assert terminated and "rig stopped" in info["fault"]
    backend = env.unwrapped.backend
    assert backend.fault is not None
    assert_all_off(emulator)
    assert_targets_within_stroke(emulator)
    env.close()


def test_watchdog_stops_the_rig_when_the_policy_raises(rig):
    emulator, markers = rig
    clock = ManualClock()
    env = make_env(emulator, markers, watchdog_clock=clock)
    obs, _ = env.reset(seed=0)
    env.step(np.zeros(6, np.float32))

    def policy_that_fails(_):
        raise RuntimeError("bug in the policy")

    with pytest.raises(RuntimeError):
        policy_that_fails(obs)
    backend = env.unwrapped.backend
    clock.advance(0.099)  # nobody steps the env any more: just inside the 100 ms
    backend._check_watchdog()
    assert backend.fault is None
    clock.advance(0.002)  # now past it: the watchdog thread stops the rig on its next look
    deadline = time.monotonic() + 30.0
    while backend.fault is None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert backend.fault is not None and "watchdog" in backend.fault
    assert_all_off(emulator)
    env.close()


@pytest.fixture
def sigint_seen():
    """SIGINT's handler before the rig's records instead of raising: the rig's guard calls it after
    Motor Off, and a KeyboardInterrupt on a loaded machine can land anywhere (a gc callback swallows it)."""
    seen: list[bool] = []
    original = signal.signal(signal.SIGINT, lambda *_: seen.append(True))
    yield seen
    signal.signal(signal.SIGINT, original)


def test_sigint_stops_the_rig(rig, sigint_seen):
    emulator, markers = rig
    env = make_env(emulator, markers)
    obs, _ = env.reset(seed=0)
    threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
    for _ in range(2000):
        _, _, terminated, _, info = env.step(np.full(6, 0.5, np.float32))
        if terminated:
            break
    assert sigint_seen and terminated and "SIGINT" in info["fault"]  # the handler before it ran, after Motor Off
    assert env.unwrapped.backend.fault == "SIGINT"
    assert_all_off(emulator)
    env.close()


def test_targets_are_clamped_and_rate_limited(rig):
    emulator, markers = rig
    env = make_env(emulator, markers, control_mode="piston")
    env.reset(seed=0)
    backend = env.unwrapped.backend
    sent = backend.set_piston_targets(np.full(12, 0.2))  # far beyond the stroke
    assert np.all(sent <= backend.max_step + 1e-12)  # one period's worth of motion from rest
    with pytest.raises(RigFault):
        backend.set_piston_targets(np.full(12, np.nan))
    env.close()
    assert_targets_within_stroke(emulator)


def test_bus_errors_are_clear(rig):
    emulator, _ = rig
    bus = rig_bus(emulator, retries=0)
    assert 0 <= bus.feedback(0) <= 4095
    assert abs(bus.scaled_feedback(0) - bus.feedback(0)) <= 2  # the emulator scales 1:1
    bus.set_target(0, 500)
    assert bus.target(0) == 500
    assert isinstance(bus.error_flags_occurred(0), jrk.ErrorFlags)
    assert not bus.error_flags_halting(0) & ~jrk.ErrorFlags.AWAITING_COMMAND
    emulator.faults.mute_devices.add(emulator.devices[0])
    with pytest.raises(JrkTimeout, match="did not answer"):
        bus.feedback(0)
    emulator.faults.mute_devices.clear()
    emulator.faults.drop_reply_prob = 0.5
    errors = set()
    for _ in range(20):
        try:
            bus.feedback(1)
        except (JrkTimeout, JrkReplyError) as err:
            errors.add(type(err))
    assert JrkReplyError in errors or JrkTimeout in errors
    bus.close()


def test_calibration_routine_recovers_the_emulator_scaling(rig):
    emulator, markers = rig
    bus = rig_bus(emulator)
    found = calibrate_rig(bus, markers)
    truth = emulator.true_calibration
    np.testing.assert_allclose(found.counts_per_mm, truth.counts_per_mm, rtol=0.01)
    np.testing.assert_allclose(found.counts_at_rest, truth.counts_at_rest, atol=3)
    assert abs(found.mocap_to_arm["angle"] - truth.mocap_to_arm["angle"]) < 0.01
    np.testing.assert_allclose(found.mocap_to_arm["offset"], truth.mocap_to_arm["offset"], atol=1e-3)
    bus.close()


def test_emulator_command_prints_its_port(tmp_path):
    import subprocess
    import sys

    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "softarm_gym.emulation.emulator",
            "--markers",
            "127.0.0.1:9999",
            "--write-calibration",
            str(tmp_path / "rig.json"),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("serial port: /dev/pts/")
        assert Calibration.load(tmp_path / "rig.json").devices == list(range(11, 23))
    finally:
        proc.terminate()  # SIGTERM: a background CI job starts its children with SIGINT ignored
        try:
            assert proc.wait(timeout=60) == 0  # stopped cleanly, as by Ctrl-C
        finally:
            proc.kill()


def test_sigint_during_bus_writes_never_deadlocks(rig, sigint_seen):
    """SIGINT landing while the main thread is inside a bus write must still reach Motor Off
    (the handler runs on that thread; a non-reentrant bus lock deadlocked here once)."""
    import faulthandler

    emulator, markers = rig
    env = make_env(emulator, markers, control_mode="piston")
    backend = env.unwrapped.backend
    rng = np.random.default_rng(0)
    faulthandler.dump_traceback_later(120, exit=True)  # a deadlock fails the run instead of hanging it
    try:
        for round_ in range(6):
            env.reset(seed=0)
            threading.Timer(float(rng.uniform(0.02, 0.2)), lambda: os.kill(os.getpid(), signal.SIGINT)).start()
            for _ in range(4000):
                try:
                    backend.set_piston_targets(np.full(12, 0.01))
                except RigFault:
                    break  # the guard put the rig in its safe state mid-write
                env.step(np.zeros(12, np.float32))
            assert len(sigint_seen) == round_ + 1 and backend.fault == "SIGINT"
            assert_all_off(emulator)
    finally:
        faulthandler.cancel_dump_traceback_later()
    env.close()


def test_the_rig_connects_explicitly_and_is_a_context_manager(rig):
    from softarm_gym.hardware import RigBackend, RigConfig

    emulator, markers = rig
    config = RigConfig(max_speed=0.02, **RIG_TEST_SETTINGS)
    backend = RigBackend(emulator.port, markers, emulator.true_calibration, config)
    assert not backend.connected
    with pytest.raises(RuntimeError, match="connect"):
        backend.reset(np.random.default_rng(0))
    backend.close()  # closing an unconnected rig releases nothing and sends nothing
    with RigBackend(emulator.port, markers, emulator.true_calibration, config, watchdog_clock=ManualClock()) as backend:
        assert backend.connected and backend.max_step == pytest.approx(0.02 * 0.05)
        assert backend._bus._port.write_timeout == RIG_TEST_SETTINGS["write_timeout"]  # the config reaches the port
        backend.reset(np.random.default_rng(0))
        backend.set_piston_targets(np.full(12, 0.01))
        backend.advance()
    assert not backend.connected
    assert_all_off(emulator)


@pytest.mark.parametrize(
    "field, value",
    [
        ("max_speed", -0.01),
        ("watchdog", float("nan")),
        ("n_segments", 0),
        ("flag_reads_per_step", 1.5),
        ("cylinder", None),
    ],
)
def test_a_bad_rig_config_names_its_field(field, value):
    from softarm_gym.hardware import RigConfig

    with pytest.raises((ValueError, TypeError), match=field):
        RigConfig(**{field: value})
