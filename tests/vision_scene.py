"""Tiny standalone MuJoCo scene for vision tests: the 3-ball marker and two cameras.

The world frame of the scene *is* the rig's reference frame Σ_ref. Each camera is built from
the rig's OpenCV pose: MuJoCo cameras look along their −z with y up, so
``R_mujoco = R_opencv · diag(1, −1, −1)``, i.e. ``xyaxes = (x_cv, −y_cv)``; MuJoCo's
``fovy`` is the vertical field of view. Shadows are off (cheap, and what the simulator does).
This helper may later be replaced by the real simulator's renderer.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vergence.marker import DEFAULT_MARKER, Marker3D
from vergence.spatial import look_at
from vergence.vision.camera import CameraIntrinsics, StereoRig
from vergence.vision.frame import StereoFrame

#: The desired relation of the seeds, Ed ψ_M = (0, −100 mm, 545 mm) (seed 000 eq. 18).
TARGET = np.array([0.0, -0.100, 0.545])


def make_rig(
    target: ArrayLike = TARGET, baseline: float = 0.24, hfov_deg: float = 46.0
) -> StereoRig:
    """Vergence stereo rig: cameras at x = ∓b/2 in Σ_ref, both aimed at ``target``."""
    intr = CameraIntrinsics.from_fov(640, 480, hfov_deg)
    h = baseline / 2.0
    return StereoRig(intr, intr, look_at([-h, 0.0, 0.0], target), look_at([h, 0.0, 0.0], target))


def _cam_xml(name: str, T: NDArray[np.float64], fovy: float) -> str:
    x = T[:3, 0]
    y = -T[:3, 1]
    p = T[:3, 3]
    ax = " ".join(f"{v:.9f}" for v in (*x, *y))
    pos = " ".join(f"{v:.9f}" for v in p)
    return f'<camera name="{name}" pos="{pos}" xyaxes="{ax}" fovy="{fovy:.9f}"/>'


class VisionScene:
    """Renders stereo frames of the marker at given poses in Σ_ref."""

    def __init__(self, rig: StereoRig, marker: Marker3D = DEFAULT_MARKER, backdrop: bool = True):
        self.rig = rig
        w, h = rig.left.width, rig.left.height
        balls = "\n".join(
            f'<geom type="sphere" size="{b.radius}" pos="{" ".join(map(str, b.center))}" '
            f'rgba="{b.rgb[0]} {b.rgb[1]} {b.rgb[2]} 1" material="matte"/>'
            for b in marker.balls
        )
        wall = (
            '<geom type="box" size="1.5 1.5 0.01" pos="0 0 1.6" '
            'rgba="0.55 0.55 0.55 1" material="matte"/>'
            if backdrop
            else ""
        )
        xml = f"""
<mujoco>
  <visual>
    <global offwidth="{w}" offheight="{h}"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
  </visual>
  <asset><material name="matte" specular="0" shininess="0" reflectance="0"/></asset>
  <worldbody>
    <light directional="true" pos="0 -1 -1" dir="0 1 1" castshadow="false" diffuse="0.4 0.4 0.4"/>
    {wall}
    {_cam_xml("left", rig.T_ref_left, rig.left.vfov_deg)}
    {_cam_xml("right", rig.T_ref_right, rig.right.vfov_deg)}
    <body name="marker" mocap="true" pos="0 0 0.5">
      {balls}
    </body>
  </worldbody>
</mujoco>"""
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.renderer: mujoco.Renderer | None = mujoco.Renderer(self.model, h, w)

    def render(
        self, position: ArrayLike, quat: ArrayLike = (1.0, 0.0, 0.0, 0.0), t: float = 0.0
    ) -> StereoFrame:
        assert self.renderer is not None, "scene is closed"
        self.data.mocap_pos[0] = np.asarray(position, dtype=np.float64)
        self.data.mocap_quat[0] = np.asarray(quat, dtype=np.float64)
        mujoco.mj_forward(self.model, self.data)
        imgs = []
        for cam in ("left", "right"):
            self.renderer.update_scene(self.data, camera=cam)
            imgs.append(self.renderer.render().copy())
        return StereoFrame(t, imgs[0], imgs[1], self.rig)

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def __enter__(self) -> VisionScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_FRAMES: dict[str, StereoFrame] = {}

#: Offset of the test marker from the desired relation and its orientation ε.
TEST_OFFSET = np.array([0.02, 0.015, -0.04])
TEST_EPS = np.array([0.05, -0.04, 0.08])


def cached_frame(kind: str) -> StereoFrame:
    """Cached synthetic frames: "3" marker at TARGET + TEST_OFFSET facing the cameras,
    "6" the same position turned by ε = TEST_EPS. Rendered once per test session."""
    if kind not in _FRAMES:
        from vergence.spatial import eps_to_quat

        q = eps_to_quat(TEST_EPS) if kind == "6" else np.array([1.0, 0.0, 0.0, 0.0])
        with VisionScene(make_rig()) as scene:
            _FRAMES[kind] = scene.render(TARGET + TEST_OFFSET, q)
    return _FRAMES[kind]
