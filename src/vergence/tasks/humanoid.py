"""The humanoid's tasks (seed 004 Sect. 4) and the controller that runs them in the loop.

:class:`HumanoidController` implements :class:`~vergence.control.controller.Controller`. Once
per vision frame it takes the tracker's :class:`~vergence.vision.gripper_tracker.GripperEstimate`
(the gripper pose ``H_G^B`` and the block spots in the head base frame B), lets the task decide
what the gripper should do, and computes

* the arm's joint rates by eq. 15-19 and eq. 3 (:mod:`vergence.control.gripper_pbvs`) with the
  arm's *model* kinematics (:class:`ArmModel`),
* the head's pan/tilt rates by eq. 4 (:mod:`vergence.control.active_vision`), looking at the
  gripper, at the target, or between them,
* the gripper's finger rate towards an opening.

The rates are held until the next frame (the seed's controller runs at frame rate).

Look-then-move (Sect. 2.1): a target is measured when seen and kept in B; while it is out of
view the stored position drives the errors and only the gripper is tracked; every later
sighting replaces it (a spot partly hidden, its blob under 75 % of a whole disc at that
depth and viewing angle, is not used: its centroid, and so its disparity, is biased).

Two loops (``humanoid.loop``):

* ``ekf``: the gripper pose comes from the EKF every frame; targets are re-measured whenever
  seen (the seed's system).
* ``open_loop``: "look once, then move": the blocks are measured once at the start; the gripper
  pose is the arm's *model* forward kinematics placed in B by the *model* hand-eye transform;
  no visual feedback afterwards (the baseline that mis-calibration defeats).

Tasks (``humanoid.task``):

* ``stack``: for (blue → green) then (yellow → blue): reach above the block's top spot, descend,
  grasp (the top spot at ``r^G`` = 14 mm behind the grasp centre), lift, turn the block so its
  bottom spot faces the cameras and measure that spot in G, turn it back, carry it above the destination's
  top spot, lower until the bottom spot is 5 mm above it, release, retreat.
* ``screw``: ρ̇^G = (0, 0, 45 mm/s, 0, 0, 0.35 rad/s) for 7 s (Fig. 5), head tracking the gripper.
* ``hold``: keep the arm still and look at the gripper (tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vergence.config import HumanoidSection
from vergence.control.active_vision import GazeGains, gaze_at
from vergence.control.controller import Observation
from vergence.control.gripper_pbvs import (
    PBVSGains,
    gripper_twist,
    limit_aware_rates,
    orientation_error,
    position_error,
)
from vergence.robots.joints import JointLayout
from vergence.robots.kinematic import KinematicModel
from vergence.robots.protocols import JointCommand, JointState
from vergence.sim.world import SimWorld
from vergence.spatial import inv_T
from vergence.vision.ekf import unsquash
from vergence.vision.gripper_tracker import GripperEstimate
from vergence.vision.points import H_CB, StereoModel

F64 = NDArray[np.float64]

OPEN_GAP = 0.070
BLOCK_DIAMETER = 0.044
BLOCK_HEIGHT = 0.040
S_OPEN = 0.001
S_GRASP = (OPEN_GAP - BLOCK_DIAMETER) / 2
"""Finger travel that closes the fingers on the block's sides."""
R_GRASP = np.array([0.0, 0.0, -0.014])
"""Where the top spot sits in G when grasped (14 mm behind the grasp centre)."""
BOTTOM_NOMINAL = np.array([0.0, 0.0, -0.014 + BLOCK_HEIGHT])
"""Where the bottom spot would be in G for a block grasped as planned (open loop uses it)."""
PRE = 0.06
"""Approach height above a grasp or a placement (m)."""
LIFT = 0.12
"""Lift after a grasp, before the block is turned (m)."""
EXAMINE_IN = 0.08
"""How much nearer the head (horizontally) the block is turned and examined (m)."""
CLEARANCE = 0.005
"""Height of the bottom spot above the destination spot at release (m)."""
SCREW_V = 0.045
SCREW_W = 0.35


def top_down_B(yaw_deg: float = 45.0) -> F64:
    """Gripper orientation in B for a grasp from above: z_G along y_B (down), x_G horizontal at
    ``yaw`` (45°: the two LED faces towards the head are both seen)."""
    a = np.deg2rad(yaw_deg)
    x = np.array([np.cos(a), 0.0, -np.sin(a)])
    z = np.array([0.0, 1.0, 0.0])
    return np.column_stack([x, np.cross(z, x), z])


