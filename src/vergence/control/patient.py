"""The patient robot's controllers (seed 003 Sect. 5): head-gaze PBVS on the 4-DoF body,
open-loop rate-limited eye vergence on the 3-DoF head, and the position-PD joint servo.

Body (eq. 6-13). Seed 003 writes the 6-D hand PBVS of seeds 000-001; a 4-DoF body cannot
reach an arbitrary 6-D head pose, so here the desired head pose ``Σ_Hd`` is *defined* by
what the body can and should do: look at the face, upright. From the estimate ``H p_M̂``
(in the head frame at the frame's exposure, carried to the world with that frame's head
pose) the desired head orientation is

    z_Hd = (W p_M̂ − W p_H) / ‖·‖            (the gaze line through the face centre)
    x_Hd = z_Hd × z_W / ‖·‖                  (horizontal: the head stays upright)
    W R_Hd = [x_Hd, z_Hd × x_Hd, z_Hd]

and ``W p_Hd = W p_H`` (the position error is zero: the body does not servo the head's
position, which the 4 DoF could only partly reach and the trainee's distance does not call
for). The servoed task components are therefore the head's three orientation components:
the gaze direction (2) and the roll about it (1). Eq. 11 gives the angular velocity

    W ω_d = K_Po · W R_H · H Δε + K_Vo · (W ω_Hd − W ω_H)

(``H Δε``: quaternion error of ``W R_Hd`` against ``W R_H``; ``W ω_Hd``: the desired
orientation's rate, finite difference between frames, low-pass filtered), eq. 13 the joint
velocities through the damped pseudo-inverse of the (3, 4) angular Jacobian, with the
redundant direction (the two lean joints q2, q3) pulled back to the start posture in the
Jacobian's null space::

    q̇_d = J_ω⁺ W ω_d + (I − J_ω⁺ J_ω) k_N (q_0 − q)

and eq. 12 (``q_d = f⁻¹(ψ_d)``) by integrating q̇_d (no closed-form inverse kinematics of
the simplified model is needed; Sect. 4 built the simplified model because it was hard to
solve). q̇_d is limited to the joint speed limits before it is integrated, and q_d stays
inside the position limits, so the safety layer finds nothing to clamp in normal runs.

Eyes (eq. 15-17, Sect. 5.2.2). From the estimated face position in the head frame
``H p_M̂`` (carried from the exposure to the head frame *now*, since the body has turned
meanwhile) the desired angles are ``q5d = atan2(y, z)``, ``q6d = atan2(x − d_CR, z')``,
``q7d = atan2(x + d_CL, z')`` (``z' = sqrt(y² + z²)``, the depth in the tilted frame, equal
to eq. 15-17's z for a level face and exact for this head). The camera motors are open
loop: every 33 ms the new set-point is "input" and "limited to a certain value" — here the
commanded angle moves towards it by at most ``eye_step`` rad per frame, as a ramp at
``eye_step / frame period`` rad/s (what a rate-limited motor does). The controller never
reads the measured head angles; the joint servo drives them to the commanded ones.

Servo (eq. 14): ``τ = K_SP (q_d − q) + K_SD (q̇_d − q̇) + g(q)``, per joint, gains
``K_SP = ω² M_ii``, ``K_SD = 2 ζ ω M_ii`` from the inertia at the start posture. The
gravity term is our addition (seed 003 writes the PD alone; its hardware servo is a
position servo whose integral action the paper does not describe).

With an unusable estimate (invalid, or fitness below the cut) the visual feedback is cut:
the body holds its desired angles (q̇_d = 0), the eyes hold their commanded angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vergence.control.controller import Observation
from vergence.control.eye import desired_head_angles
from vergence.control.hand import damped_pinv, damping_for
from vergence.robots.protocols import JointCommand, JointState, Robot
from vergence.spatial import inv_T, quat_error

F64 = NDArray[np.float64]
Z_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class GazeGains:
    """Gains of the body's gaze PBVS (eq. 11, 13) and the eyes' rate limit (Sect. 5.2.2)."""

    kp_ori: float = 3.0
    kv_ori: float = 0.3
    k_null: float = 1.0
    """Null-space pull of the redundant lean back to the start posture (1/s)."""
    sigma_min: float = 0.05
    lambda_max: float = 0.08
    velocity_filter_tau: float = 0.1
    eye_step: float = 0.06
    """Largest change of a camera's commanded angle per 33 ms frame (rad)."""


def look_at(p_from: F64, p_to: F64, up: F64 = Z_UP) -> F64:
    """``W R_Hd``: z along the line from ``p_from`` to ``p_to``, x horizontal (z × up), y
    down in the image — the head frame's convention (x to the right camera, y down)."""
    z = np.asarray(p_to, dtype=np.float64) - np.asarray(p_from, dtype=np.float64)
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    n = float(np.linalg.norm(x))
    # looking straight up or down: any horizontal x
    x = np.array([0.0, -1.0, 0.0]) if n < 1e-6 else x / n
    return np.column_stack([x, np.cross(z, x), z])


