"""The patient robot (seed 003): a 4-DoF body carrying a 3-DoF eye-vergence head that gazes
at a trainee's face.

* Robot: ``assets/patient.xml`` (Table 1's lengths, centres of mass and masses; the header
  lists every assumption the paper leaves open). Joint groups ``body`` = q1..q4 (waist yaw,
  two lean pitches, roll) and ``head`` = q5 (common tilt), q6 (right pan), q7 (left pan).
  End-effector and stereo reference: the ``head`` site Σ_H on the tilt axis midway between
  the cameras (d_CR = d_CL = 35 mm).
* Limits: position and torque from the MJCF; speed limits (assumed) 1.0 rad/s for the body
  and 3.0 rad/s for the camera motors.
* Start posture: every joint at zero, at rest (the trainee's face straight ahead).
* Target: a textured human head — the face of scikit-image's ``astronaut`` photo on the front
  of a head-shaped mesh (an ellipsoidal cap) with an ellipsoid for the back of the head —
  moving as ``[patient]`` says (:class:`FaceMotion`: static, side to side, rotating,
  turning).
* Control (:mod:`vergence.control.patient`): gaze PBVS of the head's orientation on the body
  (eq. 6-13, the three orientation components: gaze direction and upright roll), open-loop
  rate-limited eye vergence (eq. 15-17), position-PD joint servo (eq. 14).
* Trackers: the oracle (controller studies) or the face model on the RM-GA
  (``tracker.kind = "face"``, :mod:`vergence.vision.face`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.config import PatientSection, RunConfig
from vergence.control.patient import GazeGains, PatientController, PositionPDServo
from vergence.control.safety import SafetyLayer
from vergence.errors import ConfigError
from vergence.robots.joints import JointGroup, JointLayout
from vergence.robots.limits import JointLimits
from vergence.robots.protocols import StereoSource
from vergence.robots.sim import SimRobot, SimScene
from vergence.sim.render import RigOnlySource, StereoRenderer
from vergence.sim.scene import TARGET_BODY, RobotModel, SceneSpec
from vergence.sim.world import SimWorld
from vergence.spatial import make_T, rot_y
from vergence.systems.base import System, configured_tracker
from vergence.vision.camera import CameraIntrinsics
from vergence.vision.face.model import FaceShape
from vergence.vision.tracker import PoseTracker

F64 = NDArray[np.float64]

NAME = "patient"
BODY_SPEED_LIMITS = (1.0, 1.0, 1.0, 1.0)
HEAD_SPEED_LIMITS = (3.0, 3.0, 3.0)
WALL_DISTANCE = 2.0
"""The wall behind the trainee, metres ahead of the robot's head."""
HALF_BASELINE = 0.035
"""d_CR = d_CL = 35 mm (seed 003 eq. 16-17)."""

LAYOUT = JointLayout(
    (
        JointGroup("body", ("q1", "q2", "q3", "q4"), ("waist yaw", "lean 1", "lean 2", "roll")),
        JointGroup("head", ("q5", "q6", "q7"), ("tilt", "right pan", "left pan")),
    )
)

#: the head frame Σ_H in the world at q = 0 (assets/patient.xml: 0.58 + 0.08 + 0.205 + 0.270
#: + 0.3 + 0.070 m up, 0.3 m forward), looking along world +x, x_H to world -y, y_H down
HEAD_POS0 = np.array([0.3, 0.0, 1.505])
R_FACING = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
"""``W R_M`` of a face looking at the robot: Σ_M aligned with Σ_H at q = 0 (x_M to the
robot's image right, y_M down, z_M into the head)."""

ROBOT = RobotModel(
    asset="patient.xml",
    layout=LAYOUT,
    speed_limits=BODY_SPEED_LIMITS + HEAD_SPEED_LIMITS,
    end_effector="head",
    end_effector_group="body",
    reference="head",
    cameras=("cam_left", "cam_right"),
    base_body="patient_base",
)


