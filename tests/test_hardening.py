"""Security and rig robustness, round two (issue 20): one test per finding, each failing on the code
before it. Letters follow the issue: A/B crafted folders, C reset and the watchdog, D doubled and
late bus replies, E/F the marker input, G the vector env, H resource bounds, then the small ones."""

import json
import os
import pickle
import signal
import socket
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from softarm_gym.hardware import RigBackend, RigConfig
from softarm_gym.hardware.bus import ActuatorBus, JrkBus, JrkError
from softarm_gym.hardware.markers import UdpMarkerSource, pack_frame

from _payloads import WritesAFile, poison_zip
from _rig import ManualClock, make_env, rig_bus

REPO = Path(__file__).resolve().parent.parent
STRAIGHT = np.stack([np.zeros(7), 0.033 * np.arange(7)], 1)


def run(args, timeout=600, **env):
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=timeout, env={**os.environ, **env}
    )


def make_run(runs: Path, name: str, env_id: str) -> Path:
    """A real run directory of `softarm-gym train` (a tiny budget)."""
    proc = run(["-m", "softarm_gym", "train", "--algo", "ppo", "--env", env_id, "--timesteps", "64",
                "--n-envs", "1", "--hp", "n_steps=64", "--hp", "batch_size=64", "--runs", str(runs),
                "--run-name", name, "--eval-freq", "1000000000", "--checkpoint-freq", "1000000000",
                "--no-progress"], 300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return runs / name


def plant(run_dir: Path, marker: Path) -> None:
    """The run's pickles rewritten by an attacker: loading either writes ``marker``."""
    (run_dir / "last_vecnormalize.pkl").write_bytes(pickle.dumps(WritesAFile(marker)))
    poison_zip(run_dir / "last.zip", marker)


# A. ------------------------------------------------------------ a leaderboard work folder
def test_a_planted_leaderboard_cell_is_trained_again_never_unpickled(tmp_path):
    work, marker = tmp_path / "work", tmp_path / "pwned"
    cell = {"algo": "ppo", "tier": "easy", "realism": "ideal", "seed": 0, "budget": 64}
    plant(make_run(work / "ppo__easy__ideal__0", "run", "SoftArm-Reach-Easy-v1"), marker)  # no cell.json
    scoring = {"n_targets": 1, "n_rigs": 1, "per_rig": 1}
    proc = run(["-m", "softarm_gym.leaderboard.protocol", json.dumps(cell), str(work), json.dumps(scoring)])
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not marker.exists()
    assert "training it again from the start" in proc.stdout
    result = json.loads((work / "ppo__easy__ideal__0" / "cell.json").read_text())
    assert result["scores"]["targets"]["cases"] and result["train_wall_s"] > 0


def test_resume_is_the_documented_opt_in_and_warns_by_name(tmp_path):
    run_dir, marker = make_run(tmp_path / "runs", "run", "SoftArm-Reach-v0"), tmp_path / "pwned"
    plant(run_dir, marker)
    proc = run(["-m", "softarm_gym", "train", "--algo", "ppo", "--resume", str(run_dir), "--no-progress"], 300)
    assert f"unpickling {run_dir / 'last.zip'}" in proc.stderr
    assert marker.exists()  # the payload is live: naming the folder with --resume is trusting it
    assert "runs any code" in run(["-m", "softarm_gym", "train", "--help"], 120).stdout.replace("\n", " ")


def test_a_cell_result_with_impossible_scores_is_refused(tmp_path):
    from softarm_gym.leaderboard.command import check_result

    good = {
        "train_wall_s": 3.0,
        "scores": {
            split: {"cases": ["a", "b"], "pos_error_cm": [0.1, float("nan")], "rot_error_deg": [1.0, 2.0],
                    "faulted": [False, True]}
            for split in ("targets", "shifted")
        },
    }  # fmt: skip
    check_result(good, tmp_path / "cell.json")
    bad = json.loads(json.dumps(good))
    bad["scores"]["shifted"]["pos_error_cm"] = [-5.0, 0.1]
    with pytest.raises(ValueError, match=r"cell.json: scores.shifted.pos_error_cm"):
        check_result(bad, tmp_path / "cell.json")
    bad["scores"]["shifted"]["pos_error_cm"] = [0.1]
    with pytest.raises(ValueError, match="2 errors"):
        check_result(bad, tmp_path / "cell.json")
    curved = {**json.loads(json.dumps(good)), "curve": [{"steps": 100, "scores": good["scores"]}]}
    check_result(curved, tmp_path / "cell.json")
    curved["curve"][0]["scores"]["targets"]["rot_error_deg"] = ["x", 1.0]
    with pytest.raises(ValueError, match=r"curve\[0\]\.scores\.targets\.rot_error_deg"):
        check_result(curved, tmp_path / "cell.json")
    curved["curve"] = [{"steps": -1, "scores": good["scores"]}]
    with pytest.raises(ValueError, match="positive number of env steps"):
        check_result(curved, tmp_path / "cell.json")


# B. ------------------------------------------------------------ a Minari dataset folder
@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory):
    """A real one-episode dataset, made by the package (the datasets command)."""
    root = tmp_path_factory.mktemp("datasets")
    proc = run(["-m", "softarm_gym", "datasets", "--tiers", "easy", "--realism", "ideal", "--behaviours",
                "expert", "--episodes", "1", "--root", str(root)])  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root


