"""The PA-10 7-DoF arm carrying the 3-DoF eye-vergence head (seeds 000-002).

* Robot: ``assets/pa10_head.xml`` (PA10-7C kinematics, masses, friction; its header cites
  the sources). Joint groups ``arm`` = q1..q7 and ``head`` = q8 (common tilt), q9 (right
  pan), q10 (left pan). End-effector and stereo reference: the ``hand`` site Σ_E, where the
  head is mounted (estimates are in the hand frame, as in the seeds).
* Limits: position and torque from the MJCF; speed limits the PA-10's published figures
  (about 1, 1, 2, 2, 2, 2π, 2π rad/s) and, for the head, an assumed 2π rad/s for the
  block-camera pan/tilt motors.
* Start posture: the seeds' hand pose ``W p_E0`` (seed 001 eq. 21, ``robot.initial_hand_pose``)
  solved by IK from an elbow-up guess, head at zero, at rest.
* Target: the 3-ball marker on ``target.*``'s trajectory.
* Control: hand PBVS (seed 000 eq. 3-5, seed 001 eq. 9-13) on the arm + eye-vergence (seed 001
  eq. 15-20) on the head (:class:`~vergence.control.hand_eye.HandEyeController`); joint servo
  ``robot.servo``: velocity PI (seed 000 eq. 6) or computed torque (seed 002 eq. 21-23).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.config import RunConfig
from vergence.control.controller import Controller
from vergence.control.eye import EyeGains, EyeVergence
from vergence.control.hand import HandGains, HandPBVS
from vergence.control.hand_eye import HandEyeController
from vergence.control.safety import SafetyLayer
from vergence.control.seed002 import AccelGains, Seed002HandEye
from vergence.control.servo import ComputedTorqueServo, JointServo, VelocityPIServo
from vergence.errors import ConfigError, ModelError
from vergence.marker import DEFAULT_MARKER
from vergence.robots.joints import JointGroup, JointLayout
from vergence.robots.limits import JointLimits
from vergence.robots.protocols import StereoSource
from vergence.robots.sim import SimRobot, SimScene
from vergence.sim.ik import solve_hand_ik
from vergence.sim.motion import R_SEED, pose_from_vector
from vergence.sim.render import RigOnlySource, StereoRenderer
from vergence.sim.scene import Distractor, RobotModel, SceneSpec
from vergence.sim.world import SimWorld
from vergence.spatial import make_T
from vergence.systems.base import System, configured_tracker, target_motion
from vergence.vision.camera import CameraIntrinsics
from vergence.vision.tracker import PoseTracker

if TYPE_CHECKING:
    from vergence.sim.open_loop_eyes import OpenLoopEyesController

F64 = NDArray[np.float64]

NAME = "pa10"
PA10_SPEED_LIMITS = (1.0, 1.0, 2.0, 2.0, 2.0, 2 * np.pi, 2 * np.pi)
HEAD_SPEED_LIMITS = (2 * np.pi, 2 * np.pi, 2 * np.pi)

LAYOUT = JointLayout((
    JointGroup("arm", ("q1", "q2", "q3", "q4", "q5", "q6", "q7")),
    JointGroup("head", ("q8", "q9", "q10"), ("tilt", "right pan", "left pan")),
))

#: A sensible start posture of the arm for the seeds' hand pose (elbow up, q1 = 0).
Q_START_GUESS = np.array([0.0, -0.25, 0.0, -2.0, 0.0, 0.7, np.pi / 2, 0.0, 0.0, 0.0])


def _edit_model(ms: mujoco.MjSpec, spec: SceneSpec) -> None:
    """Cameras ``camera_half_baseline`` either side of the head centre (l8L = l8R), and the
    tilt bar that carries them sized to match."""
    b = spec.camera_half_baseline
    ms.body("cam_right_body").pos = [b, 0.0, 0.0]
    ms.body("cam_left_body").pos = [-b, 0.0, 0.0]
    ms.geom("tilt_bar").size = [b + 0.04, 0.012, 0.012]


ROBOT = RobotModel(
    asset="pa10_head.xml",
    layout=LAYOUT,
    speed_limits=PA10_SPEED_LIMITS + HEAD_SPEED_LIMITS,
    end_effector="hand",
    end_effector_group="arm",
    reference="hand",
    cameras=("cam_left", "cam_right"),
    base_body="pa10_base",
    # The seeds' world frame Σ_W is not the arm's base (their hand and target poses, seed 001
    # eq. 21-22, would be out of reach from it); 250 mm along -x keeps every default
    # trajectory inside the workspace.
    base_pos=(-0.25, 0.0, 0.0),
    edit=_edit_model,
)


def scene_spec(cfg: RunConfig) -> SceneSpec:
    sc = cfg.scene
    return SceneSpec(
        camera_half_baseline=sc.camera_half_baseline,
        intrinsics=CameraIntrinsics.from_fov(sc.width, sc.height, sc.hfov_deg),
        floor=sc.floor,
        antialias_samples=sc.antialias_samples,
        distractors=tuple(Distractor(tuple(d[:3]), (0.04, 0.04, 0.04), tuple(d[3:]))  # type: ignore[arg-type]
                          for d in sc.distractors),
        robot=ROBOT,
        marker=DEFAULT_MARKER.scaled(sc.marker_scale) if sc.marker_scale != 1.0 else DEFAULT_MARKER,
    )


def build(cfg: RunConfig, tracker: PoseTracker | None = None) -> System:
    """The PA-10 + head at the seeds' start pose, the marker on its trajectory, the
    configured tracker and servo."""
    if cfg.scene.marker_scale != 1.0 and cfg.tracker.kind != "oracle" and tracker is None:
        raise ConfigError("scene.marker_scale other than 1 needs tracker.kind = 'oracle' (the "
                          "image trackers' models are the seeds' marker)")
    if cfg.control.law == "seed002" and cfg.robot.servo != "computed_torque":
        raise ConfigError("control.law = 'seed002' needs robot.servo = 'computed_torque' "
                          "(seed 002 eq. 21-23)")
    world = SimWorld(scene_spec(cfg))
    limits = JointLimits.from_model(world.model, ROBOT)
    safety = SafetyLayer(limits)
    motion = target_motion(cfg.target)
    # start posture: the seeds' hand pose, head at zero, at rest
    T_E0 = make_T(R_SEED, cfg.robot.initial_hand_pose)
    q0 = solve_hand_ik(world, T_E0, Q_START_GUESS, q_rest=Q_START_GUESS)
    world.set_q(q0)
    world.set_target(motion.pose(0.0))
    world.forward()
    arm = LAYOUT.slice("arm")

    def ik(T_W_Ed: F64, q: F64) -> F64 | None:
        """q_Ed = f⁻¹(W ψ_d) of seed 001 eq. 11, resolved near the current posture (seed 001
        holds q1 = 0 in its longitudinal runs; here q1 stays free so lateral targets work)."""
        try:
            return solve_hand_ik(world, T_W_Ed, q, q_rest=q, iters=60)[arm]
        except ModelError:
            return None

    c = cfg.control
    hand = HandPBVS(pose_from_vector(c.desired_relation),
                    HandGains(c.kp_pos, c.kv_pos, c.kp_ori, c.kv_ori, k_ik=c.k_ik), ik=ik)
    eye = EyeVergence(cfg.scene.camera_half_baseline, EyeGains(c.eye_kp, c.eye_kd, c.eye_qd_max),
                      fixed=cfg.robot.head == "fixed")
    servo: JointServo
    if cfg.robot.servo == "velocity_pi":
        servo = VelocityPIServo(np.diag(world.mass_matrix()), world.bias_forces(), world.dt,
                                tau_max=limits.tau_max)
    else:
        servo = ComputedTorqueServo(world.damping, world.dt)
    robot = SimRobot(world, servo, safety)
    points = world.spec.marker.centers()
    trk = tracker if tracker is not None else configured_tracker(cfg, motion.pose, points)
    source: StereoSource = (StereoRenderer(world) if (cfg.run.render or trk.name != "oracle")
                            else RigOnlySource(world))
    if cfg.camera.enabled and source.has_images:  # [camera]: a real camera's faults
        from vergence.sim.realistic_source import RealisticStereoSource

        source.close()
        source = RealisticStereoSource(world, cfg.camera, motion.pose, seed=cfg.run.seed)
    intr = world.spec.intrinsics
    controller: Controller = HandEyeController(robot, hand, eye, end_effector=ROBOT.end_effector)
    if c.law == "seed002":
        controller = Seed002HandEye(
            robot, pose_from_vector(c.desired_relation), cfg.scene.camera_half_baseline,
            AccelGains(c.accel_kp_pos, c.accel_kd_pos, c.accel_kp_pos, c.accel_kd_pos,
                       c.accel_eye_kp, c.accel_eye_kd),
            fixed=cfg.robot.head == "fixed", end_effector=ROBOT.end_effector)
    if cfg.camera.eye_open_loop:  # the eye motors' angles are not read back (seed 000 Sect. 3.2)
        if not isinstance(controller, HandEyeController):
            raise ConfigError("camera.eye_open_loop needs control.law = 'velocity' (the seed 002 "
                              "law commands the eyes by acceleration every tick)")
        open_loop, source = _open_loop_eyes(cfg, world, controller, source, q0)
        controller = open_loop
    sy = System(
        name=NAME, robot=robot, source=source, scene=SimScene(world, motion), tracker=trk,
        controller=controller,
        safety=safety, end_effector=ROBOT.end_effector, reference=ROBOT.reference,
        intrinsics=(intr, intr), target_points=points, world=world,
    )
    if cfg.camera.eye_open_loop:  # the open-loop head's angle error goes into the run file
        sy.outcome = lambda: {"eye_open_loop": open_loop.angle_error()}
    return sy


def _open_loop_eyes(cfg: RunConfig, world: SimWorld, controller: HandEyeController,
                    source: StereoSource, q0: F64) -> tuple[OpenLoopEyesController, StereoSource]:
    """The head run open loop: believed angles from the integrated increments (limited to
    ``camera.eye_step_limit_rad`` per frame), each motor's step-size error drawn once from
    ``camera.calibration_seed``, step noise seeded by ``run.seed``."""
    from vergence.sim.open_loop_eyes import open_loop_eyes
    from vergence.sim.optics import OpenLoopEyeAngles

    cam = cfg.camera
    head = LAYOUT.slice("head")
    rng = np.random.default_rng([cam.calibration_seed, 0xE7E])
    scale = rng.normal(0.0, cam.eye_scale_error_sigma, 3) if cam.eye_scale_error_sigma > 0 else 0.0
    angles = OpenLoopEyeAngles(q0[head], 1.0 / cfg.run.frame_rate, cam.eye_step_limit_rad,
                               scale, cam.eye_step_noise_rad, seed=cfg.run.seed)
    return open_loop_eyes(controller, source, world, angles, head)