# --- the face ---------------------------------------------------------------------------
@dataclass(frozen=True)
class FaceGeometry:
    """Where the astronaut photo goes on the head, in the face frame Σ_M (metres).

    Σ_M: origin at the face centre (between the eyes and the mouth, on the plane of the
    cap's rim), x to the right of the image of a viewer facing it, y down, z into the head.
    The photo is cropped to ``crop`` (col0, row0, col1, row1 px of the 512x512 image) and
    mapped at ``scale`` m per pixel onto an ellipsoidal cap that bulges ``bulge`` towards the
    viewer; ``face_px`` is the face centre in the photo.
    """

    crop: tuple[int, int, int, int] = (140, 10, 310, 200)
    face_px: tuple[float, float] = (218.0, 124.0)
    scale: float = 0.22 / 170.0
    bulge: float = 0.03
    skin: tuple[float, float] = (40 * 0.22 / 170.0, 48 * 0.22 / 170.0)
    """Half-width and half-height of the skin ellipse (the face model's surface S_in): with
    ``face_px`` the ellipse (40 x 48 px half-axes at (218, 124) px) whose surface/stripe
    contrast on the photo itself is largest (a grid search over centre and size, 0.33) --
    the model fitted to this trainee's face once, as a user would measure theirs."""
    eyes_px: tuple[tuple[float, float], ...] = ((204.0, 101.0), (247.0, 103.0))
    """The eyes' centres in the photo (OpenCV's bundled eye cascade on the photo, refined on
    its darkest pixels): the face model's dark features, radius ``eye_radius_px``."""
    eye_radius_px: float = 5.0

    def features(self) -> tuple[tuple[float, float, float], ...]:
        """The eyes as discs (x, y, radius) in Σ_M."""
        s = self.scale
        return tuple(
            ((u - self.face_px[0]) * s, (v - self.face_px[1]) * s, self.eye_radius_px * s)
            for u, v in self.eyes_px
        )

    @property
    def cap_centre(self) -> tuple[float, float]:
        c0, r0, c1, r1 = self.crop
        return (
            (0.5 * (c0 + c1) - self.face_px[0]) * self.scale,
            (0.5 * (r0 + r1) - self.face_px[1]) * self.scale,
        )

    @property
    def cap_axes(self) -> tuple[float, float]:
        c0, r0, c1, r1 = self.crop
        return 0.5 * (c1 - c0) * self.scale, 0.5 * (r1 - r0) * self.scale

    def surface_z(self, x: F64, y: F64) -> F64:
        """z_M of the cap's surface at (x, y) (0 on and outside the rim)."""
        cx, cy = self.cap_centre
        a, b = self.cap_axes
        r2 = ((x - cx) / a) ** 2 + ((y - cy) / b) ** 2
        return np.asarray(-self.bulge * np.sqrt(np.clip(1.0 - r2, 0.0, None)), dtype=np.float64)


FACE = FaceGeometry()


@lru_cache(maxsize=1)
def face_texture() -> bytes:
    """The cropped astronaut photo as RGB bytes, rows top to bottom."""
    from skimage import data

    c0, r0, c1, r1 = FACE.crop
    img = np.ascontiguousarray(data.astronaut()[r0:r1, c0:c1, :3], dtype=np.uint8)
    return img.tobytes()


def _cap_mesh(n_r: int = 14, n_a: int = 36) -> tuple[F64, NDArray[np.int32], F64]:
    """Vertices (Σ_M), triangles and texture coordinates of the ellipsoidal face cap."""
    cx, cy = FACE.cap_centre
    a, b = FACE.cap_axes
    c0, r0, c1, r1 = FACE.crop
    verts = [(cx, cy, -FACE.bulge)]
    for i in range(1, n_r + 1):
        s = i / n_r
        for k in range(n_a):
            ang = 2 * np.pi * k / n_a
            x, y = cx + a * s * np.cos(ang), cy + b * s * np.sin(ang)
            verts.append((x, y, float(FACE.surface_z(np.array(x), np.array(y)))))
    V = np.array(verts)
    faces = []
    for k in range(n_a):  # centre fan
        faces.append((0, 1 + k, 1 + (k + 1) % n_a))
    for i in range(n_r - 1):
        base, nxt = 1 + i * n_a, 1 + (i + 1) * n_a
        for k in range(n_a):
            k1 = (k + 1) % n_a
            faces.append((base + k, nxt + k, nxt + k1))
            faces.append((base + k, nxt + k1, base + k1))
    F = np.array(faces, dtype=np.int32)
    # viewer looks along +z_M: keep triangles counter-clockwise seen from -z
    F = F[:, [0, 2, 1]]
    col = V[:, 0] / FACE.scale + FACE.face_px[0]
    row = V[:, 1] / FACE.scale + FACE.face_px[1]
    uv = np.column_stack([(col - c0) / (c1 - c0), (row - r0) / (r1 - r0)])
    return V, F, uv


