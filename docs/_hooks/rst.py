"""A griffe extension for the docs build: the package's reStructuredText docstrings as Markdown.

The docstrings are written for ``help()`` and Sphinx-style readers (``:class:`~a.B``` roles, ````literals````,
``::`` blocks and simple ``====`` tables); mkdocstrings renders Markdown. Before rendering, each docstring is
converted: a role becomes code (``~`` keeps the last name), a page of the docs named in a literal
(````docs/realism.md````) becomes a link to it, ``::`` ends a paragraph with ``:``, and a simple table
becomes a Markdown table. ``mkdocs.yml`` loads it (``extensions``); ``tests/test_docs.py`` checks that no raw
role or table border is left in the built API pages.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

__all__ = ["RstToMarkdown", "to_markdown"]

_ROLE = re.compile(r":(?:py:)?[a-z]+:`(~?)([^`<]*?)(?:\s*<([^>]*)>)?`")
_PAGE = re.compile(r"``?docs/([A-Za-z0-9_/]+\.md)``?")
_BORDER = re.compile(r"^(\s*)(=+)(\s+=+)*\s*$")


def _role(match: re.Match[str]) -> str:
    tilde, text, target = match.group(1), match.group(2).strip(), match.group(3)
    if target:  # :doc:`the text <target>`
        return f"`{text}`"
    return f"`{text.rsplit('.', 1)[-1] if tilde else text}`"


def _columns(border: str) -> list[tuple[int, int]]:
    return [(m.start(), m.end()) for m in re.finditer(r"=+", border)]


def _cells(line: str, columns: list[tuple[int, int]]) -> list[str]:
    out = []
    for i, (start, _) in enumerate(columns):
        end = columns[i + 1][0] if i + 1 < len(columns) else None
        out.append(line[start:end].strip())
    return out


def _table(lines: list[str], indent: str) -> list[str]:
    """A simple RST table (its lines, borders included) as Markdown; a row whose first cell is empty continues
    the row above it."""
    columns = _columns(lines[0])
    borders = [i for i, line in enumerate(lines) if _BORDER.match(line)]
    header_end = borders[1] if len(borders) > 2 else None
    rows: list[list[str]] = []
    header: list[str] | None = None
    for i, line in enumerate(lines):
        if i in borders:
            if i == header_end and rows:
                header, rows = [" ".join(c) for c in zip(*rows, strict=True)] if len(rows) > 1 else rows[0], []
            continue
        if not line.strip():
            continue
        cells = _cells(line, columns)
        if rows and not cells[0]:
            rows[-1] = [f"{a} {b}".strip() for a, b in zip(rows[-1], cells, strict=True)]
        else:
            rows.append(cells)
    header = header or [""] * len(columns)
    out = [indent + "| " + " | ".join(header) + " |", indent + "|" + "---|" * len(columns)]
    out += [indent + "| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows]
    return out


def _tables(text: str) -> str:
    lines, out, i = text.splitlines(), [], 0
    while i < len(lines):
        match = _BORDER.match(lines[i])
        if match and len(_columns(lines[i])) > 1:
            j, borders = i + 1, 1
            while j < len(lines) and (lines[j].strip() or borders < 2):
                borders += bool(_BORDER.match(lines[j]))
                j += 1
                if borders >= 3 and _BORDER.match(lines[j - 1]):
                    break
            block = lines[i:j]
            if sum(bool(_BORDER.match(b)) for b in block) >= 2:
                out += ["", *_table(block, match.group(1)), ""]
                i = j
                continue
        out.append(lines[i])
        i += 1
    return "\n".join(out) + ("\n" if text.endswith("\n") else "")


def to_markdown(text: str, page_prefix: str = "../") -> str:
    """One docstring's reStructuredText as Markdown (see the module docstring); ``page_prefix``: the way from
    the API page to the docs' folder."""
    text = _tables(text)
    text = _PAGE.sub(lambda m: f"[docs/{m.group(1)}]({page_prefix}{m.group(1)})", text)
    text = _ROLE.sub(_role, text)
    text = re.sub(r"(?m)(\S)::$", r"\1:", text)
    return re.sub(r"(?m)^(\s*)::$", "", text)


class RstToMarkdown(griffe.Extension):
    """Converts every docstring once the object tree is built."""

    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = to_markdown(obj.docstring.value)
