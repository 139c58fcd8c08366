"""The package layout: every module imports cleanly, the old flat paths still work for one
release (with a DeprecationWarning), and the public API is importable from the root."""

import importlib
import pkgutil
import subprocess
import sys
import warnings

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
    code = (f"import warnings, importlib\n"
            f"with warnings.catch_warnings(record=True) as caught:\n"
            f"    warnings.simplefilter('always')\n"
            f"    import softarm_gym.{old} as mod\n"
            f"assert mod is importlib.import_module('softarm_gym.{MOVED[old]}')\n"
            f"assert any(issubclass(w.category, DeprecationWarning) and 'softarm_gym.{MOVED[old]}' in str(w.message)\n"
            f"           for w in caught), [str(w.message) for w in caught]\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_the_public_api_is_importable_from_the_root():
    for name in softarm_gym.__all__:
        assert getattr(softarm_gym, name) is not None, name
    assert softarm_gym.ClassicalPolicy.__module__ == "softarm_gym.control.classical"
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        softarm_gym.nothing_here  # noqa: B018


def test_importing_the_package_loads_no_simulator():
    code = ("import sys, softarm_gym\n"
            "heavy = [m for m in ('mujoco', 'numba', 'torch', 'matplotlib') if m in sys.modules]\n"
            "assert not heavy, heavy\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
