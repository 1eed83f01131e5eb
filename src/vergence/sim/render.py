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
import os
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


SIDES = ("left", "right")


class _GLTarget:
    """One thread's OpenGL context with MuJoCo's render context, scene and a scratch state.

    The same calls as :class:`mujoco.Renderer` (``mjv_updateScene`` with every category,
    ``mjr_render`` into the offscreen buffer, ``mjr_readPixels``; the images are the same
    bytes, ``tests/test_render_path.py``), with less around them: one ``make_current`` per
    pair of images instead of one per image, the pixels read into one buffer kept for the
    thread and flipped once into the frame's array (``mujoco.Renderer.render`` flips into a
    temporary and our copy made a third), no render-flag copy per image, and an offscreen
    framebuffer of exactly the images' size: MuJoCo clears and the rasteriser covers the
    whole offscreen buffer, which the scene files make 1280x960 (the model's
    ``offwidth``/``offheight``, set for other users of the model), four times the pixels
    of a 640x480 camera. Measured in ``benchmarks/speed_render.py``.
    """

    def __init__(self, model: mujoco.MjModel, cam_ids: dict[str, int], width: int,
                 height: int, lock: threading.Lock) -> None:
        gl_cls = getattr(mujoco, "GLContext", None)
        if gl_cls is None:
            raise RenderError(f"MuJoCo has no OpenGL backend (MUJOCO_GL="
                              f"{os.environ.get('MUJOCO_GL', '')!r}); {INSTALL_HINT}")
        self.gl = None
        self.con: mujoco.MjrContext | None = None
        try:
            self.gl = gl_cls(width, height)
            self.gl.make_current()
            g = model.vis.global_
            with lock:  # the buffer's size is read from the model when the context is made
                old = (g.offwidth, g.offheight)
                g.offwidth, g.offheight = width, height
                try:
                    self.con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
                finally:
                    g.offwidth, g.offheight = old
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.con)
        except Exception as exc:  # GL context creation failures come in many types
            self.free()
            raise RenderError(f"could not create a headless OpenGL context ({exc}); "
                              f"{INSTALL_HINT}. Run `vergence doctor` for details.") from exc
        self.scene = mujoco.MjvScene(model, maxgeom=10000)
        self.option = mujoco.MjvOption()
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self.cams = {}
        for side in SIDES:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = cam_ids[side]
            self.cams[side] = cam
        self.raw = np.empty((height, width, 3), np.uint8)
        """Bottom-up rows as OpenGL reads them, reused for every image."""
        self.data = mujoco.MjData(model)
        """Scratch simulation state of :meth:`StereoRenderer.develop`."""

    def images(self, model: mujoco.MjModel, data: mujoco.MjData,
               sides: tuple[str, ...] = SIDES) -> NDArray[np.uint8]:
        """(len(sides), H, W, 3) top-down RGB images of ``data`` (kinematics up to date)."""
        assert self.gl is not None and self.con is not None
        self.gl.make_current()
        out = np.empty((len(sides), *self.raw.shape), np.uint8)
        cat = mujoco.mjtCatBit.mjCAT_ALL.value
        for i, side in enumerate(sides):
            mujoco.mjv_updateScene(model, data, self.option, None, self.cams[side], cat,
                                   self.scene)
            mujoco.mjr_render(self.rect, self.scene, self.con)
            mujoco.mjr_readPixels(self.raw, None, self.rect, self.con)
            np.copyto(out[i], self.raw[::-1])
        return out

    def free(self) -> None:
        """Release the contexts (from any thread; the GL context is made current here)."""
        if self.con is not None and self.gl is not None:
            self.gl.make_current()
            self.con.free()
        self.con = None
        if self.gl is not None:
            self.gl.free()
        self.gl = None


class StereoRenderer:
    """Renders left/right RGB images of a :class:`SimWorld` with the rig at exposure."""

    has_images = True

    def __init__(self, world: SimWorld, size: tuple[int, int] | None = None) -> None:
        """``size``: (width, height) of the rendered images (default: the scene's cameras'
        intrinsics; :class:`~vergence.sim.realistic_source.RealisticStereoSource` renders a
        larger pinhole image that its lens model then warps to the cameras' size)."""
        self.world = world
        intr = world.spec.intrinsics
        self.size = size if size is not None else (intr.width, intr.height)
        self._lock = threading.Lock()
        self._per_thread: dict[int, _GLTarget] = {}
        self._context()  # fail here, not at the first frame, where there is no GL
        self._index = 0

    def _context(self) -> _GLTarget:
        """This thread's OpenGL context (current in one thread only), render context and
        scratch simulation state."""
        key = threading.get_ident()
        found = self._per_thread.get(key)
        if found is None:
            found = _GLTarget(self.world.model, self.world.cam_ids, *self.size, self._lock)
            with self._lock:
                self._per_thread[key] = found
        return found

    def render(self, side: str) -> NDArray[np.uint8]:
        """One camera's image of the world as it is now (this thread's context)."""
        img: NDArray[np.uint8] = self._context().images(self.world.model, self.world.data,
                                                         (side,))[0]
        return img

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
        gt = self._context()
        m, d = self.world.model, gt.data
        d.qpos[:] = e.qpos
        d.mocap_pos[:] = e.mocap_pos
        d.mocap_quat[:] = e.mocap_quat
        mujoco.mj_fwdPosition(m, d)
        images = gt.images(m, d)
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
            found.free()

    def close(self) -> None:
        with self._lock:
            rest, self._per_thread = list(getattr(self, "_per_thread", {}).values()), {}
        for gt in rest:
            gt.free()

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