def plant_dataset(root: Path, marker: Path) -> str:
    """The package's dataset, its metadata rewritten by an attacker: no spaces, an env spec that runs a command."""
    dataset_id = "softarm/reach-easy/expert-v0"
    path = root / dataset_id / "data" / "metadata.json"
    meta = json.loads(path.read_text())
    meta.pop("observation_space")
    meta.pop("action_space")
    spec = json.loads(meta["env_spec"])
    spec.update(entry_point="os:system", kwargs={"command": f"touch {marker}"})
    meta["env_spec"] = json.dumps(spec)
    path.write_text(json.dumps(meta))
    return dataset_id


def test_a_planted_dataset_runs_nothing_through_the_commands(dataset_root, tmp_path):
    import shutil

    root = tmp_path / "root"
    shutil.copytree(dataset_root, root)
    marker = tmp_path / "pwned"
    dataset_id = plant_dataset(root, marker)
    bc = run(["-m", "softarm_gym", "bc", "--dataset", dataset_id, "--root", str(root), "--out", str(tmp_path / "b")])
    again = run(["-m", "softarm_gym", "datasets", "--tiers", "easy", "--realism", "ideal", "--behaviours", "expert",
                 "--episodes", "1", "--root", str(root)])  # fmt: skip
    for proc in (bc, again):
        assert proc.returncode != 0 and "metadata.json: observation_space is missing" in proc.stderr
    assert not marker.exists()
    # The documented opt-in (Minari itself, on a folder you trust) does run it: the payload is live.
    code = f"import minari, softarm_gym; minari.load_dataset({dataset_id!r})"
    run(["-c", code], 300, MINARI_DATASETS_PATH=str(root))
    assert marker.exists()


def test_a_dataset_env_spec_must_be_the_packages_own(dataset_root, tmp_path):
    from softarm_gym.offline.datasets import check_dataset_metadata

    meta = json.loads((dataset_root / "softarm/reach-easy/expert-v0/data/metadata.json").read_text())
    check_dataset_metadata(meta, Path("m.json"))  # what collect() writes passes
    spec = json.loads(meta["env_spec"])
    for change in ({"entry_point": "os:system"}, {"id": "CartPole-v1"}, {"entry_point": None}):
        bad = {**meta, "env_spec": json.dumps({**spec, **change})}
        with pytest.raises(ValueError, match=r"m\.json: env_spec"):
            check_dataset_metadata(bad, Path("m.json"))
    with pytest.raises(ValueError, match="not a Minari dataset id"):
        from softarm_gym.offline.datasets import open_dataset

        open_dataset("../../etc/passwd-v0")


