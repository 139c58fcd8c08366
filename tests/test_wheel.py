"""Everything users run works from the installed wheel, outside the repository."""

import os
import subprocess
import sys
import tarfile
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


@pytest.mark.slow  # 45-50 s (a venv, the wheel, four commands): the default suite's 15 minutes are full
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


SDIST_NEEDS = (
    "pyproject.toml", "README.md", "CHANGELOG.md", "CITATION.cff", "LICENSE", "mkdocs.yml", ".ci/run",
    "baselines/compare.py", "train/ppo.py", "train/sac.py", "assets/softarm.xml", "docs/architecture.md",
    "tests/conftest.py", "softarm_gym/policies/reach_residual_rig/policy.safetensors",
)  # fmt: skip
"""What the suite and the docs site read from the source tree."""


@pytest.fixture(scope="module")
def sdist_tree(tmp_path_factory):
    out = tmp_path_factory.mktemp("sdist")
    subprocess.run(
        [sys.executable, "-m", "build", "--sdist", "--no-isolation", "--outdir", str(out), str(REPO)],
        check=True,
        capture_output=True,
    )
    (path,) = out.glob("*.tar.gz")
    with tarfile.open(path) as archive:
        archive.extractall(out, filter="data")
        names = {n.split("/", 1)[1] for n in archive.getnames() if "/" in n}
    return out / path.name.removesuffix(".tar.gz"), names


def _pytest_in(tree, *args):
    env = {**os.environ, "MUJOCO_GL": "egl", "SOFTARM_GYM_PROGRESS": "0"}
    env.pop("PYTHONPATH", None)
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args],
        cwd=tree,
        capture_output=True,
        text=True,
        env=env,
        timeout=5400,
    )


def test_the_sdist_holds_the_source_tree_and_its_metadata(sdist_tree):
    tree, names = sdist_tree
    missing = [name for name in SDIST_NEEDS if name not in names]
    assert not missing, missing
    assert not any("__pycache__" in n or n.endswith(".nbc") for n in names)
    meta = (tree / "PKG-INFO").read_text()
    for label in ("Documentation", "Source", "Issues", "Changelog"):
        assert f"Project-URL: {label}, https://" in meta, label
    assert "Author-email: " in meta and meta.count("Classifier: ") >= 8
    where = subprocess.run(
        [sys.executable, "-c", "import softarm_gym; print(softarm_gym.__file__)"], cwd=tree, capture_output=True,
        text=True, check=True,
    ).stdout  # fmt: skip
    assert where.startswith(str(tree)), where  # tests run there import the sdist's own package
    proc = _pytest_in(tree, "-n", "0", "tests/test_architecture.py", "tests/test_kinematics.py")
    assert proc.returncode == 0, proc.stdout[-3000:]


@pytest.mark.slow
def test_the_default_suite_passes_from_the_extracted_sdist(sdist_tree):
    """The whole default suite (on two processes, as the sdist's own pyproject.toml asks) from the extracted sdist."""
    tree, _ = sdist_tree
    proc = _pytest_in(tree, "-x", "--deselect", "tests/test_wheel.py")
    assert proc.returncode == 0, proc.stdout[-3000:]
