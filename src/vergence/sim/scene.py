"""Assemble the simulated scene: PA-10 + eye-vergence head, the 3-ball marker, floor, distractors.

The robot comes from ``assets/pa10_head.xml``; everything that a study varies (camera
separation, camera intrinsics, the target, background distractors) is set here with
MuJoCo's model-editing API (``mujoco.MjSpec``), so one MJCF file serves every study.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources

import mujoco
import numpy as np

from vergence.marker import DEFAULT_MARKER, Marker3D
from vergence.vision.camera import CameraIntrinsics

ROBOT_XML = "pa10_head.xml"
ARM_JOINTS = ("q1", "q2", "q3", "q4", "q5", "q6", "q7")
HEAD_JOINTS = ("q8", "q9", "q10")
ALL_JOINTS = ARM_JOINTS + HEAD_JOINTS


@dataclass(frozen=True)
class Distractor:
    """A coloured box in the background (to test that it does not capture the tracker)."""

    pos: tuple[float, float, float]
    size: tuple[float, float, float]
    rgb: tuple[float, float, float]


@dataclass(frozen=True)
class SceneSpec:
    """What to build. Lengths in metres."""

    camera_half_baseline: float = 0.120
    """l8L = l8R: distance of each camera from the head centre (seed 001: 120 mm, seed 002: 150 mm)."""
    intrinsics: CameraIntrinsics = field(
        default_factory=lambda: CameraIntrinsics.from_fov(640, 480, 46.0)
    )
    marker: Marker3D = DEFAULT_MARKER
    base_pos: tuple[float, float, float] = (-0.25, 0.0, 0.0)
    """Where the PA-10 base stands in the seeds' world frame Σ_W. The seeds' W is not the
    arm's base (their hand and target poses, eq. 21-22 of seed 001, would be out of reach
    from it); 250 mm along -x keeps every default trajectory inside the workspace."""
    floor: bool = False
    antialias_samples: int = 0
    """Offscreen MSAA samples. 0 (default): a 640x480 stereo pair renders in ~5 ms on a 2-core
    CPU renderer instead of ~20 ms with MuJoCo's usual 4; ball edges are then aliased
    (±0.5 px), which the sub-pixel fitness tolerates (tests/test_camera_render.py)."""
    distractors: tuple[Distractor, ...] = ()


def robot_xml_path() -> str:
    return str(resources.files("vergence.assets").joinpath(ROBOT_XML))


def fovy_deg(intr: CameraIntrinsics) -> float:
    """MuJoCo's vertical field of view for the given pinhole intrinsics."""
    return float(np.rad2deg(2.0 * np.arctan((intr.height / 2.0) / intr.fy)))


def build_model(spec: SceneSpec | None = None) -> mujoco.MjModel:
    """Compile the scene into an ``MjModel``."""
    s = spec or SceneSpec()
    ms = mujoco.MjSpec.from_file(robot_xml_path())
    ms.body("pa10_base").pos = list(s.base_pos)
    ms.visual.quality.offsamples = s.antialias_samples
    b = s.camera_half_baseline
    ms.body("cam_right_body").pos = [b, 0.0, 0.0]
    ms.body("cam_left_body").pos = [-b, 0.0, 0.0]
    bar = ms.geom("tilt_bar")
    bar.size = [b + 0.04, 0.012, 0.012]
    fy = fovy_deg(s.intrinsics)
    for name in ("cam_left", "cam_right"):
        ms.camera(name).fovy = fy

    wb = ms.worldbody
    if s.floor:
        wb.add_geom(
            name="floor",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[4.0, 4.0, 0.1],
            rgba=[0.42, 0.42, 0.40, 1.0],
        )
    wb.add_light(name="top", pos=[-0.8, 0.0, 2.5], dir=[0.0, 0.0, -1.0], castshadow=False,
                 diffuse=[0.5, 0.5, 0.5])

    tgt = wb.add_body(name="target", mocap=True, pos=[-1.435, 0.0, 0.440])
    for ball in s.marker.balls:
        tgt.add_geom(
            name=f"ball_{ball.name}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[ball.radius, 0, 0],
            pos=list(ball.center),
            rgba=[*ball.rgb, 1.0],
        )
    # a thin dark stand behind the balls (in the marker's +z, away from the cameras)
    tgt.add_geom(
        name="marker_stand",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.004, 0.004, 0.03],
        pos=[0.0, 0.0, 0.05],
        rgba=[0.15, 0.15, 0.15, 1.0],
    )
    for i, d in enumerate(s.distractors):
        wb.add_geom(
            name=f"distractor{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(d.size),
            pos=list(d.pos),
            rgba=[*d.rgb, 1.0],
        )
    return ms.compile()
