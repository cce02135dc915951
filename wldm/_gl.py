"""Pick a headless OpenGL backend for MuJoCo before ``mujoco`` is imported.

MuJoCo reads ``MUJOCO_GL`` once, at import.  A user's own setting always wins;
otherwise EGL is used when ``libEGL`` is present and OSMesa when only
``libOSMesa`` is, so rendering works on a machine with no display.
"""

from __future__ import annotations

import ctypes.util
import os


def choose_gl_backend() -> str | None:
    """Return the backend ``MUJOCO_GL`` should name, or ``None`` to leave MuJoCo's default."""
    if "MUJOCO_GL" in os.environ:
        return os.environ["MUJOCO_GL"]
    if os.environ.get("DISPLAY"):
        return None
    if ctypes.util.find_library("EGL"):
        return "egl"
    if ctypes.util.find_library("OSMesa"):
        return "osmesa"
    return None


def configure_gl() -> None:
    """Set ``MUJOCO_GL`` (and PyOpenGL's platform to match) unless the user set it."""
    backend = choose_gl_backend()
    if backend is None or "MUJOCO_GL" in os.environ:
        return
    os.environ["MUJOCO_GL"] = backend
    os.environ.setdefault("PYOPENGL_PLATFORM", backend)
