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
    # Mesa's software rasteriser starts a thread per core in every process; env
    # workers render in parallel, so one thread each avoids oversubscribing the CPU.
    os.environ.setdefault("LP_NUM_THREADS", "1")


def check_render_backend() -> None:
    """Raise a clear error if MuJoCo was imported with a windowed backend on a headless machine.

    That happens when ``mujoco`` (e.g. through ``torchrl``) is imported before
    ``wldm`` and ``MUJOCO_GL`` is unset.
    """
    import platform

    from mujoco import gl_context

    chosen = getattr(gl_context, "_MUJOCO_GL", "")
    if platform.system() == "Linux" and chosen in ("", "glfw", "glx") and not os.environ.get("DISPLAY"):
        wanted = choose_gl_backend() or "egl"
        raise RuntimeError(
            "MuJoCo was imported before wldm could select a headless OpenGL backend "
            f"(MUJOCO_GL={chosen or 'unset'}, no DISPLAY). Import wldm before torchrl/mujoco, "
            f"or run with MUJOCO_GL={wanted}."
        )
