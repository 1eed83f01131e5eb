"""Shared fixtures. Rendering is headless; vergence picks the GL backend on import."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import vergence  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
