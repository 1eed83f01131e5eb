"""Pick MuJoCo's headless OpenGL backend before ``mujoco`` is imported.

MuJoCo reads ``MUJOCO_GL`` when it is first imported. Without a display and without
``MUJOCO_GL`` it tries GLFW and fails, so vergence chooses for the user: ``egl`` when
libEGL is installed, else ``osmesa`` when libOSMesa is, else it leaves the variable
unset and :func:`backend_report` says what to install. An explicit ``MUJOCO_GL`` always
wins.
"""

from __future__ import annotations

import ctypes.util
import os

INSTALL_HINT = (
    "install the headless OpenGL libraries: on Debian/Ubuntu "
    "`sudo apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri` (EGL) or "
    "`sudo apt-get install libosmesa6` (OSMesa), or set MUJOCO_GL=glfw on a desktop"
)


def available_backends() -> list[str]:
    found = []
    if ctypes.util.find_library("EGL"):
        found.append("egl")
    if ctypes.util.find_library("OSMesa"):
        found.append("osmesa")
    return found


def choose_backend() -> str | None:
    """Set ``MUJOCO_GL`` if unset and return the backend in force (None if none found)."""
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None  # MuJoCo's default (GLFW) works with a display
    found = available_backends()
    if found:
        os.environ["MUJOCO_GL"] = found[0]
        if found[0] == "osmesa":
            os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        return found[0]
    return None


def backend_report() -> dict[str, str]:
    return {
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "(unset)"),
        "found": ", ".join(available_backends()) or "none",
        "hint": INSTALL_HINT,
    }
