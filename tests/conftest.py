"""Shared fixtures. Rendering is headless; vergence picks the GL backend on import."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from hypothesis import settings

import vergence  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

# Property tests check values, not speed: on a shared 2-core machine one example can take
# longer than Hypothesis's default 200 ms deadline without anything being wrong.
settings.register_profile("vergence", deadline=None)
settings.load_profile("vergence")
