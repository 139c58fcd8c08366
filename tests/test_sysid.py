"""System identification: the MCAP log, the excitation program, the fit, the fitted twin."""

import json
import os
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import softarm_gym
from softarm_gym.envs.runlog import TOPICS, LogError, LogWriter, RunLogger, read_log
from softarm_gym.params import SystemParams
from softarm_gym.realism import RealismRanges, RigInstance
from softarm_gym.sysid.excite import ExcitationSettings, program, run_excitation
from softarm_gym.sysid.fit import FitSettings, Replay, fit, hidden_instance, values_of

from _rig import RIG_TEST_SETTINGS


def excitation_log(path, instance, duration=4.0, seed=0, env_id="SoftArm-Reach-Rig-v0", **kwargs):
    env = gym.make(env_id, rig_instance=instance, control_mode="piston", **kwargs)
    return run_excitation(env, path, ExcitationSettings(duration=duration), seed=seed)


def test_the_log_holds_what_the_env_measured_and_any_mcap_reader_reads_it(tmp_path):
    from mcap.reader import make_reader

    instance = hidden_instance(0)
    env = RunLogger(gym.make("SoftArm-Reach-Rig-v0", rig_instance=instance, control_mode="piston"), tmp_path / "a.mcap")
    env.reset(seed=3)
    seen = [env.unwrapped.last_measurement]
    rng = np.random.default_rng(0)
    for _ in range(15):
        env.step(rng.uniform(-1, 1, 12).astype(np.float32))
        seen.append(env.unwrapped.last_measurement)
    env.close()
    log = read_log(tmp_path / "a.mcap")
    (episode,) = log.episodes
    np.testing.assert_array_equal(episode.markers, np.array([m.markers for m in seen]))  # NaN where lost
    np.testing.assert_array_equal(episode.piston_positions, np.array([m.piston_positions for m in seen]))
    np.testing.assert_array_equal(episode.piston_targets, np.array([m.piston_targets for m in seen[1:]]))
    assert RigInstance.from_dict(log.meta["rig_instance"]) == instance
    assert SystemParams.from_dict(log.meta["params"]) == env.unwrapped.backend.params
    with open(tmp_path / "a.mcap", "rb") as f:  # the plain mcap library: schemas and topics are there
        reader = make_reader(f)
        summary = reader.get_summary()
        assert {c.topic for c in summary.channels.values()} == set(TOPICS)
        assert all(s.encoding == "jsonschema" for s in summary.schemas.values())


def _rewrite(src, dst, edit):
    """Copy a log message by message through ``edit(topic, body) -> body or None`` (None drops it)."""
    from mcap.reader import make_reader

    with open(src, "rb") as f, LogWriter(dst) as out:
        for _, channel, message in make_reader(f).iter_messages():
            body = edit(channel.topic, json.loads(message.data))
            if body is not None:
                out.write(channel.topic, body)


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    return excitation_log(tmp_path_factory.mktemp("logs") / "short.mcap", hidden_instance(0), duration=3.0)


