"""The command line as a user meets it: one line for a mistake, plain help, the same program names."""

import json
import subprocess
import sys

import pytest

from softarm_gym.evaluation.help_speed import COMMANDS


def softarm_gym(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "softarm_gym", *args], capture_output=True, text=True, timeout=300, cwd=cwd
    )


def _bad_prior(tmp_path):
    prior = tmp_path / "prior.json"
    prior.write_text(json.dumps({"stiffness": [-1.0, 1, 1, 1, 1, 1]}))
    return ["sysid", "missing.mcap", "--prior", str(prior), "--out", str(tmp_path / "fitted.json")]


@pytest.mark.parametrize(
    "args, names",
    [
        (lambda _: ["train", "--env", "SoftArm-Nope-v0"], "--env 'SoftArm-Nope-v0' is not a registered env id"),
        (lambda _: ["train", "--env", "SoftArm-Reach-v2"], "did you mean SoftArm-Reach-v0"),
        (lambda _: ["train", "--algo", "sac", "--env", "SoftArm-ReachGoal-Medium-v1"], "python -m rl_zoo3.train"),
        (lambda _: ["benchmark", "--policy", "nope"], "unknown policy 'nope'"),
        (lambda _: ["benchmark", "--parts", "p2p", "nope"], "--parts: unknown part(s) ['nope']"),
        (lambda _: ["compare", "--policies", "classical", "nope"], "unknown policy 'nope'"),
        (lambda t: ["sysid", str(t / "missing.mcap"), "--out", str(t / "f.json")], "log file not found"),
        (_bad_prior, "prior.json is not a valid rig instance: rig instance outside its physical limits: stiffness[0]"),
        (lambda _: ["datasets", "--tiers", "Medium"], "argument --tiers: invalid choice: 'Medium'"),
    ],
)
def test_a_mistake_is_one_line_naming_it_with_exit_code_2(tmp_path, args, names):
    proc = softarm_gym(*args(tmp_path), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert "Traceback" not in proc.stderr and names in lines[-1], proc.stderr[-2000:]
    if "error: " in lines[-1] and "argument" not in names:  # ours, not argparse's usage + line
        assert len(lines) == 1 and lines[0].startswith(f"softarm-gym {args(tmp_path)[0]}: error: ")
        debug = softarm_gym("--debug", *args(tmp_path), cwd=tmp_path)
        assert debug.returncode != 0 and "Traceback (most recent call last)" in debug.stderr


def test_version_and_every_help_is_plain_text_under_its_own_name():
    from softarm_gym import __version__

    assert softarm_gym("--version").stdout.strip() == f"softarm-gym {__version__}"
    for command in COMMANDS:
        proc = softarm_gym(*([command] if command else []), "--help")
        assert proc.returncode == 0, (command, proc.stderr[-2000:])
        usage = proc.stdout.splitlines()[0]
        assert usage.startswith(f"usage: softarm-gym {command}".rstrip()), (command, usage)
        for markup in ("``", ":class:`", ":mod:`", ":func:`", ":meth:`", ":data:`"):
            assert markup not in proc.stdout, (command, markup)
        if command:  # a description under the usage line
            assert proc.stdout.split("\n\n")[1].strip() and not proc.stdout.split("\n\n")[1].startswith("options")
    assert "--algo {" in softarm_gym("train", "--help").stdout  # the learner is an option like any other
    bench = softarm_gym("bench", "--help")
    assert bench.returncode == 0 and "old name of softarm-gym speed" in bench.stderr


def test_benchmark_runs_the_shipped_policy_on_the_parts_of_its_task(tmp_path):
    proc = softarm_gym("benchmark", "--policy", "shipped", "--parts", "p2p", "curvature", "--quick", "--out", "out",
                       cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((tmp_path / "out" / "shipped-residual-ppo.json").read_text())
    assert list(result["parts"]) == ["p2p"]  # a Reach policy: the curvature part is another task's
    assert "p2p_pos_error_cm" in proc.stdout
