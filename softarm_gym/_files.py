"""Reading files that may come from elsewhere: JSON only, bounded in size and depth, with errors
that name the file (docs/security.md)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")

__all__ = ["MAX_JSON_BYTES", "MAX_JSON_DEPTH", "read_json_object", "load_json", "parse_json_object", "check_writable"]

MAX_JSON_BYTES = 16 << 20
"""The largest JSON file the package reads (a policy's spaces and normalization are a few kB)."""
MAX_JSON_DEPTH = 32
"""Deeper nesting than any file of the package has; deeper would exhaust the parser's recursion."""


def read_json_object(
    path: str | Path, what: str = "file", max_bytes: int = MAX_JSON_BYTES, allow_nan: bool = True
) -> dict[str, Any]:
    """The JSON object in ``path``; ``FileNotFoundError`` or ``ValueError`` naming the file otherwise.
    ``allow_nan``: take NaN and Infinity (Python's ``json.dumps`` writes them) as numbers, for the
    loader's own validation to refuse by field name; False refuses them here."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    size = path.stat().st_size
    if size > max_bytes:
        raise ValueError(f"{path}: {size} bytes is larger than any {what} ({max_bytes} at most)")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: cannot be read as UTF-8 text: {err}") from err
    return parse_json_object(text, str(path), allow_nan)


def load_json(path: str | Path, what: str, build: Callable[[dict[str, Any]], T], valid: str | None = None) -> T:
    """``build(data)`` of the JSON object in ``path`` (:func:`read_json_object`); a bad value is a
    ``ValueError`` that names the file: "<path> is not a valid <valid, else what>: ..."."""
    data = read_json_object(path, what)
    try:
        return build(data)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path} is not a valid {valid or what}: {err}") from err


def parse_json_object(text: str, name: str, allow_nan: bool = False) -> dict[str, Any]:
    """``json.loads`` for untrusted text: an object at the top, bounded nesting, finite numbers only
    (unless ``allow_nan``)."""
    _check_depth(text, name)
    try:
        value = json.loads(text, parse_constant=float if allow_nan else _no_constant)
    except (json.JSONDecodeError, RecursionError) as err:
        raise ValueError(f"{name} is not valid JSON: {err}") from err
    except _NonFinite as err:
        raise ValueError(f"{name}: {err}") from None
    if not isinstance(value, dict):
        raise ValueError(f"{name}: expected a JSON object at the top, got {type(value).__name__}")
    return value


class _NonFinite(ValueError):
    pass


def _no_constant(name: str) -> Any:
    raise _NonFinite(f"non-finite number {name} (JSON has none; write null or a number)")


def _check_depth(text: str, name: str) -> None:
    """Refuse nesting deeper than :data:`MAX_JSON_DEPTH` before parsing (brackets in strings are skipped)."""
    depth, in_string, escaped = 0, False, False
    for char in text:
        if in_string:
            if escaped:
                escaped = False
            elif char == "\\":
                escaped = True
            elif char == '"':
                in_string = False
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            if depth > MAX_JSON_DEPTH:
                raise ValueError(f"{name}: JSON nested deeper than {MAX_JSON_DEPTH} levels")
        elif char in "]}":
            depth -= 1


def check_writable(path: str | Path, what: str, folder: bool = False) -> Path:
    """Fail before a long run, not after it: ``path`` (a file, or a ``folder``) can be written.
    ``SystemExit`` naming ``what`` (the option) and the reason otherwise. Nothing is made: the probe goes in the
    nearest folder that exists, so a run that fails or is stopped later leaves no empty output folder behind."""
    path = Path(path)
    target = path if folder else path.parent
    try:
        if not folder and path.is_dir():
            raise IsADirectoryError(f"{path} is a folder")
        if target.exists() and not target.is_dir():
            raise NotADirectoryError(f"{target} is a file")
        existing = next(p for p in (target, *target.parents) if p.exists())
        if not existing.is_dir():
            raise NotADirectoryError(f"{existing} is a file")
        probe = existing / ".softarm-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise SystemExit(f"{what}: cannot write {path}: {err}") from None
    return path
