"""A simulated stereo source with a real camera's faults (the ``[camera]`` config section).

:class:`RealisticStereoSource` implements :class:`~vergence.robots.protocols.StereoSource`
like :class:`~vergence.sim.render.StereoRenderer`, but each image goes through
:class:`~vergence.sim.optics.CameraEffects` (motion blur over the exposure → lens distortion →
defocus by the target's depth → sensor noise) and the rig in each frame is the one the
*tracker* is told (:class:`~vergence.sim.optics.RigCalibrationError`): a pinhole model when
``camera.lens_known`` is false (as in the seeds, whose trackers project with an ideal camera,
seed 000 Sect. 3), the true lens otherwise, and the calibration error drawn once per run.

How the images are made (ground truth stays on this side; the tracker sees images and its rig):

* Lens: the scene is rendered as a pinhole image at :func:`~vergence.sim.optics.covering_intrinsics`
  (same focal length, larger image, so the distorted 640x480 view loses no field) by changing
  the MuJoCo cameras' ``fovy`` for the render only, then remapped through OpenCV's
  ``(k1, k2, p1, p2, k3)`` model.
* Motion blur: ``subframes`` renders at the midpoints of ``[t − exposure_s, t]``, each with
  the target at its true pose then (the scene's trajectory) and the joints extrapolated back
  along their current velocity (first order: exact for constant joint speed over the
  exposure, ~1/60 s), then averaged. The state is restored exactly afterwards.
* Defocus: one thin-lens blur per image for the marker's depth in that camera (the seeds'
  uniform background makes a depth map unnecessary).
* Noise: shot + read noise, 8-bit quantisation, seeded by ``run.seed``.

Not here: the eye joints' open-loop angles (``camera.eye_open_loop``), which act on the head's
commands and on the rig rather than on the images (:mod:`vergence.sim.open_loop_eyes`).
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable
from types import TracebackType

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.config import CameraSection
from vergence.errors import RenderError
from vergence.gl import INSTALL_HINT
from vergence.sim.optics import (
    CameraEffects,
    Defocus,
    MotionBlur,
    RigCalibrationError,
    SensorNoise,
    covering_intrinsics,
)
from vergence.sim.scene import fovy_deg
from vergence.sim.world import SimWorld
from vergence.spatial import inv_T
from vergence.vision.camera import CameraIntrinsics, StereoRig
from vergence.vision.frame import StereoFrame

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]


def true_intrinsics(pinhole: CameraIntrinsics, cam: CameraSection) -> CameraIntrinsics:
    """The real camera: the scene's pinhole intrinsics with the configured lens."""
    if not cam.distorts:
        return pinhole
    d = [float(v) for v in cam.dist] + [0.0] * (5 - len(cam.dist))
    return dataclasses.replace(pinhole, dist=tuple(d))


def rig_error(cam: CameraSection) -> RigCalibrationError:
    """The calibration error the tracker's rig carries (drawn once from ``calibration_seed``)."""
    return RigCalibrationError.draw(
        cam.calibration_seed,
        cam.focal_error_sigma,
        cam.principal_point_sigma_px,
        cam.rotation_sigma_rad,
        cam.translation_sigma_m,
        lens_known=cam.lens_known,
    )


