"""Progress display for the long commands (the suite, reproduction, calibration sweeps).

``with progress(total, "classical p2p"):`` opens a bar; :func:`tick` advances the innermost
open bar (the suite's episode loop calls it, so every part shows its episodes). tqdm draws it
where installed (the ``train`` extra); otherwise one line a part. Off with
``SOFTARM_GYM_PROGRESS=0`` (tests set it), and when stderr is not a terminal the bar refreshes
only every 10 s so that CI logs stay short.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["progress", "tick", "write", "enabled"]

_open: list[Any] = []


def enabled() -> bool:
    return os.environ.get("SOFTARM_GYM_PROGRESS", "1") != "0"


class _Line:
    """The fallback without tqdm: one line when the part ends."""

    def __init__(self, total: int, desc: str, unit: str) -> None:
        self.total, self.desc, self.unit, self.n, self.start = total, desc, unit, 0, time.perf_counter()

    def update(self, n: int = 1) -> None:
        self.n += n

    def close(self) -> None:
        print(
            f"{self.desc}: {self.n}/{self.total} {self.unit}, {time.perf_counter() - self.start:.0f} s",
            file=sys.stderr,
            flush=True,
        )


@contextmanager
def progress(total: int, desc: str, unit: str = "ep") -> Iterator[None]:
    """A bar of ``total`` steps (``unit``: episodes by default) named ``desc`` while the block runs."""
    if not enabled():
        yield
        return
    try:
        from tqdm import tqdm

        bar: Any = tqdm(
            total=total,
            desc=desc,
            unit=unit,
            leave=True,
            dynamic_ncols=True,
            mininterval=0.5 if sys.stderr.isatty() else 10.0,
        )
    except ImportError:
        bar = _Line(total, desc, unit)
    _open.append(bar)
    try:
        yield
    finally:
        _open.remove(bar)
        bar.close()


def tick(n: int = 1) -> None:
    """Advance the innermost open bar (no-op when none is open). A count past the total raises the total to it
    (SB3 steps whole rollouts, so a run ends a little past its budget), so the bar keeps its percentage."""
    if _open:
        bar = _open[-1]
        if bar.total and bar.n + n > bar.total:
            bar.total = bar.n + n
        bar.update(n)


def write(text: str) -> None:
    """A line to stderr above the open bars (tqdm's ``write``), or plainly when none is open."""
    if _open and not isinstance(_open[-1], _Line):
        from tqdm import tqdm

        tqdm.write(text, file=sys.stderr)
    else:
        print(text, file=sys.stderr, flush=True)