R_TOP_DOWN = top_down_B()
EXAMINE_VIEW_DEG = 35.0
"""Angle between the turned block's bottom normal and the line of sight to the head."""


def examine_orientation(p_B: F64, R: F64 = R_TOP_DOWN, view_deg: float = EXAMINE_VIEW_DEG) -> F64:
    """The seed's step 2: the gripper at ``p_B`` turned about its x axis so the held block's
    bottom face (normal z_G) looks at the head, ``view_deg`` short of straight on (so the LEDs
    on the gripper's sides stay in view)."""
    x, z0 = R[:, 0], R[:, 2]
    h = -np.asarray(p_B, dtype=np.float64)
    h = h - (h @ x) * x
    h /= np.linalg.norm(h)
    w = z0 - (z0 @ h) * h
    w /= np.linalg.norm(w)
    a = np.deg2rad(view_deg)
    z = np.cos(a) * h + np.sin(a) * w
    return np.column_stack([x, np.cross(z, x), z])


UP_B = np.array([0.0, -1.0, 0.0])
SPOT_RADIUS = 0.008
"""The blocks' spots (m): part of the object model the controller knows."""
SPOT_FILL = 0.75
"""A spot sighting counts if its blob is at least this share of a whole disc."""
SIGHT_WINDOW = 0.5
"""The store averages a block's sightings of the last this many seconds (EKF loop)."""


class ArmModel:
    """The controller's kinematic model of the arm and the hand-eye transform (a nominal
    :class:`SimWorld`, evaluated at the measured joints)."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        self.km = KinematicModel(world)
        self.T_BW = inv_T(world.site_pose("head_base"))
        self.cols = world.dadr[world.layout.slice("arm")]
        self.limits = world.joint_range[world.layout.slice("arm")]
        """(6, 2) joint ranges of the model's arm."""
        self.site = world.model.site("gripper").id

    def set(self, state: JointState) -> None:
        self.km.set_state(state)

    def T_WG(self) -> F64:
        return self.world.site_pose(self.site)

    def T_BG(self) -> F64:
        """The gripper in B by forward kinematics and the hand-eye model (open loop)."""
        return self.T_BW @ self.T_WG()

    def J_W(self) -> F64:
        return self.world.site_jacobian(self.site, self.cols)


@dataclass
class Goal:
    """This frame's servo goal: bring the point ``p_B`` to ``r_G`` in the gripper frame and the
    gripper to orientation ``R_B`` (both in B)."""

    p_B: F64  # noqa: N815 (the seed's frame superscript)
    r_G: F64  # noqa: N815 (the seed's frame superscript)
    R_B: F64


@dataclass
class Spot:
    p_B: F64  # noqa: N815 (the seed's frame superscript)
    area: float
    t: float


@dataclass(frozen=True)
class Sighting:
    """One whole-spot sighting of a block: metric ``p_B`` (this frame's stereo scales), and the
    point as measured with the head's ``R_BC``, to be corrected by later scales."""

    t: float
    p_B: F64  # noqa: N815 (the seed's frame superscript)
    raw_B: F64 | None  # noqa: N815
    R_BC: F64 | None


@dataclass
class TaskState:
    phase: str = "look"
    t_phase: float = 0.0
    pair: int = 0
    settle: int = 0
    samples: list[F64] = field(default_factory=list)
    hold_B: F64 | None = None  # noqa: N815 (the seed's frame superscript)
    bottom_G: F64 | None = None  # noqa: N815 (the seed's frame superscript)
    log: list[str] = field(default_factory=list)


PAIRS = (("blue", "green"), ("yellow", "blue"))
YAW_LAST = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.05])
"""Row weights of the gripper twist (v, ω in G): the yaw about z_G goes first."""
PHASE_TIMEOUT = 15.0


