"""Headless stereo rendering of the two head cameras: the simulation's stereo sources.

:class:`StereoRenderer` and :class:`RigOnlySource` implement
:class:`~vergence.robots.protocols.StereoSource`. Shadows are off in the model (they cost
3-4x render time on a CPU renderer). The renderer owns an OpenGL context per thread that
renders: close it (or use it as a context manager).

A capture comes in two stages so that the pixels can be made on another thread while the
simulation moves on: :meth:`StereoRenderer.expose` copies what the images depend on (joint
and mocap positions, the rig) at the frame's instant, :meth:`StereoRenderer.develop` turns
that copy into images on a scratch copy of the simulation state. ``capture()`` is both at
once; the images are the same bytes either way and on any thread.
"""

from __future__ import annotations

import contextlib
import threading
from dataclasses import dataclass
from types import TracebackType

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.errors import RenderError
from vergence.gl import INSTALL_HINT
from vergence.sim.world import SimWorld
from vergence.vision.camera import StereoRig
from vergence.vision.frame import StereoFrame


@dataclass(frozen=True)
class Exposure:
    """What a frame's images depend on, copied at its instant (see :meth:`StereoRenderer.expose`)."""

    t: float
    index: int
    rig: StereoRig
    qpos: NDArray[np.float64]
    mocap_pos: NDArray[np.float64]
    mocap_quat: NDArray[np.float64]


class StereoRenderer:
    """Renders left/right RGB images of a :class:`SimWorld` with the rig at exposure."""

    has_images = True

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        self._lock = threading.Lock()
        self._per_thread: dict[int, tuple[mujoco.Renderer, mujoco.MjData]] = {}
        self._context()  # fail here, not at the first frame, where there is no GL
        self._index = 0

    def _context(self) -> tuple[mujoco.Renderer, mujoco.MjData]:
        """This thread's renderer (an OpenGL context is current in one thread only) and its
        scratch simulation state."""
        key = threading.get_ident()
        found = self._per_thread.get(key)
        if found is None:
            intr = self.world.spec.intrinsics
            try:
                r = mujoco.Renderer(self.world.model, height=intr.height, width=intr.width)
            except Exception as exc:  # GL context creation failures come in many types
                raise RenderError(f"could not create a headless OpenGL context ({exc}); "
                                  f"{INSTALL_HINT}. Run `vergence doctor` for details.") from exc
            found = (r, mujoco.MjData(self.world.model))
            with self._lock:
                self._per_thread[key] = found
        return found

    def render(self, side: str) -> NDArray[np.uint8]:
        """One camera's image of the world as it is now (this thread's context)."""
        r, _ = self._context()
        r.update_scene(self.world.data, camera=self.world.cam_ids[side])
        return r.render().copy()

    def expose(self) -> Exposure:
        """Stage 1 of a capture, on the simulation's thread: the rig and the positions the
        images depend on, at the world's current instant (kinematics brought up to date)."""
        w = self.world
        w.forward()
        d = w.data
        e = Exposure(w.t, self._index, w.stereo_rig(), d.qpos.copy(), d.mocap_pos.copy(),
                     d.mocap_quat.copy())
        self._index += 1
        return e

    def develop(self, e: Exposure) -> StereoFrame:
        """Stage 2, on any thread: both images of an exposure, rendered from a scratch state
        with the exposure's positions (the world may have moved on meanwhile)."""
        r, d = self._context()
        m = self.world.model
        d.qpos[:] = e.qpos
        d.mocap_pos[:] = e.mocap_pos
        d.mocap_quat[:] = e.mocap_quat
        mujoco.mj_fwdPosition(m, d)
        images = []
        for side in ("left", "right"):
            r.update_scene(d, camera=self.world.cam_ids[side])
            images.append(r.render().copy())
        return StereoFrame(e.t, images[0], images[1], e.rig, e.index)

    def capture(self) -> StereoFrame:
        """Both images and the rig, all at the world's current instant."""
        return self.develop(self.expose())

    def close_thread(self) -> None:
        """Release the calling thread's context (a thread that rendered calls this before it
        ends; :meth:`close` releases the rest)."""
        with self._lock:
            found = self._per_thread.pop(threading.get_ident(), None)
        if found is not None:
            found[0].close()

    def close(self) -> None:
        with self._lock:
            rest, self._per_thread = list(getattr(self, "_per_thread", {}).values()), {}
        for r, _ in rest:
            r.close()

    def __enter__(self) -> StereoRenderer:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __del__(self) -> None:  # best effort; explicit close() is the rule
        with contextlib.suppress(Exception):
            self.close()


class RigOnlySource:
    """Frames with the rig at exposure and empty images, for trackers that need no pixels
    (the oracle of controller studies, when ``run.render`` is off)."""

    has_images = False

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        self._index = 0
        self._empty = np.zeros((0, 0, 3), np.uint8)

    def capture(self) -> StereoFrame:
        self.world.forward()
        f = StereoFrame(self.world.t, self._empty, self._empty, self.world.stereo_rig(), self._index)
        self._index += 1
        return f

    def close(self) -> None:
        """Nothing to release."""
