"""The layer rules of docs/architecture.md, checked on the source: every folder has a floor, a module
imports only from its own folder and from lower floors (siblings on one floor are independent), so there
are no upward arrows and no folder loops. Imports inside functions count as well as those at the top,
and so does ``importlib.import_module("softarm_gym...")`` with a literal name."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import softarm_gym

PACKAGE = Path(softarm_gym.__file__).parent
DOC = PACKAGE.parent / "docs" / "architecture.md"

FLOORS: tuple[tuple[str, ...], ...] = (
    ("core",),  # params, kinematics, arrays, backend and the private helpers at the package root (_compat
    # resolves deprecated names by string at first use, so an old path adds no arrow)
    ("physics", "tasks", "control", "hardware"),
    ("envs", "policies"),
    ("evaluation", "emulation"),
    ("training", "sysid", "offline"),
    ("leaderboard",),
    ("facade",),  # softarm_gym/__init__.py, cli.py, __main__.py: they name everything
)
FACADE = {"softarm_gym", "softarm_gym.cli", "softarm_gym.__main__"}
FLOOR = {room: level for level, rooms in enumerate(FLOORS) for room in rooms}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def room_of(module: str) -> str:
    if module in FACADE:
        return "facade"
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or ((PACKAGE / parts[-1]).is_dir() and len(parts) == 2) else "core"


def _resolve(module: str, node: ast.ImportFrom, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(path: Path) -> list[tuple[str, int]]:
    """Every ``softarm_gym`` module ``path`` imports, with the line. ``from softarm_gym import X`` counts
    as importing the module that owns X (the root's lazy names), else the root package itself."""
    module, tree = _module_name(path), ast.parse(path.read_text(), str(path))
    found: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, node, path.name == "__init__.py")
            for alias in node.names:
                submodule = f"{target}.{alias.name}"
                if (PACKAGE.parent / submodule.replace(".", "/")).with_suffix(".py").is_file() or (
                    PACKAGE.parent / submodule.replace(".", "/")
                ).is_dir():
                    found.append((submodule, node.lineno))
                elif target == "softarm_gym" and alias.name in softarm_gym._PUBLIC:
                    found.append((f"softarm_gym.{softarm_gym._PUBLIC[alias.name]}", node.lineno))
                else:
                    found.append((target, node.lineno))
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            found.append((node.args[0].value, node.lineno))
    return [(name, line) for name, line in found if name == "softarm_gym" or name.startswith("softarm_gym.")]


def arrows() -> list[tuple[str, str, str, int]]:
    """(from room, to room, module, line) for every import that crosses a folder."""
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = _module_name(path)
        for target, line in imports_of(path):
            here, there = room_of(module), room_of(target)
            if here != there and not (target == "softarm_gym" and here != "facade"):
                out.append((here, there, module, line))
    return out


def test_every_folder_has_a_floor():
    folders = {p.parent.name for p in PACKAGE.rglob("__init__.py") if p.parent != PACKAGE}
    folders = {f for f in folders if (PACKAGE / f).is_dir()}
    assert folders <= set(FLOOR), f"folders without a floor: {sorted(folders - set(FLOOR))}"


def test_no_upward_or_sideways_arrow():
    bad = [
        f"{module}:{line} ({here}, floor {FLOOR[here]}) imports {there} (floor {FLOOR[there]})"
        for here, there, module, line in arrows()
        if FLOOR[there] >= FLOOR[here]
    ]
    assert not bad, "\n".join(bad)


def test_no_folder_loops():
    graph: dict[str, set[str]] = {}
    for here, there, *_ in arrows():
        graph.setdefault(here, set()).add(there)

    def reaches(start: str, goal: str, seen: set[str]) -> bool:
        return any(n == goal or (n not in seen and reaches(n, goal, seen | {n})) for n in graph.get(start, ()))

    loops = [room for room in graph if reaches(room, room, {room})]
    assert not loops, f"folders on a loop: {loops}"


def test_the_checker_sees_an_upward_import(tmp_path, monkeypatch):
    """The checks above can fail: a lazy import of envs from physics is an arrow the rules reject."""
    fake = tmp_path / "softarm_gym"
    (fake / "physics").mkdir(parents=True)
    (fake / "envs").mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "envs" / "__init__.py").write_text("")
    (fake / "envs" / "core.py").write_text("")
    (fake / "physics" / "__init__.py").write_text("")
    (fake / "physics" / "sim.py").write_text("def f():\n    from softarm_gym.envs import core\n")
    monkeypatch.setattr(__import__(__name__), "PACKAGE", fake)
    assert ("physics", "envs", "softarm_gym.physics.sim", 2) in arrows()
    with pytest.raises(AssertionError, match=r"physics\.sim:2"):
        test_no_upward_or_sideways_arrow()


def test_the_doc_draws_every_folder_on_its_floor():
    text = DOC.read_text()
    picture = text[text.index("```") : text.index("```", text.index("```") + 3)]
    for room in FLOOR:
        if room not in ("core", "facade"):
            assert re.search(rf"\b{room}/", picture), f"docs/architecture.md's picture lacks {room}/"
    for level, rooms in enumerate(FLOORS):
        line = f"floor {level}: " + ", ".join(rooms)
        assert line in text, f"docs/architecture.md should list '{line}'"
