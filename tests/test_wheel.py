"""Everything users run works from the installed wheel, outside the repository."""

import os
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(out), str(REPO)],
        check=True,
        capture_output=True,
    )
    (path,) = out.glob("*.whl")
    return path


def test_the_wheel_holds_the_package_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in (
        "softarm_gym/assets/softarm.xml",
        "softarm_gym/assets/scene.xml",
        "softarm_gym/py.typed",
        "softarm_gym/evaluation/shifted_rigs.json",
        "softarm_gym/training/configs/SoftArm-Reach-v0.toml",
        "softarm_gym/training/configs/SoftArm-Reach-v1.toml",
        "softarm_gym/policies/reach_residual_rig/policy.json",
        "softarm_gym/policies/reach_residual_rig/policy.safetensors",
    ):
        assert name in names, name
    assert not any(n.startswith(("tests/", "baselines/", "train/")) for n in names)


def test_the_commands_run_from_the_installed_wheel_outside_the_repo(wheel, tmp_path):
    # A venv that sees this interpreter's dependencies, with the wheel installed into it:
    # the venv's copy of the package comes first on its path.
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(system_site_packages=True, with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--quiet", str(wheel)],
        check=True,
        capture_output=True,
    )
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**os.environ, "MUJOCO_GL": "egl", "SOFTARM_GYM_PROGRESS": "0"}
    env.pop("PYTHONPATH", None)

    def run(*args, timeout=600):
        out = subprocess.run([str(python), *args], cwd=work, capture_output=True, text=True, env=env, timeout=timeout)
        assert out.returncode == 0, out.stderr[-3000:]
        return out.stdout

    location = run("-c", "import softarm_gym; print(softarm_gym.__file__)")
    assert location.startswith(str(env_dir)), location
    command = env_dir / "bin" / "softarm-gym"
    for sub in (
        "compare",
        "train",
        "sweep",
        "benchmark",
        "reproduce",
        "calibrate",
        "speed",
        "leaderboard",
        "datasets",
        "bc",
    ):
        assert "usage: softarm-gym" in run(str(command), sub, "--help"), sub
    run("-c", "from softarm_gym.training.runs import load_config; load_config('SoftArm-Reach-v0', 'ppo')")
    run("-c", "from softarm_gym.training.zoo.ppo import hyperparams; assert 'SoftArm-Reach-Hard-Rig-v1' in hyperparams")
    out = run(
        str(command),
        "compare",
        "--quick",
        "--policies",
        "classical",
        "shipped",
        "--parts",
        "p2p",
        "shifted",
        "--out",
        "results",
    )
    assert "Benchmark comparison" in out and "shipped-residual-ppo" in out
    assert (work / "results" / "comparison.md").is_file()
