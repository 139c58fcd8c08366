"""Say so when this process compiles the numba kernels (the first run after install).

The kernels are compiled with ``cache=True``: numba writes them next to their modules
(or to a user-wide cache where the package folder is read-only), so only the first
process after an install or an upgrade compiles (about 10-15 s on 2 cores); later ones
load the machine code in milliseconds.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

__all__ = ["announce_first_compile"]

_announced = False


def _cached(kernel: Any) -> bool:
    try:  # numba's cache index of this kernel (a private attribute: if it moves, say nothing)
        return Path(kernel._cache._cache_file._index_path).is_file()
    except AttributeError:
        return True


def announce_first_compile(*kernels: Any) -> None:
    """One line on stderr, once per process, if any of ``kernels`` is not in numba's cache yet."""
    global _announced
    if _announced or all(_cached(k) for k in kernels):
        return
    _announced = True
    print(
        "softarm-gym: compiling its numba kernels for this machine, once after install "
        "(about 10-15 s; later processes load them from the cache)",
        file=sys.stderr,
        flush=True,
    )