@pytest.mark.parametrize(
    "damage, message",
    [
        ("truncate", "truncated or not a softarm-gym MCAP log"),
        ("gap", "gaps in its steps"),
        ("time", "time is not increasing"),
        ("jump", "a gap in time"),
        ("no-meta", "no softarm-gym-log/1 meta message"),
    ],
)
def test_a_damaged_log_is_refused_naming_the_file(tmp_path, short_log, damage, message):
    bad = tmp_path / f"{damage}.mcap"
    if damage == "truncate":
        bad.write_bytes(short_log.read_bytes()[: len(short_log.read_bytes()) // 2])
    else:

        def edit(topic, body):
            if damage == "no-meta" and topic == "/softarm/meta":
                return None
            if topic == "/softarm/step" and damage == "jump" and body["step"] >= 10:
                body["time"] += 0.5  # frames missing from the log: half a second without data
            elif topic == "/softarm/step" and body["step"] == 10:
                if damage == "gap":
                    return None
                body["time"] = 0.2  # back in time
            return body

        _rewrite(short_log, bad, edit)
    with pytest.raises(LogError, match=message) as error:
        read_log(bad)
    assert str(bad) in str(error.value)
    with pytest.raises(FileNotFoundError, match=r"nothing\.mcap"):
        read_log(tmp_path / "nothing.mcap")


_LOG_AND_WAIT = """
import sys
import gymnasium as gym
import numpy as np
import softarm_gym
from softarm_gym.envs.runlog import RunLogger

env = RunLogger(gym.make("SoftArm-Reach-v0").unwrapped, sys.argv[1])
env.reset(seed=0)
rng = np.random.default_rng(0)
for _ in range(600):
    env.step(rng.uniform(-1, 1, 6).astype(np.float32))
print("600", flush=True)
sys.stdin.read()  # wait, the log still open, for the kill
"""


def test_a_logging_process_killed_mid_run_leaves_a_log_that_reads(tmp_path):
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen(
        [sys.executable, "-c", _LOG_AND_WAIT, str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline().strip() == "600"
    finally:
        child.kill()  # SIGKILL: no close, no footer, no atexit
        child.wait()
    with pytest.warns(UserWarning, match="ends early"):
        log = read_log(path)
    steps = len(log.episodes[0].piston_targets)
    assert 560 <= steps <= 600  # everything up to the last flush (every 2 s of a 20 Hz run)
    assert np.all(np.diff(log.episodes[0].times) > 0)


def test_a_log_of_another_arm_is_refused_naming_the_file(tmp_path, short_log):
    other = tmp_path / "five.mcap"
    _rewrite(
        short_log, other, lambda topic, body: {**body, "segment_length": 0.04} if topic == "/softarm/meta" else body
    )
    with pytest.raises(LogError, match=rf"{re.escape(str(other))}.*0\.04 m"):
        fit([read_log(other)], names=["hysteresis"])


def test_the_excitation_program_keeps_the_stroke_and_the_rate_limit_and_drives_every_cylinder():
    s = ExcitationSettings(duration=60.0)
    targets = program(12, 0.05, 0.05, s)
    assert targets.shape == (1200, 12)
    assert targets.min() >= 0 and targets.max() <= s.max_level * 0.05 + 1e-12
    assert np.abs(np.diff(targets, axis=0)).max() <= s.max_speed * 0.05 + 1e-12
    window = int(s.single_share * 1200) // 2
    top = s.max_level * 0.05
    for segment in range(6):  # every segment at once: one channel's staircase, then the other's
        first = 2 * segment + segment % 2
        for k, (moving, still) in enumerate(((first, first ^ 1), (first ^ 1, first))):
            part = targets[k * window : (k + 1) * window]
            assert part[10:, still].max() < 1e-9 < part[:, moving].max()  # (after the last slew back to rest)
            # holds of at least 1 s at each of the levels, reached from below and (but the top) from above
            stairs = part[: int((1 - s.chirp_share) * window), moving]
            for level in np.arange(1, s.levels + 1) / s.levels * top:
                held = np.abs(stairs - level) < 1e-9
                assert held.sum() * 0.05 >= (1.0 if level < top else 0.5), (segment, k, level)
            rising = np.flatnonzero(np.diff(stairs) > 0)
            falling = np.flatnonzero(np.diff(stairs) < 0)
            assert rising.size and falling.size and rising.max() < falling.min()  # up, one reversal, down
    assert (targets[int(s.single_share * 1200) + 40 :] > 0.005).sum(axis=0).min() > 50  # then all together


def test_the_default_program_is_the_design_criterions_choice():
    from softarm_gym.sysid.design import FAMILY

    assert ExcitationSettings() in FAMILY.values()
    assert json.loads((Path(__file__).parents[1] / "docs" / "sysid_design.json").read_text())["best"] == next(
        label for label, settings in FAMILY.items() if settings == ExcitationSettings()
    )


def test_the_committed_claim_design_passes_one_set_with_margin_either_side_of_the_line():
    out = json.loads((Path(__file__).parents[1] / "docs" / "sysid_claim_design.json").read_text())
    assert out["design_within"] == FitSettings().design_within
    assert out["same_set"] and len(out["seeds"]) >= 8
    assert out["widest_claimable"] < 0.9 * out["design_within"] < out["design_within"] < 0.9 * out["narrowest_other"]


@pytest.mark.slow
def test_the_claim_design_is_the_same_set_for_other_program_seeds():
    """``python -m softarm_gym.sysid.design --claims ...`` on seeds the committed figures do not hold (a minute)."""
    from softarm_gym.sysid.design import claim_design

    committed = json.loads((Path(__file__).parents[1] / "docs" / "sysid_claim_design.json").read_text())
    out = claim_design([21, 22], log=lambda _: None)
    expected = next(iter(committed["seeds"].values()))["may_be_claimed"]
    assert out["same_set"] and out["seeds"]["21"]["may_be_claimed"] == expected


def test_two_parameters_are_fitted_from_a_small_log(tmp_path):
    prior = RealismRanges().nominal
    truth = replace(prior, agonist_gain=(1.0, 1.0, 1.12, 1.0, 1.0, 1.0), hysteresis=0.3)
    log = read_log(excitation_log(tmp_path / "small.mcap", truth, duration=12.0))
    names = ["static_gain_agonist_2", "hysteresis"]
    result = fit([log], prior, settings=FitSettings(max_iterations=6), names=names, log=lambda _: None)
    true = dict(zip(names, values_of(truth, result.params), strict=True))
    assert result.rollouts <= 60  # replays of the 12 s log: the work is bounded (its time is a benchmark figure)
    # a 12 % larger gain shows in every bend of the segment: fitted within 5 %
    assert result.values["static_gain_agonist_2"] == pytest.approx(true["static_gain_agonist_2"], rel=0.05)
    for name in result.identifiable:
        assert result.values[name] == pytest.approx(true[name], rel=0.05), (name, result.values[name], true[name])
    assert result.cost_after < 0.5 * result.cost_before
    assert "the fit ended" in result.termination.rsplit("; ", 1)[-1]  # the fit's own stop, after the optimizer's


def test_fitted_parameters_load_everywhere(tmp_path):
    params = replace(SystemParams(), arm=replace(SystemParams().arm, transfer_drag=0.03))
    params.save(tmp_path / "params.json")
    assert SystemParams.load(tmp_path / "params.json") == params
    twin = hidden_instance(2)
    (tmp_path / "fitted.json").write_text(
        json.dumps({"format": "softarm-gym-fitted/1", "params": params.to_dict(), "rig_instance": twin.to_dict()})
    )
    env = gym.make("SoftArm-Reach-Rig-v0", params=str(tmp_path / "fitted.json"))
    env.reset(seed=0)
    assert env.unwrapped.backend.params == params and env.unwrapped.rig_instance == twin
    policy = softarm_gym.ClassicalPolicy(env)  # the baseline calibrates itself on the twin
    obs, _ = env.reset(seed=1)
    env.step(policy.predict(obs)[0])
    assert env.unwrapped.calibration.source != "nominal"
    (tmp_path / "bad.json").write_text(json.dumps({"params": {"arm": {"segment_mass": -1.0}}}))
    with pytest.raises(ValueError, match=r"bad\.json"):
        gym.make("SoftArm-Reach-v0", params=str(tmp_path / "bad.json"))
    with pytest.raises(FileNotFoundError, match=r"missing\.json"):
        gym.make("SoftArm-Reach-v0", params=str(tmp_path / "missing.json"))
    with pytest.raises(ValueError, match="unknown arm parameter"):
        SystemParams.from_dict({"arm": {"segment_mas": 0.1}})


def test_a_fitted_twin_is_never_half_loaded(tmp_path):
    from softarm_gym.realism import load_twin

    twin = hidden_instance(2)
    path = tmp_path / "fitted.json"
    path.write_text(json.dumps({"format": "softarm-gym-fitted/1", "params": {}, "rig_instance": twin.to_dict()}))
    with pytest.raises(ValueError, match=r"fitted\.json is a fitted twin.*load_twin"):
        SystemParams.load(path)  # it would have dropped the fitted arm
    assert load_twin(path) == (SystemParams(), twin)
    # the quick path: an ideal id takes a rig-grade twin, switching realism on and saying so
    with pytest.warns(UserWarning, match="realism='rig' is switched on"):
        env = gym.make("SoftArm-Reach-v0", params=str(path))
    env.reset(seed=0)
    assert env.unwrapped.rig_instance == twin and env.unwrapped.arms.realism == "rig"
    with pytest.raises(ValueError, match=r"rig-grade twin.*needs realism='rig'"):
        gym.make("SoftArm-Reach-v0", params=str(path), realism="ideal")
    # a fitted arm outside the physical limits names the file and the value
    bad = replace(twin, stiffness=(-0.5, *twin.stiffness[1:]))
    path.write_text(json.dumps({"format": "softarm-gym-fitted/1", "params": {}, "rig_instance": bad.to_dict()}))
    with pytest.raises(ValueError, match=r"fitted\.json: its rig_instance.*stiffness\[0\]=-0\.5"):
        load_twin(path)
    bad.save(tmp_path / "prior.json")
    with pytest.raises(ValueError, match=r"prior\.json is not a valid rig instance.*stiffness\[0\]"):
        RigInstance.load(tmp_path / "prior.json")


def test_excite_and_sysid_commands_write_a_twin_and_a_report(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "egl"}
    instance = tmp_path / "arm.json"
    replace(RealismRanges().nominal, hysteresis=0.3).save(instance)

    def run(*args):
        out = subprocess.run(
            [sys.executable, "-m", "softarm_gym", *args],
            capture_output=True,
            text=True,
            env=env,
            timeout=600,
            cwd=tmp_path,
        )
        assert out.returncode == 0, out.stderr[-3000:]
        return out.stdout

    run("excite", "--out", "run.mcap", "--duration", "4", "--rig-instance", str(instance))
    run("excite", "--out", "held.mcap", "--duration", "3", "--rig-instance", str(instance), "--program-seed", "3")
    out = run(
        "sysid",
        "run.mcap",
        "--holdout",
        "held.mcap",
        "--only",
        "hysteresis",
        "static_gain_agonist_0",
        "--iterations",
        "2",
        "--out",
        "fitted.json",
        "--report",
        "report",
    )
    assert "held-out tip RMS" in out
    assert "warning: the logs hold 4 s; the excitation program takes 60 s" in out  # a short log is told why
    fitted = json.loads((tmp_path / "fitted.json").read_text())
    counts = (len(fitted["identifiable"]), len(fitted["fitted_not_claimed"]), len(fitted["held_at_prior"]))
    assert sum(counts) == 2 and f"{counts[0]} parameters identified and the latency" in out
    assert f"{counts[1]} fitted but not claimed, {counts[2]} held at the prior" in out
    report = (tmp_path / "report" / "report.md").read_text()
    held = report.split("## Held at the prior")[1]
    assert all(f"| {name} |" not in held for name in fitted["identifiable"] + fitted["fitted_not_claimed"])
    assert fitted["format"] == "softarm-gym-fitted/1" and set(fitted["values"]) == {
        "hysteresis",
        "static_gain_agonist_0",
    }
    assert (tmp_path / "report" / "report.md").is_file() and (tmp_path / "report" / "tip.png").is_file()
    twin = gym.make("SoftArm-Reach-Rig-v0", params=str(tmp_path / "fitted.json"))
    twin.reset(seed=0)
    assert twin.unwrapped.rig_instance == RigInstance.from_dict(fitted["rig_instance"])


def test_the_holds_are_the_frames_after_a_command_still_long_enough():
    from softarm_gym.sysid.start import hold_frames

    targets = np.zeros((10, 2))
    targets[3:, 0] = 0.01  # a step at command 3; still from command 4 on
    # marker frame t + 1 follows command t; still for 0.3 s (three periods) from command 6 on
    assert hold_frames(targets, 0.1, 0.3).tolist() == [7, 8, 9, 10]


def test_the_static_gains_are_read_off_the_holds_against_the_priors_replay(tmp_path):
    from softarm_gym.sysid.start import gain_ratios

    prior = RealismRanges().nominal
    truth = replace(prior, agonist_gain=(1, 1, 1.3, 1, 1, 1), antagonist_gain=(1, 1, 1, 0.8, 1, 1))
    log = read_log(excitation_log(tmp_path / "holds.mcap", truth, duration=30.0, noise="noise_free"))
    replay = Replay([log], SystemParams(), 1)
    replayed = [markers for markers, _ in replay.simulate([prior])[0]]
    ratios = gain_ratios(replay.episodes, replayed, replay.period, replay.params.arm.base_angle, settle=0.5)
    assert len(ratios) == 12  # every channel holds its segment bent, alone, in the staircases
    expected = {(2, "agonist"): 1.3, (3, "antagonist"): 0.8}
    for key, ratio in ratios.items():
        # the gain scales the steady moment; friction and the hysteresis band keep it from exact
        assert ratio == pytest.approx(expected.get(key, 1.0), rel=0.02), (key, ratio)


@pytest.mark.parametrize("latency", [0, 1, 3])
def test_the_replay_reproduces_a_noise_free_log_exactly(tmp_path, latency):
    # the replay rolls out without the latency and delays the markers itself
    instance = replace(hidden_instance(4), latency=latency)
    path = excitation_log(tmp_path / "clean.mcap", instance, duration=2.0, noise="noise_free")
    replay = Replay([read_log(path)], SystemParams(), 1)
    assert replay.tip_rms(instance) < 1e-15  # m: the placement's round-off, its own arithmetic
    assert replay.tip_rms(RealismRanges().nominal) > 1e-5


@pytest.mark.slow
def test_a_hidden_arm_is_identified_from_a_60_s_log_and_its_twin_predicts_the_controller():
    """The acceptance experiment on one arm (about 2 minutes): ``python -m softarm_gym.sysid.benchmark``."""
    from softarm_gym.sysid.benchmark import arm, run

    out = run({"edge-23": arm("edge-23")}, program_seed=4, trials=2)["arms"]["edge-23"]
    claimed = {name: row for name, row in out["parameters"].items() if row["identifiable"]}
    assert len(out["fit"]["claimed"]) >= 14 and "latency" in out["fit"]["claimed"]
    assert {f"static_gain_{side}_{i}" for side in ("agonist", "antagonist") for i in range(6)} <= set(claimed)
    assert "transfer_friction_over_stiffness" in claimed and {"channel_compliance", "pressure_lag"} & set(claimed)
    for name, row in claimed.items():
        assert abs(row["error_pct"]) <= 5, (name, row)
    for name, row in out["parameters"].items():
        assert row["identifiable"] or row["why_not"], name  # every other parameter is named, with its reason
    assert out["holdout"]["fitted_tip_rms_mm"] < 1.0 < out["holdout"]["prior_tip_rms_mm"]
    for target, row in out["controller"].items():
        assert abs(row["difference_cm"]) <= 0.1, (target, row)


@pytest.mark.slow
def test_the_claims_hold_across_programs_and_arms_and_the_intervals_cover_the_truth():
    """The survey (about 25 minutes): ``python -m softarm_gym.sysid.survey``."""
    from softarm_gym.sysid.survey import survey

    out = survey(log=lambda _: None)
    assert out["same_claimed_set"] and out["fewest_claimed"] >= 14
    assert out["within_5pct"] == 1.0 and out["coverage"] >= 0.85


def test_the_excitation_runs_on_the_emulated_rig_and_its_log_names_the_rig(tmp_path, rig):
    from softarm_gym.sysid.commands import excite_main

    emulator, markers = rig
    host, port = markers.bound_address
    markers.close()  # the rig backend binds the marker port itself
    emulator.true_calibration.save(tmp_path / "rig.json")
    rig_args = ["--port", emulator.port, "--markers", f"{host}:{port}", "--rig-calibration", str(tmp_path / "rig.json")]
    (tmp_path / "bad.json").write_text('{"serial_timeout": 0.2, "serial_timout": 0.2}')
    with pytest.raises(ValueError, match=r"bad.json: unknown settings \['serial_timout'\]"):
        excite_main(["--out", str(tmp_path / "bad.mcap"), *rig_args, "--rig-config", str(tmp_path / "bad.json")])
    # the timeouts and watchdog a loaded machine cannot trip (the test is not about timing)
    (tmp_path / "slow.json").write_text(json.dumps({**RIG_TEST_SETTINGS, "watchdog": 2.0}))
    excite_main(
        [
            "--out",
            str(tmp_path / "rig.mcap"),
            "--duration",
            "1.5",
            *rig_args,
            "--rig-config",
            str(tmp_path / "slow.json"),
        ]
    )
    log = read_log(tmp_path / "rig.mcap")
    assert log.meta["backend"] == "RigBackend" and log.meta["params"] is None  # no true parameters on a rig
    assert log.meta["backend_detail"]["devices"] == list(emulator.true_calibration.devices)
    assert len(log.episodes[0].piston_targets) == 30 and np.isfinite(log.episodes[0].piston_positions).all()


def test_the_fitted_parametrization_round_trips_and_the_force_scale_barely_shows(tmp_path):
    from softarm_gym.sysid.fit import instance_from, parameters

    prior, arm = RealismRanges().nominal, hidden_instance(5)
    chosen = parameters(prior)
    back = instance_from(values_of(arm, chosen), chosen, prior)
    assert back.stiffness == pytest.approx(arm.stiffness) and back.agonist_gain == pytest.approx(arm.agonist_gain)
    assert (back.mass, back.drag, back.transfer_friction) == pytest.approx((arm.mass, arm.drag, arm.transfer_friction))
    # Every stiffness, moment per pascal, mass, drag and friction 15 % up: positions change only through the
    # pressure saturation (its limit is a moment), so the fit takes these over the first segment's stiffness.
    path = excitation_log(tmp_path / "clean.mcap", arm, duration=6.0, noise="noise_free")
    replay = Replay([read_log(path)], SystemParams(), 1)

    def up(values):
        return tuple(1.15 * v for v in values)

    forces = replace(
        arm,
        stiffness=up(arm.stiffness),
        agonist_gain=up(arm.agonist_gain),
        antagonist_gain=up(arm.antagonist_gain),
        mass=1.15 * arm.mass,
        drag=1.15 * arm.drag,
        transfer_friction=1.15 * arm.transfer_friction,
    )
    stiffness = replace(arm, stiffness=up(arm.stiffness))
    assert replay.tip_rms(forces) < 0.2 * replay.tip_rms(stiffness)


def test_the_robust_errors_match_the_spread_of_the_estimate_under_correlated_noise():
    # A linear model y = J theta + e, least squares, noise in blocks of 20 frames that move together (as
    # stick-slip's misfit does): the Gauss-Newton error misses it, the block sandwich finds it.
    from softarm_gym.sysid.fit import _standard_errors, robust_standard_errors

    rng = np.random.default_rng(0)
    n = 4000
    t = np.arange(n) * 0.01
    jacobian = np.stack([np.sin(0.7 * t), np.cos(0.3 * t), np.ones(n)], axis=1)
    blocks = np.arange(n) // 20

    def noise():
        return rng.normal(0, 1, n) + 2.0 * rng.normal(0, 1, n // 20)[blocks]

    estimates = [np.linalg.lstsq(jacobian, noise(), rcond=None)[0] for _ in range(400)]
    spread = np.std(estimates, axis=0)
    draw = noise()
    residual = draw - jacobian @ np.linalg.lstsq(jacobian, draw, rcond=None)[0]  # what one fit leaves
    robust = robust_standard_errors(jacobian, residual, blocks)
    white, _ = _standard_errors(jacobian / np.sqrt(5.0))  # Gauss-Newton, white noise of the same variance (1 + 4)
    np.testing.assert_allclose(robust, spread, rtol=0.3)
    assert (white < 0.5 * spread).all()


def test_a_survey_run_in_parts_merges_with_the_later_pair_kept(tmp_path):
    from softarm_gym.sysid.survey import main

    def row(arm, seed, claimed, covered):
        names = [f"p{i}" for i in range(claimed)]
        return {
            "arm": arm,
            "program_seed": seed,
            "claimed": [*names, "latency"],
            "within_5pct": dict.fromkeys(names, True),
            "covered": {n: i < covered for i, n in enumerate(names)},
            "covered_white_noise": dict.fromkeys(names, False),
            "fit": {"wall_time_s": 100.0, "cpu_time_s": 150.0},
        }

    (tmp_path / "a.json").write_text(json.dumps({"pairs": [row("hidden-1", 1, 4, 4), row("edge-2", 2, 0, 0)]}))
    (tmp_path / "b.json").write_text(json.dumps({"pairs": [row("edge-2", 2, 4, 3)]}))
    main(["--merge", str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--out", str(tmp_path / "c.json")])
    out = json.loads((tmp_path / "c.json").read_text())
    assert len(out["pairs"]) == 2 and out["same_claimed_set"] and out["coverage"] == 7 / 8


def test_the_fits_box_holds_every_arm_of_the_family():
    # a static gain is a ratio of three factors, each up to 20 % off: the edge arms need more than 3 spreads
    from softarm_gym.sysid.fit import _Problem, parameters

    prior = RealismRanges().nominal
    params = parameters(prior)
    lows, highs = _Problem(None, params, prior, 0.02).bounds()
    for seed in range(40):
        for arm in (hidden_instance(seed), hidden_instance(seed, edge=0.85)):
            z = np.array([(v - p.prior) / p.scale for v, p in zip(values_of(arm, params), params, strict=True)])
            inside = (z > lows) & (z < highs)
            assert inside.all(), (seed, [p.name for p, ok in zip(params, inside, strict=True) if not ok])


def test_the_gauss_newton_decrement_is_what_a_full_step_takes_off():
    from softarm_gym.sysid.fit import _decrement

    rng = np.random.default_rng(1)
    jacobian = rng.normal(size=(50, 3))
    step = np.array([0.5, -1.0, 2.0])
    orthogonal = rng.normal(size=50)
    orthogonal -= jacobian @ np.linalg.lstsq(jacobian, orthogonal, rcond=None)[0]
    residual = jacobian @ step + orthogonal
    # the cost r.r at the Gauss-Newton point is what is orthogonal to the columns
    full = residual @ residual
    assert _decrement(jacobian, residual[:, None]) == pytest.approx(full - orthogonal @ orthogonal, rel=1e-10)
    assert _decrement(jacobian, orthogonal) == pytest.approx(0.0, abs=1e-18)


def test_broydens_update_predicts_the_step_and_changes_nothing_across_it():
    from softarm_gym.sysid.fit import _broyden

    rng = np.random.default_rng(2)
    old = rng.normal(size=(40, 5))
    true = old + 0.3 * rng.normal(size=(40, 5))  # a linear residual r(x) = true @ x
    step = rng.normal(size=5)
    new = _broyden(old, step, true @ step)
    np.testing.assert_allclose(new @ step, true @ step, rtol=1e-12)  # the secant condition
    across = rng.normal(size=5)
    across -= step * (across @ step) / (step @ step)
    np.testing.assert_allclose(new @ across, old @ across, rtol=1e-12)  # the least change
    # on a linear residual, steps along every axis in turn recover its Jacobian
    j = old
    for axis in np.eye(5):
        j = _broyden(j, axis, true @ axis)
    np.testing.assert_allclose(j, true, rtol=1e-12)
    assert _broyden(old, np.zeros(5), np.zeros(40)) is old


def test_a_claim_needs_the_programs_design_and_a_tight_interval_at_the_optimum():
    from softarm_gym.sysid.fit import Parameter, _claims

    chosen = [
        Parameter("damping", 1.0, 0.2, 0.05),  # designed within 1 %, 0.5 % at the optimum: claimed
        Parameter("stiction_ratio", 1.3, 0.06, 1.0),  # designed within 3.5 %: never, however tight at the optimum
        Parameter("hysteresis", 0.25, 0.05, 0.0),  # designed within 2 %, 6 % at the optimum: not claimed
        Parameter("stiffness_0", 1.0, 0.2, 0.05),  # the force scale: fitted, never claimed
        Parameter("mocap_angle", 0.0, 0.01, -np.inf),  # a registration offset: never
    ]
    half = np.array([0.005, 0.001, 0.06, 0.001, 0.01])  # 95 % half-widths at the optimum, fractions of the value
    values = np.array([p.prior for p in chosen])
    errors = half * np.where(values != 0, np.abs(values), 1.0) / (1.96 * np.array([p.scale for p in chosen]))
    design = {p.name: d * abs(p.prior) / 1.96 for p, d in zip(chosen, [0.01, 0.035, 0.02, 0.01, 0.01], strict=True)}
    reasons: dict[str, str] = {}
    claimed = _claims(chosen, list(range(5)), errors, values, {}, design, FitSettings(), reasons)
    assert claimed == ["damping"]
    assert "program tells it only within 3.5%" in reasons["stiction_ratio"]
    assert "at the optimum" in reasons["hysteresis"] and "force scale" in reasons["stiffness_0"]
    assert "registration offset" in reasons["mocap_angle"]


def test_a_fit_that_ends_past_the_physical_limits_writes_a_twin_the_env_loads(tmp_path):
    """A short fit can end past a limit (here the last segment's stiffness, which 6 s barely show, at its box's
    edge, 0.4): the twin is brought within the limits, keeping the static gain the log tells, and loads."""
    from softarm_gym.sysid.commands import save_fitted

    prior = RealismRanges().nominal
    edge = (1.0, 1.0, 1.0, 1.0, 1.0, 0.5)  # an arm at the lower limit in its last segment
    truth = replace(prior, stiffness=edge, agonist_gain=edge, antagonist_gain=edge)
    log = read_log(excitation_log(tmp_path / "edge.mcap", truth, duration=6.0))
    names = ["stiffness_ratio_5", "static_gain_agonist_5"]
    result = fit([log], prior, settings=FitSettings(max_iterations=3), names=names, log=lambda _: None)
    assert result.values["stiffness_ratio_5"] < 0.5 and "stiffness[5]" in result.at_limits  # the case at hand
    RealismRanges().check(result.instance)  # within every limit
    twin = result.instance
    static = twin.agonist_gain[5] / (twin.stiffness[5] * twin.channel_compliance)
    assert static == pytest.approx(result.values["static_gain_agonist_5"], rel=1e-9)  # what the log tells, kept
    assert (
        "stiffness_ratio_5" not in result.identifiable
        and "past the physical limits" in result.not_identifiable["stiffness_ratio_5"]
    )
    save_fitted(tmp_path / "fitted.json", result, SystemParams(), [str(tmp_path / "edge.mcap")], None)
    env = gym.make("SoftArm-Reach-Rig-v0", params=str(tmp_path / "fitted.json"))
    env.reset(seed=0)
    assert env.unwrapped.rig_instance == twin


def test_the_optimizers_stop_line_counts_the_iterations_the_fit_reports():
    """mujoco.minimize's "Terminated after k iterations" counts from 0; the fit's line says the phase's count."""
    from softarm_gym.sysid.fit import _Lines

    lines = _Lines(lambda _: None, echo=False)
    lines.write("iter: 0    y: 1.5e+06\niter: 1    y: 9.8e+04\n")
    lines.write("Terminated after 1 iterations: maximum iterations reached. y: 5.9e+04\n")
    assert lines.lines[-1] == "Levenberg-Marquardt phase of 2 iterations ended: maximum iterations reached. y: 5.9e+04"
