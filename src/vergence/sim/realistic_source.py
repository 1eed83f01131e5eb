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

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.config import CameraSection
from vergence.errors import RenderError
from vergence.sim.optics import (
    CameraEffects,
    Defocus,
    MotionBlur,
    RigCalibrationError,
    SensorNoise,
    covering_intrinsics,
)
from vergence.sim.render import Exposure, StereoRenderer
from vergence.sim.scene import fovy_deg
from vergence.sim.world import SimWorld
from vergence.spatial import R_to_quat, inv_T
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


@dataclass(frozen=True)
class RealisticExposure(Exposure):
    """An :class:`~vergence.sim.render.Exposure` with what the camera effects need besides the
    positions: the joint velocities (motion blur extrapolates the joints back along them) and
    the target's depth in each camera (defocus)."""

    qvel: NDArray[np.float64]
    depth: tuple[float, float]


class RealisticStereoSource(StereoRenderer):
    """Stereo frames of a :class:`SimWorld` through real cameras (see the module docstring).

    ``target_pose(t)``: the target's true pose ``W T_M`` at time ``t`` (the scene's
    trajectory), needed only with motion blur. ``seed``: the sensor noise's seed.

    Captures in two stages like its base class: :meth:`expose` (the loop's thread) copies the
    state, the tracker's rig and the target's depths at the frame's instant; :meth:`develop`
    (any thread; the pipelined loop's tracker thread) renders the pinhole views from a
    scratch state, sub-exposures included, and puts them through the camera effects. The
    noise draws follow the frames' order, so a run is the same on one thread or two.
    """

    def __init__(
        self,
        world: SimWorld,
        cam: CameraSection,
        target_pose: Callable[[float], F64] | None = None,
        seed: int = 0,
    ) -> None:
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
        src = self.source_intr
        self._fovy = fovy_deg(src)
        self._cams = [world.cam_ids[s] for s in ("left", "right")]
        super().__init__(world, size=(src.width, src.height))

    # --- rendering ---------------------------------------------------------------------
    def _render_both(self, d: mujoco.MjData) -> NDArray[np.uint8]:
        """(2, H, W, 3) pinhole renders of both cameras of ``d`` (kinematics up to date) at
        the source (covering) intrinsics: the cameras' ``fovy`` is changed for the render
        only (nothing but rendering reads it, and one thread renders at a time)."""
        m = self.world.model
        gt = self._context()
        old = m.cam_fovy[self._cams].copy()
        m.cam_fovy[self._cams] = self._fovy
        try:
            return gt.images(m, d)
        finally:
            m.cam_fovy[self._cams] = old

    def _sub_exposures(self, e: RealisticExposure) -> tuple[list[U8], list[U8]]:
        """The sub-exposure renders of an exposure (one render without motion blur), on this
        thread's scratch state."""
        m = self.world.model
        d = self._context().data
        d.qpos[:] = e.qpos
        d.mocap_pos[:] = e.mocap_pos
        d.mocap_quat[:] = e.mocap_quat
        if self.blur is None:
            mujoco.mj_fwdPosition(m, d)
            both = self._render_both(d)
            return [both[0]], [both[1]]
        assert self.target_pose is not None
        mocap = self.world.target_mocap
        lefts, rights = [], []
        for ts in self.blur.times(e.t):
            dt = float(ts - e.t)  # <= 0
            d.qpos[:] = e.qpos
            mujoco.mj_integratePos(m, d.qpos, e.qvel, dt)
            T = self.target_pose(float(ts))
            d.mocap_pos[mocap] = T[:3, 3]
            d.mocap_quat[mocap] = R_to_quat(T[:3, :3])
            mujoco.mj_kinematics(m, d)
            mujoco.mj_camlight(m, d)
            both = self._render_both(d)
            lefts.append(both[0])
            rights.append(both[1])
        return lefts, rights

    def _target_depth(self, side: str) -> float:
        T_cm = inv_T(self.world.camera_pose(side)) @ self.world.target_pose()
        return float(T_cm[2, 3])

    # --- StereoSource ---------------------------------------------------------------------
    def expose(self) -> RealisticExposure:
        """Stage 1, on the simulation's thread: the state at the world's current instant,
        the rig the tracker is told and the target's depth in each camera."""
        w = self.world
        w.forward()
        d = w.data
        e = RealisticExposure(
            w.t, self._index, self.tracker_rig(w.stereo_rig()), d.qpos.copy(),
            d.mocap_pos.copy(), d.mocap_quat.copy(), qvel=d.qvel.copy(),
            depth=(self._target_depth("left"), self._target_depth("right")))
        self._index += 1
        return e

    def develop(self, e: Exposure) -> StereoFrame:
        """Stage 2, on any thread: both images of an exposure through the camera effects."""
        if not isinstance(e, RealisticExposure):
            raise TypeError("RealisticStereoSource.develop needs the exposure of its own expose()")
        lefts, rights = self._sub_exposures(e)
        left = self.effects["left"].process(lefts, e.depth[0])
        right = self.effects["right"].process(rights, e.depth[1])
        return StereoFrame(e.t, left, right, e.rig, e.index)

    def tracker_rig(self, true_rig: StereoRig) -> StereoRig:
        """The rig the tracker is told, from the true (pinhole-model) rig at exposure."""
        lens_rig = dataclasses.replace(true_rig, left=self.camera, right=self.camera)
        return self.rig_error.tracker_rig(lens_rig)
