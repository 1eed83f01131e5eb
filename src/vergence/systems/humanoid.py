"""The upper-torso humanoid of seed 004: a Puma-260-class arm with a 1-DoF gripper servoed by
position-based visual servoing from a pan/tilt stereo head, the gripper tracked by an EKF.

* Robot: ``assets/humanoid.xml`` (its header gives the arm's link lengths and joint ranges with
  their source, the gripper, the LEDs, the head and the blocks). Joint groups ``arm`` = j1..j6,
  ``gripper`` = grip (the grasp-width encoder: ε = 70 mm − 2 grip), ``head`` = pan α, tilt β.
  End-effector: the gripper frame G (site ``gripper``); reference frame of every estimate: the
  head's base frame B (site ``head_base``, eq. 9).
* Cameras: 320x240 at 25 Hz (``run.frame_rate``), parallel, baseline ``humanoid.baseline``
  (100 mm), focal length ``humanoid.focal_px`` (400 px). These are the *model*; the truth may
  differ (mis-calibration).
* Limits: joint ranges and torques from the MJCF; speeds assumed (no public figure found):
  1.5 rad/s for j1-j3, 3 rad/s for the wrist, 50 mm/s per finger, 3 rad/s pan and tilt.
* Joint servo: computed torque (:class:`~vergence.control.servo.ComputedTorqueServo`) on the
  joint-velocity commands, as the Puma's own controller box turns the seed's velocity commands
  into motion.
* Grasping is kinematic: when the fingers close to the block's width with the block between
  them (checked on the truth), the block moves rigidly with the gripper until they open again;
  the gripper has no contact geometry, so a gripper driven into a block or the table is
  detected geometrically and reported (:class:`HumanoidScene`).
* Mis-calibration (``humanoid.miscalibrated``): the true arm base is moved and turned against
  the model (hand-eye), the true cameras' baseline and focal length are scaled, the true arm's
  link lengths are scaled and its joint zeros offset. The controller, the tracker's rig and the
  open-loop baseline use the nominal model only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.config import HumanoidSection, RunConfig
from vergence.control.safety import SafetyLayer
from vergence.control.servo import ComputedTorqueServo
from vergence.errors import ConfigError, ModelError
from vergence.robots.joints import JointGroup, JointLayout
from vergence.robots.limits import JointLimits
from vergence.robots.sim import SimRobot
from vergence.sim.ik import solve_hand_ik
from vergence.sim.render import StereoRenderer
from vergence.sim.scene import RobotModel, SceneSpec
from vergence.sim.world import SimWorld
from vergence.spatial import R_to_quat, inv_T, make_T, quat_to_R, transform_points
from vergence.systems.base import System
from vergence.vision.camera import CameraIntrinsics, StereoRig
from vergence.vision.frame import StereoFrame
from vergence.vision.gripper_tracker import GripperModel, GripperTracker
from vergence.vision.points import H_CB, StereoModel
from vergence.vision.tracker import PoseTracker

F64 = NDArray[np.float64]

NAME = "humanoid"
ARM = ("j1", "j2", "j3", "j4", "j5", "j6")
LAYOUT = JointLayout(
    (
        JointGroup("arm", ARM),
        JointGroup("gripper", ("grip",), ("grasp",)),
        JointGroup("head", ("pan", "tilt"), ("pan alpha", "tilt beta")),
    )
)
SPEED_LIMITS = (1.5, 1.5, 1.5, 3.0, 3.0, 3.0, 0.05, 3.0, 3.0)
BLOCKS = ("blue", "green", "yellow")
BLOCK_RADIUS = 0.022
BLOCK_HEIGHT = 0.040
OPEN_GAP = 0.070
"""Finger gap at grip = 0 (m)."""
#: each LED's outward direction in G (palm faces +y, -y, +x, -x, +y; finger faces +x, -x)
LED_NORMALS = np.array([[0, 1, 0], [0, -1, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0.0]])
FINGERS = ("finger_a", "finger_b")
PALM_HALF = np.array([0.037, 0.017, 0.025])
FINGER_HALF = np.array([0.006, 0.012, 0.03])
#: where the blocks may stand (world x, y) so the arm reaches them from above: an annulus
#: around the arm's base, inside the table and the head's view
BASE_XY = (0.22, -0.30)
REACH = (0.27, 0.37)
REGION_X = (0.27, 0.50)
REGION_Y = (-0.16, 0.06)
DEFAULT_LAYOUT = {"blue": (0.40, -0.05), "green": (0.33, 0.02), "yellow": (0.30, -0.12)}
HEAD_HOME = (0.0, -0.80)
"""Pan, tilt at the start: the head looks at the table."""

#: link lengths in the MJCF that the kinematic mis-calibration scales: (body, axis index)
_LINKS = (("link2", 2), ("link3", 0), ("link4", 0), ("gripper_body", 0))


@dataclass(frozen=True)
class Miscalibration:
    """Truth against model: what the simulated humanoid has that its controller does not know."""

    hand_eye_t: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Arm base displacement (m, world)."""
    hand_eye_rotvec: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Arm base rotation (rad, rotation vector, world)."""
    baseline_scale: float = 1.0
    focal_scale: float = 1.0
    link_scales: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    """Scale of a (base-shoulder), c (upper arm), e (forearm), f (wrist-flange)."""
    joint_offsets: tuple[float, ...] = (0.0,) * 6
    """True joint angle minus encoder reading (rad), j1..j6."""

    @classmethod
    def draw(cls, rng: np.random.Generator, hs: HumanoidSection) -> Miscalibration:
        """Random errors at the configured magnitudes (each at full size, random direction or
        sign: 'at least' the issue's ±10 mm, ±5°, ±5 %)."""

        def unit() -> F64:
            v = rng.normal(size=3)
            return v / np.linalg.norm(v)

        def sign() -> float:
            return float(rng.choice([-1.0, 1.0]))

        t = unit() * hs.hand_eye_mm * 1e-3
        r = unit() * np.deg2rad(hs.hand_eye_deg)
        return cls(
            hand_eye_t=(float(t[0]), float(t[1]), float(t[2])),
            hand_eye_rotvec=(float(r[0]), float(r[1]), float(r[2])),
            baseline_scale=1.0 + sign() * hs.baseline_pct / 100,
            focal_scale=1.0 + sign() * hs.focal_pct / 100,
            link_scales=tuple(1.0 + sign() * hs.link_pct / 100 for _ in _LINKS),
            joint_offsets=tuple(float(rng.uniform(-1, 1)) * np.deg2rad(hs.joint_offset_deg) for _ in ARM),
        )

    def describe(self) -> str:
        t = np.array(self.hand_eye_t) * 1e3
        return (
            f"hand-eye {np.linalg.norm(t):.1f} mm / "
            f"{np.rad2deg(np.linalg.norm(self.hand_eye_rotvec)):.1f} deg, "
            f"baseline x{self.baseline_scale:.3f}, focal x{self.focal_scale:.3f}, links "
            f"x{'/'.join(f'{s:.2f}' for s in self.link_scales)}, joint zeros "
            f"{'/'.join(f'{np.rad2deg(o):+.2f}' for o in self.joint_offsets)} deg"
        )


def _rotvec_quat(rv: Sequence[float]) -> F64:
    v = np.asarray(rv, dtype=np.float64)
    a = float(np.linalg.norm(v))
    if a < 1e-12:
        return np.array([1.0, 0, 0, 0])
    return np.concatenate([[np.cos(a / 2)], np.sin(a / 2) * v / a])


def _edit(mis: Miscalibration, baseline: float) -> Any:
    """The true model's edits: camera baseline, and the mis-calibrated arm."""

    def edit(ms: mujoco.MjSpec, spec: SceneSpec) -> None:
        ms.body("cam_left_body").pos = [0.0, baseline / 2, 0.0]
        ms.body("cam_right_body").pos = [0.0, -baseline / 2, 0.0]
        base = ms.body("puma_base")
        base.pos = list(np.asarray(base.pos) + np.asarray(mis.hand_eye_t))
        base.quat = list(_rotvec_quat(mis.hand_eye_rotvec))
        for (name, ax), s in zip(_LINKS, mis.link_scales, strict=True):
            b = ms.body(name)
            p = np.asarray(b.pos, dtype=np.float64).copy()
            p[ax] *= s
            b.pos = list(p)
        for j, off in zip(ARM, mis.joint_offsets, strict=True):
            body = ms.joint(j).parent
            axis = np.asarray(ms.joint(j).axis, dtype=np.float64)
            q_off = np.concatenate([[np.cos(off / 2)], np.sin(off / 2) * axis / np.linalg.norm(axis)])
            q0 = np.asarray(body.quat, dtype=np.float64)
            # rotate the body about its own joint axis: q_body ⊗ q_off
            from vergence.spatial import quat_mul

            body.quat = list(quat_mul(q0, q_off))

    return edit


def _no_target(ms: mujoco.MjSpec, spec: SceneSpec) -> None:
    """The humanoid tracks its own gripper: the scene body ``target`` is in the MJCF already."""


def _nominal_edit(ms: mujoco.MjSpec, spec: SceneSpec) -> None:
    ms.body("cam_left_body").pos = [0.0, spec.camera_half_baseline, 0.0]
    ms.body("cam_right_body").pos = [0.0, -spec.camera_half_baseline, 0.0]


ROBOT = RobotModel(
    asset="humanoid.xml",
    layout=LAYOUT,
    speed_limits=SPEED_LIMITS,
    end_effector="gripper",
    end_effector_group="arm",
    reference="head_base",
    cameras=("cam_left", "cam_right"),
    base_body="puma_base",
    base_pos=(BASE_XY[0], BASE_XY[1], -0.0502),
    edit=_nominal_edit,
)


def intrinsics(hs: HumanoidSection, focal_scale: float = 1.0) -> CameraIntrinsics:
    f = hs.focal_px * focal_scale
    return CameraIntrinsics(hs.width, hs.height, f, f, (hs.width - 1) / 2.0, (hs.height - 1) / 2.0)


def stereo_model(hs: HumanoidSection) -> StereoModel:
    """The controller's (nominal) camera model."""
    intr = intrinsics(hs)
    return StereoModel(hs.baseline, hs.focal_px, intr.cx, intr.cy)


def nominal_world(hs: HumanoidSection) -> SimWorld:
    """The controller's model of the humanoid (nominal kinematics and cameras; no renderer)."""
    return SimWorld(
        SceneSpec(
            camera_half_baseline=hs.baseline / 2, intrinsics=intrinsics(hs), robot=ROBOT, target=_no_target
        )
    )


def gripper_model(world: SimWorld) -> GripperModel:
    """The LED model g_i^G (Fig. 3) read from ``world``'s MJCF at grip = 0."""
    m = world.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    T_GW = inv_T(make_T(d.site("gripper").xmat.reshape(3, 3), d.site("gripper").xpos))
    pts = np.array([transform_points(T_GW, d.geom(f"led_{i}").xpos[None, :])[0] for i in range(7)])
    slide = np.zeros((7, 3))
    slide[5] = (-1.0, 0.0, 0.0)  # finger_a closes along -x_G
    slide[6] = (1.0, 0.0, 0.0)
    return GripperModel(pts, slide, LED_NORMALS.astype(np.float64))


# --- the simulated humanoid's parts --------------------------------------------------------
class SimLeds:
    """The LEDs of the simulated gripper: lit = emissive red, off = dark."""

    ON = np.array([1.0, 0.05, 0.05, 1.0])
    OFF = np.array([0.12, 0.04, 0.04, 1.0])

    def __init__(self, world: SimWorld) -> None:
        self.model = world.model
        self.ids = [world.model.geom(f"led_{i}").id for i in range(7)]
        self.state = [True] * 7

    def set(self, on: Sequence[bool]) -> None:
        self.state = [bool(x) for x in on]
        for gid, lit in zip(self.ids, self.state, strict=True):
            self.model.geom_rgba[gid] = self.ON if lit else self.OFF


class HumanoidSource:
    """Renders the true cameras; stamps each frame with the *model's* rig: nominal baseline and
    focal length, the pan/tilt encoders through eq. 9, in the head base frame B."""

    has_images = True

    def __init__(self, world: SimWorld, hs: HumanoidSection, T_world_B: F64) -> None:
        self.world = world
        self.renderer = StereoRenderer(world)
        self.intr = intrinsics(hs)
        self.b = hs.baseline
        self.T_world_B = T_world_B
        self.head = LAYOUT.slice("head")
        self._index = 0

    def rig(self, alpha: float, beta: float) -> StereoRig:
        R = H_CB(alpha, beta)
        half = np.array([self.b / 2, 0.0, 0.0])
        return StereoRig(self.intr, self.intr, make_T(R, R @ -half), make_T(R, R @ half), self.T_world_B)

    def capture(self) -> StereoFrame:
        w = self.world
        w.forward()
        alpha, beta = w.state().q[self.head]
        left = self.renderer.render("left")
        right = self.renderer.render("right")
        f = StereoFrame(w.t, left, right, self.rig(float(alpha), float(beta)), self._index)
        self._index += 1
        return f

    def close(self) -> None:
        self.renderer.close()


@dataclass
class SceneLog:
    """What the truth saw: grasps, releases, contacts that should not happen."""

    events: list[str] = field(default_factory=list)
    max_penetration: dict[str, float] = field(default_factory=lambda: dict.fromkeys(BLOCKS, 0.0))
    """Deepest contact of each block while held (driven by the arm), m."""
    collisions: list[str] = field(default_factory=list)
    min_finger_table: float = np.inf


class HumanoidScene:
    """Truth side of the humanoid's scene: the gripper's true pose (what the loop's tracker
    estimates), the kinematic grasp, and checks that nothing is driven through anything."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        m = world.model
        self.gid = {b: m.geom(f"block_{b}").id for b in BLOCKS}
        self.bid = {b: m.body(f"block_{b}").id for b in BLOCKS}
        jadr = {b: m.joint(f"block_{b}") for b in BLOCKS}
        self.qadr = {b: int(jadr[b].qposadr[0]) for b in BLOCKS}
        self.dadr = {b: int(jadr[b].dofadr[0]) for b in BLOCKS}
        self.table = m.geom("table").id
        self.site = m.site("gripper").id
        self.grip_q = int(m.joint("grip").qposadr[0])
        self.held: str | None = None
        self.rel = np.eye(4)
        self.closed_checked = False
        self.log = SceneLog()
        self._geom_block = {v: k for k, v in self.gid.items()}
        self._k = 0

    def gripper_pose(self) -> F64:
        return self.world.site_pose(self.site)

    def block_pose(self, b: str) -> F64:
        d = self.world.data
        i = self.bid[b]
        return make_T(d.xmat[i].reshape(3, 3), d.xpos[i])

    def gap(self) -> float:
        return OPEN_GAP - 2.0 * float(self.world.data.qpos[self.grip_q])

    def set_block(self, b: str, T: F64) -> None:
        d = self.world.data
        a = self.qadr[b]
        d.qpos[a : a + 3] = T[:3, 3]
        d.qpos[a + 3 : a + 7] = R_to_quat(T[:3, :3])
        d.qvel[self.dadr[b] : self.dadr[b] + 6] = 0.0

    def update(self, t: float) -> F64:
        T_WG = self.gripper_pose()
        gap = self.gap()
        if self.held is not None:
            if gap > 2 * BLOCK_RADIUS + 0.004:
                self.log.events.append(f"t={t:.2f} s: released {self.held}{self._placement(self.held)}")
                self.held = None
            else:
                self.set_block(self.held, T_WG @ self.rel)
        if self.held is None and gap <= 2 * BLOCK_RADIUS + 0.001 and not self.closed_checked:
            self.closed_checked = True
            self._try_grasp(t, T_WG)
        if gap > 2 * BLOCK_RADIUS + 0.004:
            self.closed_checked = False
        self._k += 1
        if self._k % 5 == 0:
            self._check(t, T_WG)
        return T_WG

    def _placement(self, b: str) -> str:
        """Where a block is let go, by the truth: above which block (or the table), how far off
        that block's axis and how high its bottom is above the other's top."""
        T = self.block_pose(b)
        p = T[:3, 3]
        tilt = float(np.degrees(np.arccos(np.clip(T[2, 2], -1, 1))))
        # the highest block under it (its axis within a diameter)
        under = [
            (float(self.block_pose(o)[2, 3]), float(np.hypot(*(p[:2] - self.block_pose(o)[:2, 3]))), o)
            for o in BLOCKS
            if o != b and self.block_pose(o)[2, 3] < p[2]
        ]
        under = [u for u in under if u[1] < 2 * BLOCK_RADIUS]
        if under:
            z, off, o = max(under)
            drop = float(p[2] - z - BLOCK_HEIGHT)
            return (
                f" over {o}: {off * 1e3:.1f} mm off its axis, {drop * 1e3:+.1f} mm above it, "
                f"tilt {tilt:.1f} deg"
            )
        return f" over the table, {(p[2] - BLOCK_HEIGHT / 2) * 1e3:+.1f} mm above it"

    def _try_grasp(self, t: float, T_WG: F64) -> None:
        T_GW = inv_T(T_WG)
        for b in BLOCKS:
            T_GB = T_GW @ self.block_pose(b)
            p = T_GB[:3, 3]
            axis = T_GB[:3, 2]
            # between the fingers (x: closing axis; fingers 24 mm wide in y), the fingers
            # (z_G -0.045..0.015) overlapping the block's side by 15 mm or more, upright to ±15°
            overlap = min(0.015, p[2] + BLOCK_HEIGHT / 2) - max(-0.045, p[2] - BLOCK_HEIGHT / 2)
            if (
                abs(p[0]) <= OPEN_GAP / 2 - BLOCK_RADIUS
                and abs(p[1]) <= 0.012
                and overlap >= 0.015
                and abs(axis[2]) > np.cos(np.deg2rad(15))
            ):
                T_GB = T_GB.copy()
                T_GB[0, 3] = 0.0  # the closing fingers centre the block
                self.rel = T_GB
                self.held = b
                self.log.events.append(
                    f"t={t:.2f} s: grasped {b} (off-centre {p[0] * 1e3:+.1f} mm "
                    f"across, {p[1] * 1e3:+.1f} mm along the fingers)"
                )
                self.set_block(b, T_WG @ T_GB)
                return
        self.log.events.append(f"t={t:.2f} s: gripper closed on nothing")

    def _check(self, t: float, T_WG: F64) -> None:
        d = self.world.data
        n = d.ncon
        if n:
            geoms = d.contact.geom[:n]
            dist = d.contact.dist[:n]
            for (g1, g2), dd in zip(geoms, dist, strict=True):
                b1, b2 = self._geom_block.get(int(g1)), self._geom_block.get(int(g2))
                # the held block is driven by the arm: how deep it is pushed into the table or
                # another block (a dropped block's contact impact is not counted)
                if (
                    self.held is not None
                    and self.held in (b1, b2)
                    and -dd > self.log.max_penetration[self.held]
                ):
                    self.log.max_penetration[self.held] = float(-dd)
        # gripper geometry against the blocks it does not hold, and the table top (z = 0)
        R, o = T_WG[:3, :3], T_WG[:3, 3]
        # closing fingers that meet a block between them push it to the centre: that is the
        # grasp (judged by _try_grasp); only an open hand or the palm running into one counts
        pts = self._gripper_points(R, o, fingers=self.gap() >= OPEN_GAP - 0.004)
        self.log.min_finger_table = min(
            self.log.min_finger_table, float(self._gripper_points(R, o)[:, 2].min())
        )
        for b in BLOCKS:
            if b == self.held:
                continue
            T_BW = inv_T(self.block_pose(b))
            q = transform_points(T_BW, pts)
            inside = (np.hypot(q[:, 0], q[:, 1]) < BLOCK_RADIUS - 0.0015) & (
                np.abs(q[:, 2]) < BLOCK_HEIGHT / 2 - 0.0015
            )
            if inside.any() and not any(c.endswith(f" {b}") for c in self.log.collisions):
                self.log.collisions.append(f"t={t:.2f} s: gripper ran into {b}")

    def _gripper_points(self, R: F64, o: F64, fingers: bool = True) -> F64:
        """Corners and centres of the palm and finger boxes, in the world."""
        s = float(self.world.data.qpos[self.grip_q])
        signs = np.array(
            [[sx, sy, sz] for sx in (-1, 0, 1) for sy in (-1, 0, 1) for sz in (-1, 0, 1)], dtype=np.float64
        )
        boxes = [
            (np.array([0.0, 0.0, -0.07]), PALM_HALF),
            (np.array([0.041 - s, 0.0, -0.015]), FINGER_HALF),
            (np.array([-0.041 + s, 0.0, -0.015]), FINGER_HALF),
        ]
        pts = np.vstack([c + signs * h for c, h in (boxes if fingers else boxes[:1])])
        return pts @ R.T + o

    def outcome(self) -> dict[str, Any]:
        """Truth: is blue on green and yellow on blue, upright; and what went wrong."""
        T = {b: self.block_pose(b) for b in BLOCKS}
        res: dict[str, Any] = {
            "events": list(self.log.events),
            "collisions": list(self.log.collisions),
            "max_penetration_mm": {b: v * 1e3 for b, v in self.log.max_penetration.items()},
            "min_gripper_z_mm": self.log.min_finger_table * 1e3,
        }
        problems = []
        for top, bottom in (("blue", "green"), ("yellow", "blue")):
            a, b = T[top], T[bottom]
            off = float(np.hypot(*(a[:2, 3] - b[:2, 3])))
            dz = float(a[2, 3] - b[2, 3] - BLOCK_HEIGHT)
            tilt = float(np.degrees(np.arccos(np.clip(a[2, 2], -1, 1))))
            res[f"{top}_on_{bottom}"] = {"offset_mm": off * 1e3, "gap_mm": dz * 1e3, "tilt_deg": tilt}
            if not (off < BLOCK_RADIUS * 0.8 and abs(dz) < 0.004 and tilt < 10):
                problems.append(
                    f"{top} not on {bottom} (offset {off * 1e3:.1f} mm, height "
                    f"{dz * 1e3:+.1f} mm, tilt {tilt:.0f} deg)"
                )
        pen = max(self.log.max_penetration.values())
        if pen > 0.003:
            problems.append(f"a held block was driven {pen * 1e3:.1f} mm into the table or another block")
        problems.extend(self.log.collisions)
        res["stacked"] = not problems
        res["problems"] = problems
        return res


# --- layouts and start postures ---------------------------------------------------------------
#: heights of the grasp centre (world z, m) the stacking needs above a block's place: grasp,
#: approach, lift, and carrying/placing onto one or two blocks
TASK_HEIGHTS = (0.026, 0.086, 0.146, 0.126, 0.166)
#: the least distance (rad) from every joint limit the nominal arm keeps at those poses
REACH_MARGIN = 0.35
#: the least elbow bend (rad) there: a true arm 5 % shorter, its base turned 5°, must still reach
ELBOW_BENT = 1.0


def reachable(world: SimWorld, x: float, y: float, margin: float = REACH_MARGIN) -> bool:
    """Can the nominal arm grasp from above at (x, y) at every task height, ``margin`` rad from
    all joint limits (the controller has no redundancy to steer around a limit) and with the
    elbow bent by ``ELBOW_BENT`` or more (a shorter true arm must still reach)?"""
    lo, hi = world.joint_range[:6, 0], world.joint_range[:6, 1]
    yaw = np.deg2rad(225.0)
    xg = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    R = np.column_stack([xg, np.cross(z, xg), z])
    q = np.zeros(LAYOUT.n)
    q[:6] = (0.95, -0.67, -1.42, 0.0, 0.82, 0.16)
    for h in TASK_HEIGHTS:
        try:
            q = solve_hand_ik(world, make_T(R, [x, y, h]), q, site="gripper", group="arm", iters=150)
        except ModelError:
            return False
        if min(float((q[:6] - lo).min()), float((hi - q[:6]).min())) < margin:
            return False
        if abs(float(q[2])) < ELBOW_BENT:  # near the stretched-arm singularity
            return False
    return True


def random_layout(
    rng: np.random.Generator, min_sep: float = 0.085, world: SimWorld | None = None
) -> dict[str, tuple[float, float]]:
    """Three block positions (world x, y) in the reachable region, ``min_sep`` apart; with
    ``world`` (the nominal model) each must pass :func:`reachable`."""
    for _ in range(1000):
        pts: list[tuple[float, float]] = []
        while len(pts) < 3:
            x, y = rng.uniform(*REGION_X), rng.uniform(*REGION_Y)
            r = float(np.hypot(x - BASE_XY[0], y - BASE_XY[1]))
            if not REACH[0] <= r <= REACH[1]:
                continue
            if not all(np.hypot(x - a, y - b) >= min_sep for a, b in pts):
                continue
            if world is not None and not reachable(world, float(x), float(y)):
                continue
            pts.append((float(x), float(y)))
        return dict(zip(BLOCKS, pts, strict=True))
    raise ConfigError("could not draw a block layout")  # pragma: no cover


def screw_start_pose() -> F64:
    """The screw's start (world): z_G along -x_B (+y world), x_G turned +70° from y_B towards
    z_B, so 7 s at 0.35 rad/s end at -70° (clear of the Euler singularity at ±90°); 315 mm of
    travel to the left stays inside the arm's reach and joint ranges."""
    g = np.deg2rad(70.0)
    z = np.array([0.0, 1.0, 0.0])
    x = np.array([np.sin(g), 0.0, -np.cos(g)])
    return make_T(np.column_stack([x, np.cross(z, x), z]), [0.44, -0.14, 0.24])


SCREW_GUESS = np.array([0.007, -0.808, -1.976, -4.706, 1.568, -3.961])
"""An IK solution of the screw's start that keeps 0.5 rad from every limit over the screw."""


#: stacking's start: the gripper raised level with the head above the table (0.5 m away, out
#: of the head's view of the table), pointing forward and turned about 70° from the grasp's
#: approach and 90° in yaw (the large initial pose error)
STACK_START = np.array([0.7, -0.9, -0.9, 0.0, 0.9, 1.5])


def start_q(world: SimWorld, task: str) -> F64:
    q = np.zeros(LAYOUT.n)
    q[LAYOUT.slice("head")] = HEAD_HOME
    if task != "screw":
        q[LAYOUT.slice("arm")] = STACK_START
        return q
    q[LAYOUT.slice("arm")] = SCREW_GUESS
    return solve_hand_ik(world, screw_start_pose(), q, site="gripper", group="arm", iters=400)


def build(cfg: RunConfig, tracker: PoseTracker | None = None) -> System:
    """The humanoid at its task's start posture, blocks laid out, the gripper tracker and the
    task controller (:mod:`vergence.tasks.humanoid`)."""
    from vergence.tasks.humanoid import ArmModel, HumanoidController

    hs = cfg.humanoid
    rng = np.random.default_rng(cfg.run.seed)
    mis = Miscalibration.draw(rng, hs) if hs.miscalibrated else Miscalibration()
    true_b = hs.baseline * mis.baseline_scale
    spec = SceneSpec(
        camera_half_baseline=true_b / 2,
        intrinsics=intrinsics(hs, mis.focal_scale),
        robot=replace(ROBOT, edit=_edit(mis, true_b)),
        target=_no_target,
    )
    world = SimWorld(spec)
    nominal = nominal_world(hs)
    limits = JointLimits.from_model(world.model, ROBOT)
    # braking zones: 0.05 rad on the revolute joints, 0.5 mm on the finger slide
    safety = SafetyLayer(
        limits, margin=np.where(np.arange(LAYOUT.n) == LAYOUT.slice("gripper").start, 0.0005, 0.05)
    )
    # blocks
    seed = cfg.run.seed if hs.layout_seed is None else hs.layout_seed
    layout = (
        DEFAULT_LAYOUT if seed == -1 else random_layout(np.random.default_rng(10_000 + seed), world=nominal)
    )
    scene = HumanoidScene(world)
    for b, (x, y) in layout.items():
        scene.set_block(b, make_T(np.eye(3), [x, y, BLOCK_HEIGHT / 2 + 1e-4]))
    # the start posture, solved on the model (the truth then stands a little elsewhere)
    q0 = start_q(nominal, hs.task)
    world.set_q(q0)
    world.forward()
    robot = SimRobot(world, ComputedTorqueServo(world.damping, world.dt), safety)
    grip = LAYOUT.slice("gripper").start
    leds = SimLeds(world)
    trk = (
        tracker
        if tracker is not None
        else GripperTracker(
            gripper_model(nominal),
            leds,
            grip=lambda: float(robot.state().q[grip]),
            camera_scale=hs.task == "stack" if hs.self_calibrate is None else hs.self_calibrate,
        )
    )
    T_WB = nominal.site_pose("head_base")
    source = HumanoidSource(world, hs, T_WB)
    controller = HumanoidController(LAYOUT, ArmModel(nominal), stereo_model(hs), hs, cfg.run.frame_rate)
    intr = intrinsics(hs, mis.focal_scale)
    system = System(
        name=NAME,
        robot=robot,
        source=source,
        scene=scene,
        tracker=trk,
        controller=controller,
        safety=safety,
        end_effector=ROBOT.end_effector,
        reference=ROBOT.reference,
        intrinsics=(intr, intr),
        target_points=gripper_model(nominal).points_open,
        world=world,
    )
    system.done = controller.done  # type: ignore[method-assign]
    system.outcome = lambda: {
        "task": hs.task,
        "loop": hs.loop,
        "layout": layout,  # type: ignore[method-assign]
        "miscalibration": mis.describe(),
        # what the EKF's stereo scales should find (measured over true, eq. 7-8 with the model)
        "stereo_scale_true": [1 / mis.baseline_scale, 1 / (mis.baseline_scale * mis.focal_scale)],
        **controller.outcome(),
        **(scene.outcome() if hs.task == "stack" else {}),
    }
    system.extra = {"scene": scene, "miscalibration": mis, "nominal": nominal, "layout": layout}
    return system


__all__ = ["ROBOT", "Miscalibration", "build", "quat_to_R"]