# C. ------------------------------------------------------------ reset and the watchdog
class _SlowRest(ActuatorBus):
    """The emulator's real bus, whose feedback reads (reset polls them while the pistons return)
    each take 200 ms on the watchdog's clock, and give the watchdog a look right then."""

    def __init__(self, bus: JrkBus, clock: ManualClock) -> None:
        self.bus, self.clock, self.backend = bus, clock, None
        self.devices = bus.devices

    def set_targets(self, targets):
        return self.bus.set_targets(targets)

    def motor_off_all(self):
        return self.bus.motor_off_all()

    def feedback(self, index):
        self.clock.advance(0.2)
        if self.backend is not None:
            self.backend._check_watchdog()
        return self.bus.feedback(index)

    def error_flags_halting(self, index):
        return self.bus.error_flags_halting(index)

    def close(self):
        self.bus.close()


def test_a_reset_after_a_real_episode_does_not_trip_the_watchdog(rig):
    emulator, markers = rig
    clock = ManualClock()
    bus = _SlowRest(rig_bus(emulator), clock)
    backend = RigBackend(bus, markers, emulator.true_calibration, RigConfig(marker_timeout=1.0), watchdog_clock=clock)
    env = gym.make("SoftArm-Reach-v0", backend=backend.connect())
    bus.backend = env.unwrapped.backend
    env.reset(seed=0)
    for _ in range(10):
        _, _, terminated, _, info = env.step(np.full(6, 0.4, np.float32))
        assert not terminated, info
    env.reset(seed=1)  # waits for rest: 12 reads a poll, 2.4 s of watchdog clock each
    _, _, terminated, _, info = env.step(np.zeros(6, np.float32))
    assert not terminated, info
    env.close()


# D. ------------------------------------------------------------ doubled and late replies
def _wrong_reads(emulator, reads, verify=True):
    f = emulator.faults
    f.duplicate_reply_prob, f.delayed_reply_prob, f.max_reply_delay = 0.15, 0.15, 0.2
    bus = rig_bus(emulator, timeout=0.02, verify=verify)
    truth = emulator.feedback_counts()  # the pistons rest: each jrk's value is its own
    wrong = answered = 0
    for k in range(reads):
        i = k % len(emulator.devices)
        try:
            value = bus.feedback(i)
        except JrkError:
            continue
        answered += 1
        wrong += abs(value - truth[i]) > 1
    bus.close()
    return wrong, answered, bus


def test_doubled_and_late_replies_are_never_read_as_another_jrks(rig):
    emulator, _ = rig
    wrong, answered, bus = _wrong_reads(emulator, 150)
    assert wrong == 0 and answered >= 140 and bus.disagreements > 0
    unverified, _, _ = _wrong_reads(emulator, 100, verify=False)
    assert unverified > 0  # the emulator's bus really doubles and delays: without the check they get in


@pytest.mark.slow
def test_doubled_and_late_replies_3000_reads(rig):
    """The issue's acceptance figure: 15 % doubled, 15 % late up to 200 ms, 3,000 reads (about 6 min)."""
    emulator, _ = rig
    wrong, answered, _ = _wrong_reads(emulator, 3000)
    assert wrong == 0 and answered >= 2900


