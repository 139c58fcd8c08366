"""The package layout: every module imports cleanly, the old flat paths still work for one
release (with a DeprecationWarning), and the public API is importable from the root."""

import importlib
import pkgutil
import subprocess
import sys
import warnings

import numpy as np
import pytest

import softarm_gym
from softarm_gym._compat import MOVED


def test_every_module_imports_without_deprecation_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        for module in pkgutil.walk_packages(softarm_gym.__path__, "softarm_gym."):
            if not module.name.endswith("__main__"):
                importlib.import_module(module.name)


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_import_paths_alias_the_new_module_with_a_warning(old):
    code = (
        f"import warnings, importlib\n"
        f"with warnings.catch_warnings(record=True) as caught:\n"
        f"    warnings.simplefilter('always')\n"
        f"    import softarm_gym.{old} as mod\n"
        f"assert mod is importlib.import_module('softarm_gym.{MOVED[old]}')\n"
        f"assert any(issubclass(w.category, DeprecationWarning) and 'softarm_gym.{MOVED[old]}' in str(w.message)\n"
        f"           for w in caught), [str(w.message) for w in caught]\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_the_public_api_is_importable_from_the_root():
    for name in softarm_gym.__all__:
        assert getattr(softarm_gym, name) is not None, name
    assert softarm_gym.ClassicalPolicy.__module__ == "softarm_gym.control.classical"
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        softarm_gym.nothing_here  # noqa: B018


def test_importing_the_package_loads_no_simulator():
    code = (
        "import sys, softarm_gym\n"
        "heavy = [m for m in ('mujoco', 'numba', 'torch', 'matplotlib') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def _python(code: str, **env: str) -> subprocess.CompletedProcess:
    import os

    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, env={**os.environ, **env}
    )


@pytest.mark.parametrize(
    "command, extra",
    [(["reproduce", "--quick"], "viz"), (["compare", "--quick"], "viz"), (["train", "--timesteps", "10"], "train")],
)
def test_a_missing_extra_is_named(tmp_path, command, extra):
    hide = {"viz": "matplotlib", "train": "stable_baselines3"}[extra]
    code = (
        f"import sys; sys.modules[{hide!r}] = None\n"
        f"from softarm_gym.cli import main\n"
        f"main({[*command, '--out', str(tmp_path)] if command[0] != 'train' else command!r})\n"
    )
    out = _python(code)
    assert out.returncode != 0
    assert f"softarm-gym[{extra}]" in out.stderr.splitlines()[-1], out.stderr[-2000:]


def test_mujoco_sysid_without_its_extra_is_named(tmp_path):
    # without the mujoco[sysid] extra, mujoco.sysid imports and is empty
    code = (
        "import mujoco.sysid; del mujoco.sysid.optimize\n"
        "from softarm_gym.cli import main\n"
        f"main(['sysid', 'run.mcap', '--out', {str(tmp_path / 'fitted.json')!r}])\n"
    )
    out = _python(code)
    assert out.returncode != 0 and "mujoco.sysid.optimize" in out.stderr and "softarm-gym[sysid]" in out.stderr, (
        out.stderr
    )


def test_the_rerun_recorder_names_its_extra(tmp_path):
    code = (
        "import sys; sys.modules['rerun'] = None\n"
        "import gymnasium as gym, softarm_gym\n"
        "from softarm_gym.envs.recording import RerunRecorder\n"
        f"RerunRecorder(gym.make('SoftArm-Reach-v0'), path={str(tmp_path / 'x.rrd')!r})\n"
    )
    out = _python(code)
    assert out.returncode != 0 and "softarm-gym[viz]" in out.stderr.splitlines()[-1], out.stderr[-2000:]


def test_only_the_first_process_compiles_and_it_says_so(tmp_path):
    code = (
        "import gymnasium as gym, softarm_gym\n"
        "env = gym.make('SoftArm-Reach-v0'); env.reset(seed=0); env.step(env.action_space.sample())\n"
    )
    first = _python(code, NUMBA_CACHE_DIR=str(tmp_path))
    second = _python(code, NUMBA_CACHE_DIR=str(tmp_path))
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    assert "compiling" in first.stderr
    assert "compiling" not in second.stderr
    assert any(tmp_path.rglob("*.nbi"))


RELEASE_0_1_NAMES_GONE_FROM_THEIR_MODULE = {
    # what release 0.1 exported (each module's __all__, or its public defs) that its module no longer
    # defines: found by importing 0.1's names from today's package
    "backend": ("agonist", "antagonist"),
    "kinematics": ("wrap_scalar",),
    "sensors": ("mocap_frame",),
    "vector": ("CurvatureVectorEnv", "ReachVectorEnv", "PathTrackVectorEnv"),
    "training": (
        "SHIPPED_POLICY",
        "learned_spec",
        "train_parser",
        "prepare_run",
        "run_name",
        "make_vec_env",
        "AtomicCheckpoint",
        "TaskMetrics",
        "LearnedPolicy",
        "check_model_matches",
        "ModelMismatch",
    ),
}


@pytest.mark.parametrize(
    "module, name", [(m, n) for m, names in sorted(RELEASE_0_1_NAMES_GONE_FROM_THEIR_MODULE.items()) for n in names]
)
def test_every_name_release_0_1_exported_still_resolves_with_a_warning(module, name):
    code = (
        f"import warnings, importlib\n"
        f"with warnings.catch_warnings(record=True) as caught:\n"
        f"    warnings.simplefilter('always')\n"
        f"    mod = importlib.import_module('softarm_gym.{module}')\n"
        f"    value = getattr(mod, {name!r})\n"
        f"assert value is not None\n"
        f"assert any(issubclass(w.category, DeprecationWarning) and {name!r} in str(w.message)\n"
        f"           for w in caught), [str(w.message) for w in caught]\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_the_old_one_liners_behave_as_in_release_0_1():
    import math

    from softarm_gym import _compat

    assert (_compat._agonist(2), _compat._antagonist(2)) == (4, 5)
    assert _compat._wrap_scalar(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert _compat._wrap_scalar(math.pi) == pytest.approx(math.pi)


def test_a_name_that_never_existed_is_an_attribute_error():
    import softarm_gym.training

    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        softarm_gym.training.nope  # noqa: B018


def test_the_step_hooks_release_0_1_had_warn_and_still_work():
    import gymnasium as gym

    env = gym.make("SoftArm-Reach-v0").unwrapped
    env.reset(seed=0)
    with pytest.warns(DeprecationWarning, match=r"ReachEnv\.begin_step is private"):
        action = env.begin_step(np.zeros(6, np.float32))
    with pytest.warns(DeprecationWarning, match="end_step"):
        obs, *_ = env.end_step(action, env.backend.advance())
    assert obs.shape == env.observation_space.shape
