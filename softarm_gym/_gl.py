"""MuJoCo's OpenGL backend, chosen before MuJoCo loads: a machine without a display renders through EGL.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, and without it uses GLFW, which needs a
display. dm_control picks a headless backend itself; so does this package: on Linux with no ``DISPLAY`` or
``WAYLAND_DISPLAY`` and no ``MUJOCO_GL``, importing ``softarm_gym`` sets ``MUJOCO_GL=egl``. A value the user
set is kept, and nothing is changed once ``mujoco`` is loaded (too late to matter); the renderer then says in
one line what to set (:func:`unavailable`).
"""

from __future__ import annotations

import os
import sys

__all__ = ["choose_headless", "unavailable"]


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def choose_headless() -> str | None:
    """Set ``MUJOCO_GL=egl`` where there is no display and nothing chose a backend; returns the value set."""
    if "MUJOCO_GL" in os.environ or not sys.platform.startswith("linux") or _has_display() or "mujoco" in sys.modules:
        return None
    os.environ["MUJOCO_GL"] = "egl"
    return "egl"


def unavailable(error: BaseException) -> str:
    """What to do when MuJoCo's renderer could not get an OpenGL context."""
    chosen = os.environ.get("MUJOCO_GL")
    where = "no display" if not _has_display() else "a display"
    setting = f"MUJOCO_GL={chosen}" if chosen else "MUJOCO_GL unset (GLFW, which needs a display)"
    return (
        f"MuJoCo could not render ({type(error).__name__}: {error}); with {where} and {setting}: set MUJOCO_GL=egl "
        "(or osmesa) before mujoco is first imported (importing softarm_gym first does it where there is no display)"
    )


choose_headless()