def add_face_head(ms: mujoco.MjSpec, spec: SceneSpec) -> None:
    """The textured head as the mocap body ``"target"``: the face cap (astronaut photo) and
    an ellipsoid for the back of the head (hair-coloured)."""
    c0, r0, c1, r1 = FACE.crop
    tex = ms.add_texture(name="face_photo", type=mujoco.mjtTexture.mjTEXTURE_2D)
    tex.width, tex.height, tex.nchannel = c1 - c0, r1 - r0, 3
    tex.data = face_texture()
    mat = ms.add_material(name="face_mat")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "face_photo"
    mat.rgba = [1.0, 1.0, 1.0, 1.0]
    mat.specular = 0.05
    mat.emission = 0.3  # the photo's studio lighting, so the skin is not much darker than in it
    V, F, uv = _cap_mesh()
    mesh = ms.add_mesh(name="face_cap")
    mesh.uservert = V.ravel().tolist()
    mesh.userface = F.ravel().tolist()
    mesh.usertexcoord = uv.ravel().tolist()
    # the room's wall behind the trainee (light, like the photo's studio background): a face
    # model's stripe sees hair against it, not a black void that would make "the whole head
    # against the dark" the brightest contrast in view
    ms.worldbody.add_geom(
        name="wall",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.01, 2.0, 1.2],
        pos=[HEAD_POS0[0] + WALL_DISTANCE, 0.0, 1.3],
        rgba=[0.74, 0.72, 0.69, 1.0],
    )
    tgt = ms.worldbody.add_body(name=TARGET_BODY, mocap=True, pos=[1.2, 0.0, 1.5])
    tgt.add_geom(name="face", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="face_cap", material="face_mat")
    a, b = FACE.cap_axes
    cx, cy = FACE.cap_centre
    tgt.add_geom(
        name="head_back",
        type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
        size=[0.95 * a, 0.95 * b, 0.10],
        pos=[cx, cy, 0.085],
        rgba=[0.42, 0.33, 0.24, 1.0],
    )
    tgt.add_geom(
        name="neck",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.05, 0.08, 0],
        pos=[0.0, cy + b + 0.05, 0.08],
        quat=[0.7071068, 0.7071068, 0, 0],
        rgba=[0.55, 0.45, 0.40, 1.0],
    )


def face_shape() -> FaceShape:
    """The face tracker's model of this face: the skin ellipse on the cap, its stripe, the eyes."""
    return FaceShape(*FACE.skin, surface_z=FACE.surface_z, features=FACE.features())


def face_points(n: int = 12) -> F64:
    """Points of the face outline (the skin ellipse on the cap) in Σ_M: the recorder's and
    the oracle's in-view check (the whole face in both images)."""
    ang = 2 * np.pi * np.arange(n) / n
    a, b = FACE.skin
    x, y = a * np.cos(ang), b * np.sin(ang)
    return np.column_stack([x, y, FACE.surface_z(x, y)])


# --- the face's motion ------------------------------------------------------------------
def _min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s)


@dataclass(frozen=True)
class FaceMotion:
    """``W T_M(t)`` of the trainee's face (``[patient]`` of the run config).

    * ``static``: straight ahead of the head at ``distance``, facing it;
    * ``side_to_side`` (seed 003 Sect. 6.2): after ``start`` s, ``side_amplitude`` m to the
      robot's left (world +y) in ``side_duration`` s (minimum-jerk: peak speed
      1.875 · amplitude / duration, 0.375 m/s for the defaults), ``side_pause`` s there,
      and back the same way, facing front throughout;
    * ``rotating`` (Sect. 6.1, Figs. 12-17 plot the object's y and z): a circle of
      ``radius`` in the vertical plane facing the robot, period ``period`` (T = 30, 40 s),
      the face upright and facing the robot;
    * ``turning``: after ``start`` s, the face turns about its vertical axis at
      ``turn_rate`` rad/s up to ``turn_max``, staying where it is (where the face model
      stops matching).
    """

    p: PatientSection

    @property
    def centre(self) -> F64:
        return HEAD_POS0 + np.array([self.p.distance, 0.0, 0.0])

    def pose(self, t: float) -> F64:
        p = self.p
        pos = self.centre.copy()
        R = R_FACING
        tau = t - p.start
        if p.motion == "side_to_side":
            d, w = p.side_duration, p.side_pause
            if tau <= d:
                s = _min_jerk(tau / d)
            elif tau <= d + w:
                s = 1.0
            else:
                s = 1.0 - _min_jerk((tau - d - w) / d)
            pos[1] += p.side_amplitude * s
        elif p.motion == "rotating":
            ang = 2 * np.pi * max(t, 0.0) / p.period
            # starts at the circle's top-centre going left: y = r sin, z = r (cos - 1)
            pos[1] += p.radius * np.sin(ang)
            pos[2] += p.radius * (np.cos(ang) - 1.0)
        elif p.motion == "turning":
            ang = min(max(tau, 0.0) * p.turn_rate, p.turn_max)
            R = R_FACING @ rot_y(ang)  # about y_M (vertical, down): the face turns sideways
        return make_T(R, pos)

    def turn_angle(self, t: float) -> float:
        """The face's turn (rad) at ``t`` (0 unless ``turning``)."""
        if self.p.motion != "turning":
            return 0.0
        return min(max(t - self.p.start, 0.0) * self.p.turn_rate, self.p.turn_max)