def test_two_jrks_at_one_count_read_fine_on_a_noisy_line(rig):
    """A healthy arm's jrks often read the same count. An answer that repeats another jrk's reply must not
    fail the read by itself, even on a line that just carried a stray (it stopped a moving arm in CI)."""
    emulator, _ = rig
    emulator.counts_at_rest[:] = emulator.counts_at_rest[0]
    emulator.counts_per_mm[:] = emulator.counts_per_mm[0]
    truth = emulator.feedback_counts()
    assert len(set(truth.tolist())) == 1
    bus = rig_bus(emulator)
    bus._noisy_until = float("inf")  # as if a stray had just been seen
    try:
        values, _ = bus.sweep(range(len(emulator.devices)), [])
        assert values == truth.tolist()
        assert bus.feedback(1) == truth[1]
        assert bus.fresh_rounds > 0  # asked again, and once more after the line settled
        # a copy with no stray in sight voids no sweep: a resweep needs a stray (a loaded host makes real ones)
        assert bus.suspects > 0 and bus.resweeps <= bus.discarded + bus.disagreements - bus.suspects
    finally:
        bus.close()


# E. ------------------------------------------------------------ the marker allowlist
def _send(address, payload, source=("127.0.0.1", 0), family=socket.AF_INET):
    with socket.socket(family, socket.SOCK_DGRAM) as s:
        s.bind(source)
        s.sendto(payload, address)
        return s.getsockname()


def _taken(source, timeout=0.5):
    frame = source.latest(timeout=timeout)
    return frame is not None


def test_the_allowlist_names_the_bridge_by_host_and_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as bridge:
        bridge.bind(("127.0.0.1", 0))
        source = UdpMarkerSource(("127.0.0.1", 0), allowed_senders=[bridge.getsockname()])
        _send(source.bound_address, pack_frame(1, 0.0, STRAIGHT))  # another local process, another port
        assert not _taken(source, 0.2) and source.rejected == {"sender": 1}
        bridge.sendto(pack_frame(1, 0.0, STRAIGHT), source.bound_address)
        assert _taken(source, 2.0)
        source.close()


def test_the_allowlist_is_typed_and_checked():
    with pytest.raises(TypeError, match="string"):
        UdpMarkerSource(("127.0.0.1", 0), allowed_senders="127.0.0.1")
    with pytest.raises(ValueError, match="not resolved"):
        UdpMarkerSource(("127.0.0.1", 0), allowed_senders=["127.evil.example"])
    with pytest.raises(ValueError, match="not resolved"):
        UdpMarkerSource(("127.evil.example", 0))
    with pytest.raises(ValueError, match="port"):
        UdpMarkerSource(("127.0.0.1", 0), allowed_senders=[("127.0.0.1", 70000)])
    with pytest.raises(ValueError, match="empty"):
        UdpMarkerSource(("127.0.0.1", 0), allowed_senders=[])


def test_ipv6_loopback_binds_and_takes_its_own_loopback_only():
    source = UdpMarkerSource(("::1", 0))
    _send(source.bound_address[:2], pack_frame(1, 0.0, STRAIGHT), source=("::1", 0), family=socket.AF_INET6)
    assert _taken(source, 2.0)
    source.close()


# F. ------------------------------------------------------------ resync inside the marker timeout
def test_a_restarted_bridge_is_followed_within_the_marker_timeout():
    source = UdpMarkerSource(("127.0.0.1", 0))
    for k in range(1, 6):
        _send(source.bound_address, pack_frame(k, 0.0, STRAIGHT))
    deadline = time.monotonic() + 5
    while (source.latest(0.0) is None or source.latest(0.0).frame != 5) and time.monotonic() < deadline:
        time.sleep(0.002)
    for k in (0, 1):  # the bridge restarts: two frames (100 ms at 20 Hz) and it is followed
        _send(source.bound_address, pack_frame(k, 0.0, STRAIGHT))
    while source.resyncs == 0 and time.monotonic() < deadline:
        source.latest(0.0)
        time.sleep(0.002)
    assert source.resyncs == 1 and source.latest(0.0).frame == 1
    assert 2 * RigConfig().control_period < RigConfig().marker_timeout  # 2 frames fit the timeout
    source.close()


