"""Headless OpenGL backend for mujoco.Renderer: EGL (Mesa works on CPU), OSMesa only as a fallback.

MuJoCo picks its backend from MUJOCO_GL once, when mujoco is first imported, so this runs from the
package __init__ before any simulator module imports mujoco. An explicit MUJOCO_GL is respected.
"""

from __future__ import annotations

import ctypes.util
import os
import sys


def select_gl_backend() -> str:
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if ctypes.util.find_library("EGL") is None and ctypes.util.find_library("OSMesa") is not None:
        print(
            "esb_simulator: libEGL not found, rendering with OSMesa (slow; install libegl1 + mesa for EGL)",
            file=sys.stderr,
        )
        os.environ["MUJOCO_GL"] = "osmesa"
    else:
        os.environ["MUJOCO_GL"] = "egl"
    return os.environ["MUJOCO_GL"]


def gl_backend_in_use() -> str:
    """The backend mujoco actually chose (it may have been imported before select_gl_backend ran)."""
    from mujoco.rendering.classic import gl_context

    return gl_context._MUJOCO_GL or "glfw"
