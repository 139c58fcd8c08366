"""The docs site builds from the tree with no warning, and its API reference is the docstrings."""

import os
import re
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
    for page in sorted((site / "api").glob("*/index.html")):  # the docstrings' reStructuredText, converted
        html = page.read_text()
        raw = re.findall(r":(?:class|func|meth|mod|data|attr|doc|exc|obj):`|^\s*=+( +=+)+\s*$", html, re.M)
        assert not raw, (page, raw[:3])
        assert "``" not in re.sub(r"<pre.*?</pre>", "", html, flags=re.S), page
    assert 'href="../../realism/"' in api  # a docs page a docstring names is a link
    assert 'not included in the "nav"' not in proc.stderr, proc.stderr[-3000:]  # every page has its place


def test_rst_docstrings_convert_to_markdown():
    """The docs build's converter (docs/_hooks/rst.py) against hand-written Markdown."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("rst", REPO / "docs" / "_hooks" / "rst.py")
    rst = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rst)
    text = """Runs :class:`~softarm_gym.envs.core.SoftArmEnv` and :func:`softarm_gym.make_x`; see ``docs/realism.md``.

==========  ===  ====================
mode        A    meaning
==========  ===  ====================
curvature   n    set-points of the
                 segments
piston      2n   set-points | pistons
==========  ===  ====================

Example::

    env = make()
"""
    assert (
        rst.to_markdown(text)
        == """Runs `SoftArmEnv` and `softarm_gym.make_x`; see [docs/realism.md](../realism.md).


| mode | A | meaning |
|---|---|---|
| curvature | n | set-points of the segments |
| piston | 2n | set-points \\| pistons |


Example:

    env = make()
"""
    )


def _python_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), re.S)


def test_the_readme_and_model_card_snippets_run(tmp_path):
    """Every Python block of the README and the shipped policy's model card runs as written, in a fresh process."""
    blocks = _python_blocks(REPO / "README.md") + _python_blocks(
        REPO / "softarm_gym" / "policies" / "reach_residual_rig" / "README.md"
    )
    assert len(blocks) >= 3  # the env tour, "Use the shipped policy", the card's "Use"
    for code in blocks:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=tmp_path)
        assert out.returncode == 0, code + out.stderr[-3000:]