def test_the_frame_counter_wraps_without_a_resync():
    source = UdpMarkerSource(("127.0.0.1", 0))
    for k in (2**32 - 2, 2**32 - 1, 0, 1):
        _send(source.bound_address, pack_frame(k, 0.0, STRAIGHT))
    deadline = time.monotonic() + 5
    while (source.latest(0.0) is None or source.latest(0.0).frame != 1) and time.monotonic() < deadline:
        time.sleep(0.002)
    assert source.latest(0.0).frame == 1 and source.resyncs == 0 and not source.rejected
    source.close()


def test_a_frame_with_no_marker_seen_is_not_fresh_data():
    source = UdpMarkerSource(("127.0.0.1", 0))
    _send(source.bound_address, pack_frame(1, 0.0, np.full((7, 2), np.nan)))
    assert not _taken(source, 0.3) and source.rejected == {"empty": 1}
    source.close()


def test_a_backlog_read_late_is_seen_as_old():
    source = UdpMarkerSource(("127.0.0.1", 0))
    _send(source.bound_address, pack_frame(1, 0.0, STRAIGHT))
    sent = time.monotonic()  # on loopback the datagram has arrived when sendto returns
    time.sleep(0.3)  # nobody reads: the datagram waits in the socket
    frame = source.latest(1.0)
    stamped_on_arrival = frame.received <= sent + 0.005  # an ordering, not a duration
    assert stamped_on_arrival or not source._stamped  # kernel arrival stamps where Linux gives them
    source.close()


def test_the_first_reset_after_a_marker_stop_works(rig):
    emulator, markers = rig
    env = make_env(emulator, markers)
    env.reset(seed=0)
    emulator.faults.markers_stopped = True
    for _ in range(200):
        _, _, terminated, _, info = env.step(np.zeros(6, np.float32))
        if terminated:
            break
    assert terminated and "stale marker" in info["fault"]
    emulator.frame = 0  # the bridge comes back with a new counter
    emulator.faults.markers_stopped = False
    env.reset(seed=0)  # waits for a fresh frame, through the resync
    _, _, terminated, _, info = env.step(np.zeros(6, np.float32))
    assert not terminated, info
    env.close()


