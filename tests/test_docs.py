"""The docs site builds from the tree with no warning, and its API reference is the docstrings."""

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_the_docs_site_builds_with_warnings_as_errors(tmp_path):
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=REPO, capture_output=True, text=True, timeout=600, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "WARNING" not in proc.stderr, proc.stderr[-3000:]
    api = (site / "api" / "envs" / "index.html").read_text()
    from softarm_gym.envs.core import SoftArmEnv

    first_line = SoftArmEnv.__doc__.strip().splitlines()[0]
    assert first_line.split("(")[0].strip()[:40] in api  # the class docstring, rendered
    for chapter in ("envs", "sysid", "hardware", "leaderboard"):
        assert (site / chapter / "index.html").is_file(), chapter