class HumanoidController:
    """Task, gripper PBVS and active vision of the humanoid (see the module docstring)."""

    def __init__(
        self, layout: JointLayout, arm: ArmModel, stereo: StereoModel, hs: HumanoidSection, frame_rate: float
    ) -> None:
        self.layout = layout
        self.arm = arm
        self.stereo = stereo
        self.hs = hs
        self.task = hs.task
        self.loop = hs.loop
        self.gains = PBVSGains(hs.c1, hs.c2, hs.max_speed, hs.max_rate)
        self.gaze = GazeGains(hs.gaze_gain)
        self.sl_arm = layout.slice("arm")
        self.i_grip = layout.slice("gripper").start
        self.sl_head = layout.slice("head")
        self.qd = np.zeros(layout.n)
        self.s_target = S_OPEN
        self.store: dict[str, Spot] = {}
        self.sightings: dict[str, list[Sighting]] = {}
        """Each block's recent whole-spot sightings (t, p_B), averaged into the store."""
        self.held: str | None = None
        self.st = TaskState(phase="look" if hs.task == "stack" else "find")
        self.goal: Goal | None = None
        self.twist: F64 | None = None
        self.gaze_B: F64 | None = None
        self.T_BG: F64 | None = None
        self.err = np.full(2, np.nan)
        self.finished = False
        self.failure: str | None = None
        self.screw_window: tuple[float, float] | None = None
        self.dt_frame = 1.0 / frame_rate
        self.t = 0.0
        self.t_valid = 0.0
        """Last time the gripper estimate was usable."""
        self.stereo_scale = np.ones(2)
        """The tracker's latest stereo scales (measured over true: across, in depth)."""

    # --- Controller protocol ---------------------------------------------------------------
    def observe(self, obs: Observation | None, state: JointState) -> None:
        self.t = state.t
        self.arm.set(state)
        est = obs.estimate if obs is not None else None
        if isinstance(est, GripperEstimate):
            self._spots(est, state)
            self.stereo_scale = est.stereo_scale
        if self.loop == "open_loop":
            self.T_BG = self.arm.T_BG()
        else:
            self.T_BG = est.T_ref_target if (est is not None and obs is not None and obs.usable) else None
        self.goal, self.twist = None, None
        if not self.finished:
            getattr(self, f"_{self.task}")(est, state)
        self._arm_rates(state)
        self._head_rates(state)
        s = float(state.q[self.i_grip])
        self.qd[self.i_grip] = float(np.clip(10.0 * (self.s_target - s), -0.04, 0.04))

    def command(self, state: JointState) -> JointCommand:
        return JointCommand(self.qd.copy())

    def desired_pose(self) -> F64 | None:
        """The gripper pose the goal asks for, in the model's world (recorded as hand_desired)."""
        g, T = self.goal, self.T_BG
        if g is None or T is None:
            return None
        # the gripper origin where p_B sits at r_G with orientation R_B
        T_Bd = np.eye(4)
        T_Bd[:3, :3] = g.R_B
        T_Bd[:3, 3] = g.p_B - g.R_B @ g.r_G
        return inv_T(self.arm.T_BW) @ T_Bd

    def task_error(self) -> F64:
        return self.err.copy()

    # --- hooks for the system ----------------------------------------------------------------
    def done(self) -> bool:
        return self.finished

    def outcome(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "controller_done": self.finished and self.failure is None,
            "failure": self.failure,
            "phase": self.st.phase,
            "log": list(self.st.log),
            "stereo_scale": [float(v) for v in self.stereo_scale],
        }
        if self.screw_window is not None:
            out["screw_window"] = list(self.screw_window)
        return out

    # --- pieces ------------------------------------------------------------------------------
    def _spots(self, est: GripperEstimate, state: JointState) -> None:
        if self.loop == "open_loop" and self.st.phase != "look":
            return  # look once
        a, b = (float(v) for v in state.q[self.sl_head])
        R_BC = H_CB(a, b)
        frozen = self._frozen()
        for name, sp in est.spots.items():
            if name == self.held or name == frozen:
                continue
            # a spot partly hidden (by the gripper) has a biased centroid, and a pixel of
            # disparity is ~1 cm of depth: use only sightings of (nearly) the whole disc
            if sp.area < SPOT_FILL * self._spot_area(sp.p_B, R_BC):
                continue
            # the blocks stand still: the stored position is the mean of the sightings of the
            # last SIGHT_WINDOW s (the stereo scales make them metric, whatever the head pose)
            seen = [s for s in self.sightings.get(name, []) if self.t - s.t <= SIGHT_WINDOW]
            seen.append(Sighting(self.t, sp.p_B.copy(), sp.raw_B, sp.R_BC))
            self.sightings[name] = seen
            p = self._mean(seen, est.stereo_scale) if self.loop == "ekf" else sp.p_B.copy()
            self.store[name] = Spot(p, float(sp.area), self.t)
        if self.loop == "ekf":
            # stored sightings, the frozen target's too, corrected by the latest stereo scales
            for name, seen in self.sightings.items():
                if seen and name in self.store and self.store[name].t == seen[-1].t:
                    self.store[name].p_B = self._mean(seen, est.stereo_scale)

    @staticmethod
    def _mean(seen: list[Sighting], c: F64) -> F64:
        """Mean of sightings, each made metric by the stereo scales ``c`` (those the tracker
        gave it with: the scales of its own frame, where the tracker kept no raw point)."""
        pts = [s.p_B if s.raw_B is None or s.R_BC is None else unsquash(s.raw_B, s.R_BC, c) for s in seen]
        return np.asarray(np.mean(pts, axis=0), dtype=np.float64)

    def _frozen(self) -> str | None:
        """The target of the final approach (the block being grasped in ``descend``, the one
        placed on in ``place``/``release``): measured while the gripper hovered above it; its
        sightings from here on are not used, the hand or the held block hides part of its spot
        (a partly hidden spot passing the fill test was seen to move the store by 5-9 mm)."""
        block, dest = PAIRS[self.st.pair]
        if self.st.phase == "descend":
            return block
        if self.st.phase in ("place", "release"):
            return dest
        return None

    def _spot_area(self, p_B: F64, R_BC: F64) -> float:
        """Pixels of a whole top spot (a disc facing up) seen at ``p_B``: π (f r / z)² cos."""
        z = float((R_BC.T @ p_B)[2])
        cos = abs(float(UP_B @ (-p_B))) / float(np.linalg.norm(p_B))
        r = self.stereo.f * SPOT_RADIUS / max(z, 1e-3)
        return float(np.pi * r * r * cos)

    def _arm_rates(self, state: JointState) -> None:
        qd = np.zeros(self.sl_arm.stop - self.sl_arm.start)
        T = self.T_BG
        if T is not None and (self.goal is not None or self.twist is not None):
            if self.twist is not None:
                tw = self.twist
            else:
                g = self.goal
                assert g is not None
                dd = position_error(T, g.p_B, g.r_G)
                ds = orientation_error(T[:3, :3], g.R_B)
                self.err = np.array([np.linalg.norm(dd), np.linalg.norm(ds)])
                tw = gripper_twist(self.gains, dd, ds)
            R_WG = self.arm.T_WG()[:3, :3]
            lim = self.arm.limits
            qd = limit_aware_rates(
                tw,
                R_WG,
                self.arm.J_W(),
                state.q[self.sl_arm],
                lim[:, 0],
                lim[:, 1],
                damping=self.gains.damping,
                # the blocks are cylinders: the turn about the approach axis z_G matters least,
                # so it is given up first when a joint at its limit leaves the arm 5 DoF
                weights=None if self.twist is not None else YAW_LAST,
            )
            # keep the commanded joint speeds in proportion inside 80 % of the limits
            lim = 0.8 * np.array([1.5, 1.5, 1.5, 3.0, 3.0, 3.0])
            scale = float(np.max(np.abs(qd) / lim))
            if scale > 1.0:
                qd = qd / scale
        self.qd[self.sl_arm] = qd

    def _head_rates(self, state: JointState) -> None:
        a, b = (float(v) for v in state.q[self.sl_head])
        p = self.gaze_B
        if p is None:
            self.qd[self.sl_head] = 0.0
            return
        self.qd[self.sl_head] = gaze_at(self.stereo, self.gaze, a, b, p)

    def _phase(self, name: str) -> None:
        self.st.log.append(f"t={self.t:.2f} s: {self.st.phase} -> {name}")
        self.st.phase = name
        self.st.t_phase = self.t
        self.st.settle = 0
        self.st.samples = []

    def _fail(self, why: str) -> None:
        self.failure = why
        self.st.log.append(f"t={self.t:.2f} s: FAILED: {why}")
        self.finished = True
        self.goal = None
        self.twist = None

    def _elapsed(self) -> float:
        return self.t - self.st.t_phase

    def _gripper_B(self) -> F64 | None:
        return None if self.T_BG is None else self.T_BG[:3, 3].copy()

    def _look_at_gripper(self) -> None:
        p = self._gripper_B()
        self.gaze_B = p if p is not None else self.arm.T_BG()[:3, 3]

    def _converged(self, pos: float, ang: float, frames: int = 3) -> bool:
        if self.goal is None or self.T_BG is None:
            self.st.settle = 0
            return False
        g = self.goal
        dd = float(np.linalg.norm(position_error(self.T_BG, g.p_B, g.r_G)))
        ds = float(np.linalg.norm(orientation_error(self.T_BG[:3, :3], g.R_B)[:2]))  # yaw: free
        self.st.settle = self.st.settle + 1 if (dd < pos and ds < ang) else 0
        return self.st.settle >= frames

    # --- tasks -------------------------------------------------------------------------------
    def _hold(self, est: GripperEstimate | PoseEstimateLike | None, state: JointState) -> None:
        self._look_at_gripper()

    def _screw(self, est: GripperEstimate | PoseEstimateLike | None, state: JointState) -> None:
        st = self.st
        self._look_at_gripper()
        if st.phase == "find":
            if self.T_BG is not None:
                self._phase("settle")
        elif st.phase == "settle":
            if self._elapsed() >= 0.5:
                self._phase("screw")
                self.screw_window = (self.t, self.t + self.hs.screw_seconds)
        elif st.phase == "screw":
            if self._elapsed() >= self.hs.screw_seconds:
                self._phase("done")
                self.finished = True
                return
            self.twist = np.array([0.0, 0.0, SCREW_V, 0.0, 0.0, SCREW_W])
            if self.T_BG is None and self.loop == "ekf":
                # the estimate dropped out: keep the arm moving on the model (the seed's robot
                # controller drives the screw; vision only observes it)
                self.T_BG = self.arm.T_BG()

    def _stack(self, est: GripperEstimate | PoseEstimateLike | None, state: JointState) -> None:
        st = self.st
        if st.phase not in ("look", "find", "done") and self._elapsed() > PHASE_TIMEOUT:
            self._fail(f"timeout in phase {st.phase} ({PHASE_TIMEOUT:.0f} s)")
            return
        if st.phase == "look":
            # look at the table until every block's top spot has been measured
            self.gaze_B = self.arm.T_BW @ np.array([0.40, -0.04, 0.02, 1.0])
            self.gaze_B = self.gaze_B[:3]
            if all(b in self.store for b in ("blue", "green", "yellow")) and self._elapsed() > 0.3:
                self._phase("find")
            elif self._elapsed() > 4.0:
                missing = [b for b in ("blue", "green", "yellow") if b not in self.store]
                self._fail(f"blocks not found: {', '.join(missing)}")
            return
        if st.phase == "find":
            # turn to where the arm's model says the gripper is, until the EKF has started
            self.gaze_B = self.arm.T_BG()[:3, 3]
            if self.T_BG is not None:
                self._phase("reach")
            elif self._elapsed() > 6.0:
                self._fail("the gripper's LEDs were not found (EKF start-up)")
            return
        if self.T_BG is None:
            self._recover()
            return
        self.t_valid = self.t
        block, dest = PAIRS[st.pair]
        g_pos = self.T_BG[:3, 3]
        if st.phase in ("reach", "descend"):
            spot = self.store[block].p_B
            r = R_GRASP + (np.array([0.0, 0.0, PRE]) if st.phase == "reach" else 0.0)  # +z_G: ahead
            self.goal = Goal(spot, r, R_TOP_DOWN)
            self._gaze_pair(g_pos, spot)
            if st.phase == "reach" and self._converged(0.004, 0.04):
                self._phase("descend")
            elif st.phase == "descend" and self._converged(0.0015, 0.02, 4):
                self._phase("close")
        elif st.phase == "close":
            self.s_target = S_GRASP
            self._look_at_gripper()
            if abs(float(state.q[self.i_grip]) - S_GRASP) < 5e-4:
                self.held = block
                st.hold_B = g_pos + LIFT * UP_B
                self._phase("lift")
        elif st.phase == "lift":
            assert st.hold_B is not None
            self.goal = Goal(st.hold_B, np.zeros(3), R_TOP_DOWN)
            self._look_at_gripper()
            # the lift only has to clear the other blocks: after 3 s the last millimetres may
            # be held back by a joint at its limit (the true arm is not the model's)
            if self._converged(0.005 if self._elapsed() < 3.0 else 0.025, 0.05):
                self._phase("examine" if self.loop == "ekf" else "carry")
                # turning the block towards the head swings the wrist away from it: examine
                # the block EXAMINE_IN nearer the head so the arm stays inside its reach
                toward = -np.array([g_pos[0], 0.0, g_pos[2]])
                st.hold_B = st.hold_B + EXAMINE_IN * toward / np.linalg.norm(toward)
                if self.loop != "ekf":
                    st.bottom_G = BOTTOM_NOMINAL.copy()
        elif st.phase == "examine":
            assert st.hold_B is not None
            self.goal = Goal(st.hold_B, np.zeros(3), examine_orientation(st.hold_B))
            self._look_at_gripper()
            if self._converged(0.006 if self._elapsed() < 3.0 else 0.025, 0.05, 2) and isinstance(
                est, GripperEstimate
            ):
                sp = est.spots.get(block)
                if sp is not None:
                    st.samples.append(inv_T(self.T_BG)[:3, :3] @ (sp.p_B - g_pos))
                if len(st.samples) >= 5:
                    b = np.mean(st.samples, axis=0)
                    if np.linalg.norm(b - BOTTOM_NOMINAL) > 0.02:
                        self._fail(
                            f"{block}'s bottom spot is {np.linalg.norm(b - BOTTOM_NOMINAL) * 1e3:.0f} mm "
                            "from where a grasped block's would be: grasp failed"
                        )
                        return
                    st.bottom_G = b
                    st.log.append(
                        f"t={self.t:.2f} s: {block} bottom spot in G {np.round(b * 1e3, 1).tolist()} mm"
                    )
                    self._phase("unturn")
            elif self._elapsed() > 6.0:
                self._fail(f"{block}'s bottom spot not seen in the gripper (block not grasped?)")
        elif st.phase == "unturn":
            # turn the block back upright where it was examined, before carrying it (turning
            # while moving sweeps the hanging block through whatever is near)
            assert st.hold_B is not None
            self.goal = Goal(st.hold_B, np.zeros(3), R_TOP_DOWN)
            self._look_at_gripper()
            # the turn matters here, not the last millimetres of the place (a joint limit near
            # the head may hold them back; the carry moves away from it)
            if self._converged(0.008 if self._elapsed() < 3.0 else 0.025, 0.06, 2):
                self._phase("carry")
        elif st.phase in ("carry", "place"):
            assert st.bottom_G is not None
            if dest not in self.store:
                self._fail(f"destination {dest} unknown")
                return
            spot = self.store[dest].p_B
            r = st.bottom_G + np.array([0.0, 0.0, PRE if st.phase == "carry" else CLEARANCE])
            self.goal = Goal(spot, r, R_TOP_DOWN)
            self._gaze_pair(g_pos, spot)
            if st.phase == "carry" and self._converged(0.004, 0.04):
                self._phase("place")
            elif st.phase == "place" and self._converged(0.0015, 0.02, 4):
                self._phase("release")
        elif st.phase == "release":
            self.s_target = S_OPEN
            self._look_at_gripper()
            if float(state.q[self.i_grip]) < S_OPEN + 1e-3:
                # the placed block's top spot: where it should now be, until seen again
                assert st.bottom_G is not None
                dest_p = self.store[dest].p_B
                self.store[block] = Spot(dest_p + BLOCK_HEIGHT * UP_B, 0.0, self.t)
                self.sightings[block] = []
                self.held = None
                st.hold_B = g_pos + 0.07 * UP_B
                self._phase("retreat")
        elif st.phase == "retreat":
            assert st.hold_B is not None
            self.goal = Goal(st.hold_B, np.zeros(3), R_TOP_DOWN)
            self._look_at_gripper()
            # the hand is open and rising: clear of the block once it is well up, even if the
            # last millimetres of the retreat are out of the arm's reach
            if self._converged(0.006, 0.06) or (self._elapsed() > 4.0 and self.err[0] < 0.03):
                if st.pair + 1 < len(PAIRS):
                    st.pair += 1
                    self._phase("reach")
                else:
                    self._phase("done")
                    self.finished = True

    def _recover(self) -> None:
        """The EKF lost the gripper (its LEDs turned away, or the pose ran ahead of the
        filter): hold still for a second while the tracker flashes the LEDs again; if that
        does not bring it back, turn the gripper on the arm's model (no vision) in place
        towards the grasping orientation, whose LED faces look at the head, then hold still
        again so a flashing round sees a still gripper."""
        T = self.arm.T_BG()
        self.gaze_B = T[:3, 3]
        lost_for = self.t - self.t_valid
        if lost_for > 1.0 and (lost_for % 3.0) < 1.5:
            self.T_BG = T
            self.goal = Goal(T[:3, 3], np.zeros(3), R_TOP_DOWN)
            if self.st.log and not self.st.log[-1].endswith("recovering"):
                self.st.log.append(f"t={self.t:.2f} s: gripper lost, turning it on the model: recovering")

    def _gaze_pair(self, g_pos: F64, target: F64) -> None:
        """The gripper alone while far from the target, their midpoint when near (both in view)."""
        self.gaze_B = g_pos if np.linalg.norm(g_pos - target) > 0.15 else 0.5 * (g_pos + target)


PoseEstimateLike = Any