# --- the system -------------------------------------------------------------------------
def scene_spec(cfg: RunConfig) -> SceneSpec:
    sc = cfg.scene
    if sc.distractors:
        raise ConfigError("scene.distractors: the patient scene has none (pa10 only)")
    return SceneSpec(
        camera_half_baseline=HALF_BASELINE,
        intrinsics=CameraIntrinsics.from_fov(sc.width, sc.height, sc.hfov_deg),
        floor=sc.floor,
        antialias_samples=sc.antialias_samples,
        robot=ROBOT,
        target=add_face_head,
    )


def build(cfg: RunConfig, tracker: PoseTracker | None = None) -> System:
    """The patient robot at its zero posture, the face on ``[patient]``'s motion, the
    configured tracker (oracle or face), gaze control and the eq. 14 servo."""
    if cfg.robot.servo != "velocity_pi" or cfg.robot.head != "eye_vergence":
        raise ConfigError(
            "robot.servo / robot.head: the patient robot has its own position "
            "servo and eye-vergence head (leave them at their defaults)"
        )
    if cfg.tracker.kind == "blobs":
        raise ConfigError(
            "tracker.kind = 'blobs' tracks the 3-ball marker; the patient scene "
            "has a face: use 'face' or 'oracle'"
        )
    if cfg.tracker.kind == "rmga":
        raise ConfigError(
            "tracker.kind = 'rmga' is the marker's hue model; the patient "
            "scene has a face: use 'face' (the same GA with the face model)"
        )
    world = SimWorld(scene_spec(cfg))
    limits = JointLimits.from_model(world.model, ROBOT)
    safety = SafetyLayer(limits)
    motion = FaceMotion(cfg.patient)
    world.set_q(np.zeros(LAYOUT.n))
    world.set_target(motion.pose(0.0))
    world.forward()
    servo = PositionPDServo(np.diag(world.mass_matrix()), omega=cfg.patient.servo_omega)
    robot = SimRobot(world, servo, safety)
    points = face_points()
    if tracker is not None:
        trk = tracker
    elif cfg.tracker.kind == "face":
        from vergence.vision.face.tracker import face_tracker_from_config

        trk = face_tracker_from_config(cfg)
    else:
        trk = configured_tracker(cfg, motion.pose, points)
    source: StereoSource = (
        StereoRenderer(world) if (cfg.run.render or trk.name != "oracle") else RigOnlySource(world)
    )
    p = cfg.patient
    gains = GazeGains(kp_ori=p.kp_ori, kv_ori=p.kv_ori, eye_step=p.eye_step)
    controller = PatientController(
        robot,
        head_frame=ROBOT.reference,
        half_baseline=HALF_BASELINE,
        frame_period=1.0 / cfg.run.frame_rate,
        gains=gains,
    )
    intr = world.spec.intrinsics
    return System(
        name=NAME,
        robot=robot,
        source=source,
        scene=SimScene(world, motion),  # type: ignore[arg-type]
        tracker=trk,
        controller=controller,
        safety=safety,
        end_effector=ROBOT.end_effector,
        reference=ROBOT.reference,
        intrinsics=(intr, intr),
        target_points=points,
        world=world,
    )