class RealisticStereoSource:
    """Stereo frames of a :class:`SimWorld` through real cameras (see the module docstring).

    ``target_pose(t)``: the target's true pose ``W T_M`` at time ``t`` (the scene's
    trajectory), needed only with motion blur. ``seed``: the sensor noise's seed.
    """

    has_images = True

    def __init__(
        self,
        world: SimWorld,
        cam: CameraSection,
        target_pose: Callable[[float], F64] | None = None,
        seed: int = 0,
    ) -> None:
        self.world = world
        self.cam = cam
        pinhole = world.spec.intrinsics
        self.camera = true_intrinsics(pinhole, cam)
        self.source_intr = covering_intrinsics(self.camera) if cam.distorts else pinhole
        defocus = (
            Defocus(cam.defocus_focal_length_m, cam.defocus_f_number, cam.focus_distance_m)
            if cam.defocus_f_number is not None
            else None
        )
        noise = SensorNoise(cam.full_well_e, cam.read_noise_e) if cam.noise else None
        self.effects = {
            side: CameraEffects(self.camera, self.source_intr, defocus, noise, seed=seed + k)
            for k, side in enumerate(("left", "right"))
        }
        self.blur = MotionBlur(cam.exposure_s, cam.subframes) if cam.exposure_s is not None else None
        if self.blur is not None and target_pose is None:
            raise RenderError("motion blur needs the target's trajectory (target_pose)")
        self.target_pose = target_pose
        self.rig_error = rig_error(cam)
        m = world.model
        src = self.source_intr
        m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), src.width)
        m.vis.global_.offheight = max(int(m.vis.global_.offheight), src.height)
        self._fovy = fovy_deg(src)
        self._cams = [world.cam_ids[s] for s in ("left", "right")]
        try:
            self._r = mujoco.Renderer(m, height=src.height, width=src.width)
        except Exception as exc:  # GL context creation failures come in many types
            raise RenderError(
                f"could not create a headless OpenGL context ({exc}); "
                f"{INSTALL_HINT}. Run `vergence doctor` for details."
            ) from exc
        self._index = 0

    # --- rendering ---------------------------------------------------------------------
    def _render_both(self) -> tuple[U8, U8]:
        """Pinhole renders of both cameras at the source (covering) intrinsics."""
        m, d = self.world.model, self.world.data
        old = m.cam_fovy[self._cams].copy()
        m.cam_fovy[self._cams] = self._fovy
        try:
            out = []
            for side in ("left", "right"):
                self._r.update_scene(d, camera=self.world.cam_ids[side])
                out.append(self._r.render().copy())
        finally:
            m.cam_fovy[self._cams] = old
        return out[0], out[1]

    def _exposure(self) -> tuple[list[U8], list[U8]]:
        """The sub-exposure renders (one render without motion blur)."""
        if self.blur is None:
            left, right = self._render_both()
            return [left], [right]
        assert self.target_pose is not None
        w = self.world
        d = w.data
        t = w.t
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        mpos, mquat = d.mocap_pos.copy(), d.mocap_quat.copy()
        lefts, rights = [], []
        try:
            for ts in self.blur.times(t):
                dt = float(ts - t)  # <= 0
                d.qpos[:] = qpos
                mujoco.mj_integratePos(w.model, d.qpos, qvel, dt)
                w.set_target(self.target_pose(float(ts)))
                mujoco.mj_kinematics(w.model, d)
                mujoco.mj_camlight(w.model, d)
                a, b = self._render_both()
                lefts.append(a)
                rights.append(b)
        finally:
            d.qpos[:] = qpos
            d.mocap_pos[:] = mpos
            d.mocap_quat[:] = mquat
            w.forward()
        return lefts, rights

    def _target_depth(self, side: str) -> float:
        T_cm = inv_T(self.world.camera_pose(side)) @ self.world.target_pose()
        return float(T_cm[2, 3])

    # --- StereoSource ---------------------------------------------------------------------
    def capture(self) -> StereoFrame:
        """Both images through the camera effects and the tracker's rig, at the world's
        current instant."""
        self.world.forward()
        true_rig = self.world.stereo_rig()
        lefts, rights = self._exposure()
        depth = {s: self._target_depth(s) for s in ("left", "right")}
        left = self.effects["left"].process(lefts, depth["left"])
        right = self.effects["right"].process(rights, depth["right"])
        rig = self.tracker_rig(true_rig)
        f = StereoFrame(self.world.t, left, right, rig, self._index)
        self._index += 1
        return f

    def tracker_rig(self, true_rig: StereoRig) -> StereoRig:
        """The rig the tracker is told, from the true (pinhole-model) rig at exposure."""
        lens_rig = dataclasses.replace(true_rig, left=self.camera, right=self.camera)
        return self.rig_error.tracker_rig(lens_rig)

    def close(self) -> None:
        if getattr(self, "_r", None) is not None:
            self._r.close()
            self._r = None  # type: ignore[assignment]

    def __enter__(self) -> RealisticStereoSource:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __del__(self) -> None:  # best effort; explicit close() is the rule
        with contextlib.suppress(Exception):
            self.close()
