"""Headless stereo rendering of the two head cameras.

Shadows are off in the model (they cost 3-4x render time on a CPU renderer). The
renderer owns an OpenGL context: close it (or use it as a context manager).
"""

from __future__ import annotations

import contextlib
from types import TracebackType

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.errors import RenderError
from vergence.gl import INSTALL_HINT
from vergence.sim.world import SimWorld
from vergence.vision.frame import StereoFrame


class StereoRenderer:
    """Renders left/right RGB images of a :class:`SimWorld` with the rig at exposure."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        intr = world.spec.intrinsics
        try:
            self._r = mujoco.Renderer(world.model, height=intr.height, width=intr.width)
        except Exception as exc:  # GL context creation failures come in many types
            raise RenderError(f"could not create a headless OpenGL context ({exc}); "
                              f"{INSTALL_HINT}. Run `vergence doctor` for details.") from exc
        self._index = 0

    def render(self, side: str) -> NDArray[np.uint8]:
        self._r.update_scene(self.world.data, camera=self.world.cam_ids[side])
        return self._r.render().copy()

    def capture(self) -> StereoFrame:
        """Both images and the rig, all at the world's current instant."""
        rig = self.world.stereo_rig()
        left = self.render("left")
        right = self.render("right")
        f = StereoFrame(self.world.t, left, right, rig, self._index)
        self._index += 1
        return f

    def close(self) -> None:
        if getattr(self, "_r", None) is not None:
            self._r.close()
            self._r = None  # type: ignore[assignment]

    def __enter__(self) -> StereoRenderer:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __del__(self) -> None:  # best effort; explicit close() is the rule
        with contextlib.suppress(Exception):
            self.close()
