"""A missing optional dependency names the extra that installs it."""

from __future__ import annotations

import importlib

__all__ = ["MissingExtra", "require"]


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message says which extra brings it."""


def require(module: str, extra: str, name: str | None = None) -> None:
    """Raise :class:`MissingExtra` unless ``module`` imports (and has ``name``: ``mujoco.sysid``
    imports, empty, without the ``mujoco[sysid]`` extra)."""
    message = (
        f"this needs {module}{'' if name is None else '.' + name}, which is in the '{extra}' extra: "
        f"pip install 'softarm-gym[{extra}]' (from a checkout: pip install -e '.[{extra}]')"
    )
    try:
        loaded = importlib.import_module(module)
    except ImportError as error:
        raise MissingExtra(message) from error
    if name is not None and not hasattr(loaded, name):
        raise MissingExtra(message)
