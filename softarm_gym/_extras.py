"""A missing optional dependency names the extra that installs it."""

from __future__ import annotations

import importlib

__all__ = ["MissingExtra", "require"]


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message says which extra brings it."""


def require(module: str, extra: str) -> None:
    """Raise :class:`MissingExtra` unless ``module`` imports."""
    try:
        importlib.import_module(module)
    except ImportError as error:
        raise MissingExtra(
            f"this needs {module}, which is in the '{extra}' extra: "
            f"pip install 'softarm-gym[{extra}]' (from a checkout: pip install -e '.[{extra}]')"
        ) from error