class PatientController:
    """:class:`~vergence.control.controller.Controller` of the patient robot (see the module
    docstring): ``body`` group by gaze PBVS, ``head`` group by open-loop eye vergence; the
    command gives both ``q`` (desired angles, for the position servo) and ``qd``."""

    def __init__(
        self,
        robot: Robot,
        *,
        head_frame: str,
        half_baseline: float,
        frame_period: float,
        gains: GazeGains | None = None,
        body: str = "body",
        head: str = "head",
    ) -> None:
        self.robot = robot
        self.head_frame = head_frame
        self.d = half_baseline
        self.period = frame_period
        self.g = gains or GazeGains()
        self.body_group = body
        self.body = robot.layout.slice(body)
        self.head = robot.layout.slice(head)
        self.n = robot.layout.n
        lim = robot.limits
        self.qd_max = lim.qd_max
        self.q_lo, self.q_hi = lim.q_min + 0.06, lim.q_max - 0.06
        st = robot.state()
        self.q0 = st.q.copy()
        self.q_d = st.q.copy()
        """Desired angles of every joint (body: integrated q̇_d; head: commanded angles)."""
        self.eye_target = st.q[self.head].copy()
        self.R_d: F64 | None = None
        self.w_d = np.zeros(3)
        self._last_t: float | None = None
        self.usable = False
        self._lam2 = 0.0
        self._ticks = 0
        self._qd = np.zeros(self.n)

    # --- per frame ---------------------------------------------------------------------
    def observe(self, obs: Observation | None, state: JointState) -> None:
        if obs is None or not obs.usable:
            self.usable = False
            self._last_t = None
            self.w_d[:] = 0.0
            return
        est = obs.estimate
        p_w = obs.T_world_ref[:3, :3] @ est.position + obs.T_world_ref[:3, 3]
        T_WH = self.robot.pose(self.head_frame)
        R_new = look_at(T_WH[:3, 3], p_w)
        if self.R_d is not None and self._last_t is not None and est.t > self._last_t:
            dt = est.t - self._last_t
            w = 2.0 * self.R_d @ quat_error(self.R_d, R_new) / dt
            a = dt / (self.g.velocity_filter_tau + dt)
            self.w_d = (1 - a) * self.w_d + a * w
        self.R_d = R_new
        self._last_t = est.t
        self.usable = True
        # eyes: eq. 15-17 on the face in the head frame now
        p_h = (inv_T(T_WH) @ np.append(p_w, 1.0))[:3]
        self.eye_target = np.clip(
            desired_head_angles(p_h, self.d), self.q_lo[self.head], self.q_hi[self.head]
        )

    # --- per tick ----------------------------------------------------------------------
    def _body_rates(self, state: JointState) -> F64:
        g = self.g
        qb, qdb = state.q[self.body], state.qd[self.body]
        if not self.usable or self.R_d is None:
            return np.zeros(len(qb))
        R_H = self.robot.pose(self.head_frame)[:3, :3]
        J = self.robot.jacobian(self.head_frame, self.body_group)[3:]
        e_o = R_H @ quat_error(R_H, self.R_d)
        w_d = g.kp_ori * e_o + g.kv_ori * (self.w_d - J @ qdb)
        if self._ticks % 10 == 0:
            self._lam2 = damping_for(J, g.sigma_min, g.lambda_max)
        self._ticks += 1
        Jp = damped_pinv(J, g.sigma_min, g.lambda_max, self._lam2)
        null = np.eye(len(qb)) - Jp @ J
        out: F64 = Jp @ w_d + null @ (g.k_null * (self.q0[self.body] - qb))
        return out

    def command(self, state: JointState) -> JointCommand:
        dt = self.robot.dt
        qd = self._qd
        qd[:] = 0.0
        qd[self.body] = self._body_rates(state)
        # eyes: ramp the commanded angle towards the set-point, eye_step per frame at most
        rate = self.g.eye_step / self.period
        step = np.clip(self.eye_target - self.q_d[self.head], -rate * dt, rate * dt)
        qd[self.head] = step / dt
        np.clip(qd, -self.qd_max, self.qd_max, out=qd)
        self.q_d = np.clip(self.q_d + qd * dt, self.q_lo, self.q_hi)
        return JointCommand(qd.copy(), self.q_d.copy())

    # --- what the recorder stores --------------------------------------------------------
    def desired_pose(self) -> F64 | None:
        """``W T_Hd``: the head at its current position, turned to look at the face."""
        if self.R_d is None:
            return None
        T = self.robot.pose(self.head_frame).copy()
        T[:3, :3] = self.R_d
        return T

    def task_error(self) -> F64:
        """(0, angle between the head's orientation and the look-at orientation): the body
        servos no position, so the position entry is 0 once there is a desired pose."""
        if self.R_d is None:
            return np.full(2, np.nan)
        R_H = self.robot.pose(self.head_frame)[:3, :3]
        e = quat_error(R_H, self.R_d)
        return np.array([0.0, 2 * np.arcsin(min(1.0, float(np.linalg.norm(e))))])


class PositionPDServo:
    """Seed 003 eq. 14 with gravity compensation: ``τ = K_SP (q_d − q) + K_SD (q̇_d − q̇) + g(q)``.

    ``K_SP = ω² M_ii``, ``K_SD = 2 ζ ω M_ii`` (``M_diag``: the inertia's diagonal at the start
    posture). A command without desired angles (``q`` None) holds the angles measured at the
    first such tick."""

    def __init__(self, M_diag: F64, omega: float = 40.0, zeta: float = 1.0, gravity: bool = True) -> None:
        m = np.asarray(M_diag, dtype=np.float64)
        self.ksp = omega**2 * m
        self.ksd = 2.0 * zeta * omega * m
        self.gravity = gravity
        self._hold: F64 | None = None

    def torque(self, command: JointCommand, state: JointState, plant: object) -> F64:
        q_d = command.q
        if q_d is None:
            if self._hold is None:
                self._hold = state.q.copy()
            q_d = self._hold
        tau = self.ksp * (q_d - state.q) + self.ksd * (command.qd - state.qd)
        if self.gravity:
            tau = tau + plant.bias_forces()  # type: ignore[attr-defined]
        return np.asarray(tau, dtype=np.float64)