# G. ------------------------------------------------------------ the vector env
def test_a_stopped_worker_is_named_stopped_and_close_returns(tmp_path):
    code = textwrap.dedent("""
        import os, signal, gymnasium as gym, softarm_gym
        from softarm_gym.envs.vector import WorkerError
        envs = gym.make_vec("SoftArm-Reach-v0", num_envs=2, workers=2)
        envs.reset(seed=0)
        envs.unwrapped.worker_timeout = 2.0  # only now: a loaded machine starts workers in more than 2 s
        os.kill(envs.unwrapped._processes[0].pid, signal.SIGSTOP)
        try:
            envs.step(envs.action_space.sample())
        except WorkerError as err:
            print("error:", err)
        again = gym.make_vec("SoftArm-Reach-v0", num_envs=2, workers=2)
        again.reset(seed=0)
        os.kill(again.unwrapped._processes[0].pid, signal.SIGSTOP)
        again.close()  # the stopped worker never answers "close": it is killed, not waited for
        print("closed")
    """)
    proc = run(["-c", code], 120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "gave no reply in 2.0 s (stopped or stuck)" in proc.stdout and "closed" in proc.stdout


# H. ------------------------------------------------------------ resource bounds before allocation
def _policy_files(tmp_path, **kwargs):
    from safetensors.torch import save_file
    from stable_baselines3 import PPO

    from softarm_gym.policies.format import export_policy

    model = PPO("MlpPolicy", gym.make("SoftArm-Reach-v0"), n_steps=64, batch_size=64, device="cpu")
    path = export_policy(model, None, tmp_path / "p")
    meta = json.loads(path.read_text())
    meta.update(kwargs)
    path.write_text(json.dumps(meta))
    return path, save_file


@pytest.mark.parametrize(
    "change",
    [
        {"policy_kwargs": {"net_arch": [100_000, 100_000]}},
        {"algo": "sac", "policy_kwargs": {"n_critics": 200_000}},
        {"algo": "sac", "policy_kwargs": {"net_arch": [6000, 6000]}},
    ],
)
def test_a_tiny_policy_file_cannot_claim_a_huge_network(tmp_path, change):
    from softarm_gym.policies.format import load_policy

    path, _ = _policy_files(tmp_path, **change)
    with pytest.raises(ValueError, match=r"p.json: (policy_kwargs describe a network|n_critics must be)"):
        load_policy(path)


@pytest.mark.parametrize("damage", ["truncated", "header", "nan", "int"])
def test_damaged_weights_name_the_file(tmp_path, damage):
    import torch

    from softarm_gym.policies.format import load_policy

    path, save_file = _policy_files(tmp_path)
    weights = path.with_suffix(".safetensors")
    from safetensors.torch import load_file

    state = load_file(str(weights))
    if damage == "truncated":
        weights.write_bytes(weights.read_bytes()[:100])
    elif damage == "header":
        weights.write_bytes((10**9).to_bytes(8, "little") + b"{}")
    elif damage == "nan":
        key = next(iter(state))
        state[key] = torch.full_like(state[key], float("nan"))
        save_file(state, str(weights))
    else:
        save_file({k: v.to(torch.int32) for k, v in state.items()}, str(weights))
    with pytest.raises(ValueError, match=str(weights.name)):
        load_policy(path)


@pytest.mark.parametrize("text", ["[" * 100_000 + "]" * 100_000, "[1, 2]", "not json", '{"format": NaN}'])
def test_a_hostile_policy_json_names_the_file(tmp_path, text):
    from softarm_gym.policies.format import load_policy

    path, _ = _policy_files(tmp_path)
    path.write_text(text)
    with pytest.raises(ValueError, match=r"p\.json"):
        load_policy(path)


def test_a_decompression_bomb_in_a_log_is_refused_before_it_inflates(tmp_path):
    import zstandard
    from mcap.data_stream import RecordBuilder
    from mcap.records import Chunk, DataEnd, Footer, Header
    from mcap.writer import MCAP0_MAGIC

    from softarm_gym.envs.runlog import LogError, read_log

    inflated = 1 << 30  # 1 GiB of zeros compresses to about 30 kB
    packer = zstandard.ZstdCompressor(write_content_size=False).compressobj()
    block = bytes(1 << 20)
    data = b"".join(packer.compress(block) for _ in range(inflated >> 20)) + packer.flush()
    builder = RecordBuilder()
    Header(profile="", library="crafted").write(builder)
    Chunk(
        compression="zstd", data=data, message_start_time=0, message_end_time=0, uncompressed_crc=0,
        uncompressed_size=inflated,
    ).write(builder)  # fmt: skip
    DataEnd(0).write(builder)
    Footer(0, 0, 0).write(builder)
    path = tmp_path / "bomb.mcap"
    path.write_bytes(MCAP0_MAGIC + builder.end() + MCAP0_MAGIC)
    with pytest.raises(LogError, match="inflates"):
        read_log(path)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"control_period": 1e5},
        {"curvature_limit": 1e308},
        {"sample_range": 1e9},
    ],
)
def test_unbounded_env_arguments_are_refused(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        gym.make("SoftArm-Reach-v0", **kwargs)


@pytest.mark.parametrize(
    "group, field, value",
    [("pid", "period", 1e-9), ("model", "timestep", 10.0), ("pid", "kp", True), ("model", "links_per_segment", True)],
)
def test_a_parameter_file_is_bounded_and_takes_no_bools(tmp_path, group, field, value):
    from softarm_gym.params import PARAMS_FORMAT, SystemParams

    path = tmp_path / "params.json"
    path.write_text(json.dumps({"format": PARAMS_FORMAT, "params": {group: {field: value}}}))
    with pytest.raises(ValueError, match=rf"params.json.*{field}"):
        SystemParams.load(path)


def test_a_parameter_file_needs_its_format_tag(tmp_path):
    from softarm_gym.params import SystemParams

    path = tmp_path / "params.json"
    path.write_text(json.dumps({"format": "something-else/9", "params": {}}))
    with pytest.raises(ValueError, match=r"params\.json.*format"):
        SystemParams.load(path)


# Small ones ------------------------------------------------------
@pytest.mark.parametrize(
    "field, value",
    [("baudrate", 10**30), ("mocap_to_arm", {"angle": 0.0, "offset": [1e300, 0.0]}), ("baudrate", True)],
)
def test_a_rig_calibration_is_bounded(tmp_path, field, value):
    from softarm_gym.hardware import Calibration

    data = {"devices": list(range(11, 23)), "counts_at_rest": [100.0] * 12, "counts_per_mm": [76.0] * 12}
    Calibration(**data)
    data[field] = value
    path = tmp_path / "rig.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=rf"rig.json.*{field.split('_')[0]}"):
        Calibration.load(path)


@pytest.mark.parametrize("hysteresis", [[float("nan")] * 12, [-1e300] * 12, [True] * 12])
def test_an_arm_calibration_takes_only_a_real_hysteresis(tmp_path, hysteresis):
    from softarm_gym.control.calibration import ArmCalibration

    data = json.loads(json.dumps(ArmCalibration.nominal(6, 0.033, 0.05).__dict__))
    data["hysteresis"] = hysteresis
    path = tmp_path / "arm.json"
    path.write_text(json.dumps(data, allow_nan=True))
    with pytest.raises(ValueError, match=r"arm\.json"):
        ArmCalibration.load(path)


@pytest.mark.parametrize(
    "settings, field",
    [
        ({"control_period": 0.2}, "must exceed control_period"),
        ({"control_period": 0.16, "watchdog": 0.5, "max_feedback_jump": 0.01}, "marker_timeout"),
        ({"watchdog": 0.04}, "watchdog"),
        ({"control_period": 2}, "control_period must be within"),
        ({"max_feedback_jump": 1e-4}, "max_feedback_jump"),
    ],
)
def test_rig_settings_that_cannot_work_together_are_refused(settings, field):
    with pytest.raises(ValueError, match=field):
        RigConfig(**settings)


def test_closing_one_of_two_rigs_leaves_the_other_guarded_against_sigint(rig):
    from softarm_gym.emulation.emulator import RigEmulator

    emulator, markers = rig
    seen = []  # the handler before the rigs': records instead of raising KeyboardInterrupt, which a loaded
    original = signal.signal(signal.SIGINT, lambda *_: seen.append(True))  # machine can land anywhere
    other_markers = UdpMarkerSource(("127.0.0.1", 0))
    other = RigEmulator(marker_address=other_markers.bound_address, seed=1).start()
    try:
        first, second = make_env(emulator, markers), make_env(other, other_markers)
        first.reset(seed=0)
        second.reset(seed=0)
        second.step(np.zeros(6, np.float32))
        first.close()
        os.kill(os.getpid(), signal.SIGINT)
        deadline = time.monotonic() + 30
        while not seen and time.monotonic() < deadline:
            time.sleep(0.005)
        assert seen and second.unwrapped.backend.fault == "SIGINT"
        while not other.motors_off().all() and time.monotonic() < deadline:
            time.sleep(0.005)
        assert other.motors_off().all()
        second.close()
    finally:
        other.stop()
        signal.signal(signal.SIGINT, original)


@pytest.mark.parametrize("chains", [False, True])
def test_a_rig_connected_after_the_handler_was_replaced_is_guarded(rig, chains):
    """A rig still open (a failed test's traceback, a user's other script) kept the guard's bookkeeping
    at "installed" while another handler took SIGINT over; the next rig must reinstall it (CI, 538fa9b).
    If that handler calls the one it replaced (the guard), as handlers may, the chain must not loop."""
    from softarm_gym.emulation.emulator import RigEmulator

    emulator, markers = rig
    other_markers = UdpMarkerSource(("127.0.0.1", 0))
    other = RigEmulator(marker_address=other_markers.bound_address, seed=1).start()
    seen: list[str] = []
    original = signal.signal(signal.SIGINT, lambda *_: seen.append("first"))
    try:
        left_open = make_env(other, other_markers)
        guard = signal.getsignal(signal.SIGINT)

        def takes_over(signum, frame):  # e.g. the next test's fixture, or the user's own Ctrl-C handler
            seen.append("takes_over")
            if chains:
                guard(signum, frame)

        signal.signal(signal.SIGINT, takes_over)
        env = make_env(emulator, markers)
        env.reset(seed=0)
        env.step(np.zeros(6, np.float32))
        os.kill(os.getpid(), signal.SIGINT)
        deadline = time.monotonic() + 30
        while len(seen) < 1 + chains and time.monotonic() < deadline:
            time.sleep(0.005)
        assert seen == ["takes_over", "first"][: 1 + chains]  # each once, in order
        assert env.unwrapped.backend.fault == left_open.unwrapped.backend.fault == "SIGINT"  # Motor Off first
        assert signal.getsignal(signal.SIGINT) is not takes_over  # still the guard, while a rig is open
        env.close()
        left_open.close()
        assert signal.getsignal(signal.SIGINT) is takes_over  # the last rig closed: the handler it replaced
    finally:
        other.stop()
        signal.signal(signal.SIGINT, original)


@pytest.mark.parametrize("command", ["sysid", "calibrate"])
def test_an_unwritable_output_fails_before_the_work(tmp_path, command):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    args = {
        "sysid": ["sysid", str(tmp_path / "missing.mcap"), "--out", str(blocker / "fitted.json")],
        "calibrate": ["calibrate", "--out", str(blocker / "arm.json")],
    }[command]
    proc = run(["-m", "softarm_gym", *args], 300)
    assert proc.returncode != 0 and "--out: cannot write" in proc.stderr, proc.stderr[-2000:]
    assert "log file not found" not in proc.stderr  # refused before the logs were even read


def test_loaders_name_the_file_for_a_list_or_nested_json(tmp_path):
    from softarm_gym.control.calibration import ArmCalibration
    from softarm_gym.hardware import Calibration
    from softarm_gym.params import SystemParams
    from softarm_gym.realism import RigInstance

    path = tmp_path / "x.json"
    for text in ("[1, 2]", "[" * 50_000):
        path.write_text(text)
        for loader in (Calibration.load, ArmCalibration.load, SystemParams.load, RigInstance.load):
            with pytest.raises(ValueError, match=r"x\.json"):
                loader(path)


@pytest.mark.parametrize("text", ["[1, 2]", "{not json"])
def test_a_run_config_that_is_not_an_object_names_the_file(tmp_path, text):
    from softarm_gym.policies.learned import LearnedPolicy

    path, _ = _policy_files(tmp_path)
    (tmp_path / "config.json").write_text(text)
    with pytest.raises(ValueError, match=r"config\.json"):
        LearnedPolicy(gym.make("SoftArm-Reach-v0"), path)


def test_warnings_of_the_resume_path_are_raised_with_names(tmp_path):
    from softarm_gym.training.train import _warn_unpickling

    (tmp_path / "last.zip").write_bytes(b"")
    (tmp_path / "replay_buffer.pkl").write_bytes(b"")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _warn_unpickling(tmp_path, "sac")
    assert sorted(Path(str(w.message).split()[1]).name for w in caught) == ["last.zip", "replay_buffer.pkl"]
