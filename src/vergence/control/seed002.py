"""Seed 002's hand & eye-vergence controller: acceleration level, computed torque, MFF.

Seed 002 ("hand & eye-vergence dual visual servoing", Sect. III) commands joint
*accelerations* and turns them into torques by the robot's model:

* hand (eq. 6-8, after Siciliano): the end-effector's desired acceleration
  ``a = a_d + K_Dp (v_d − v) + K_Pp Δp`` (orientation: ``α = K_Do (ω_d − ω) + K_Po Δε``), then
  ``q̈_p = J⁺ (ẍ − J̇ q̇)``;
* eyes (eq. 16-20, closed loop eq. 26-27 ``Δω̇ + K_D Δω + K_P ε = 0``): each camera's joints
  ``q̈_C = K_P (q_Cd − q_C) + K_D (q̇_Cd − q̇_C)`` towards the angles that centre the target
  (eq. 9-11, :func:`~vergence.control.eye.desired_head_angles`);
* both stacked into ``q̈_d`` (eq. 20) and ``τ = M(q) q̈_d + h(q, q̇) q̇ + g(q)`` (eq. 21-23).

The loop's joint servo takes velocity commands, so the accelerations are integrated into a
velocity reference ``q̇_ref += q̈_d · dt`` (kept within ``ref_slack`` rad/s of the measured
``q̇`` so that it cannot wind up while a joint is held back) that the computed-torque servo
(:class:`~vergence.control.servo.ComputedTorqueServo`: ``τ = M(q)(K_D (q̇_ref − q̇) + K_I ∫…)
+ h + g``, 100 rad/s, i.e. 25x the hand's and 5x the eyes' bandwidth) follows. Seed 002
assumes no friction (``d(q̇) = 0``, eq. 1); the simulated PA-10 has Coulomb friction, which
an exact ``τ = M q̈_d + h + g`` with no feedback would leave uncompensated (the arm sticks
under small accelerations), hence the inner velocity loop.

MFF (motion-feedforward) compensation (seed 002 Sect. II.A: the recognition error "is
decreased by ... 1-step GA, MFF compensation method and the eye-vergence camera system"):
an estimate is made in the hand frame at exposure and used a frame later, after the hand has
moved. Here it is placed in the world with the hand pose *at exposure* (the hand loop's
target ``W T_Ed``) and brought into the *current* hand frame for the eyes every tick, so the
hand's own motion since exposure is compensated; the target's velocity (from successive world
estimates, low-passed) is fed forward to the hand as ``v_d``.

Gains are not printed; the defaults put both loops at critical damping, the hand at the
bandwidth of the velocity law's default (ω_n = 4 rad/s) and the eyes at ω_n = 20 rad/s
("relatively high gain to the eye-vergence controller").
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


@dataclass(frozen=True)
class AccelGains:
    """Gains of seed 002's acceleration-level laws (s⁻², s⁻¹)."""

    kp_pos: float = 16.0
    kd_pos: float = 8.0
    kp_ori: float = 16.0
    kd_ori: float = 8.0
    eye_kp: float = 400.0
    eye_kd: float = 40.0
    velocity_filter_tau: float = 0.1
    """Low-pass (s) of the target velocity fed forward (from successive estimates)."""
    sigma_min: float = 0.05
    lambda_max: float = 0.08
    ref_slack: float = 0.5
    """Largest |q̇_ref − q̇| (rad/s) of the integrated velocity reference."""


class Seed002HandEye:
    """:class:`~vergence.control.controller.Controller` of seed 002 (module docstring)."""

    def __init__(self, robot: Robot, T_Ed_M: F64, half_baseline: float, gains: AccelGains | None = None,
                 *, fixed: bool = False, end_effector: str, arm: str = "arm", head: str = "head") -> None:
        self.robot = robot
        self.g = gains or AccelGains()
        self.T_M_Ed = inv_T(T_Ed_M)
        self.l8 = half_baseline
        self.fixed = fixed
        self.end_effector = end_effector
        self.arm_group = arm
        self.arm = robot.layout.slice(arm)
        self.head = robot.layout.slice(head)
        self.n = robot.layout.n
        self.T_W_M: F64 | None = None  # the target in the world (estimate placed at exposure)
        self.T_W_Ed: F64 | None = None
        self.v_M = np.zeros(3)  # the target's velocity (world), low-passed
        self._t_est: float | None = None
        self.valid = False
        self._J_prev: F64 | None = None
        self._qd_head_d = np.zeros(3)
        self._q_head_d: F64 | None = None
        self._lam2 = 0.0
        self._ticks = 0
        self._qd_ref: F64 | None = None

    # --- Controller -------------------------------------------------------------------
    def observe(self, obs: Observation | None, state: JointState) -> None:
        if obs is None or not obs.usable:
            self.valid = False
            self._t_est = None
            self.v_M[:] = 0.0
            return
        T_new = obs.T_world_ref @ obs.estimate.T_ref_target  # MFF: the hand pose at exposure
        t = obs.estimate.t
        if self.T_W_M is not None and self._t_est is not None and t > self._t_est:
            dt = t - self._t_est
            a = dt / (self.g.velocity_filter_tau + dt)
            self.v_M = (1 - a) * self.v_M + a * (T_new[:3, 3] - self.T_W_M[:3, 3]) / dt
        self.T_W_M = T_new
        self.T_W_Ed = T_new @ self.T_M_Ed
        self._t_est = t
        self.valid = True

    def command(self, state: JointState) -> JointCommand:
        dt = self.robot.dt
        qdd = np.zeros(self.n)
        T_W_E = self.robot.pose(self.end_effector)
        J = self.robot.jacobian(self.end_effector, self.arm_group)
        qd_arm = state.qd[self.arm]
        Jdot = (J - self._J_prev) / dt if self._J_prev is not None else np.zeros_like(J)
        self._J_prev = J.copy()
        if self.valid and self.T_W_Ed is not None:
            g = self.g
            e_p = self.T_W_Ed[:3, 3] - T_W_E[:3, 3]
            e_o = T_W_E[:3, :3] @ quat_error(T_W_E[:3, :3], self.T_W_Ed[:3, :3])
            v = J @ qd_arm
            a_lin = g.kd_pos * (self.v_M - v[:3]) + g.kp_pos * e_p  # eq. 6 (a_d = 0)
            a_ang = g.kd_ori * (0.0 - v[3:]) + g.kp_ori * e_o  # eq. 7 (target not rotating)
            if self._ticks % 10 == 0:
                self._lam2 = damping_for(J, g.sigma_min, g.lambda_max)
            Jp = damped_pinv(J, g.sigma_min, g.lambda_max, self._lam2)
            qdd[self.arm] = Jp @ (np.concatenate([a_lin, a_ang]) - Jdot @ qd_arm)  # eq. 8
        else:  # no target: brake the arm
            qdd[self.arm] = -self.g.kd_pos * qd_arm
        qdd[self.head] = self._eye_acceleration(state, T_W_E)
        self._ticks += 1
        ref = state.qd.copy() if self._qd_ref is None else self._qd_ref
        s = self.g.ref_slack
        self._qd_ref = np.clip(ref + qdd * dt, state.qd - s, state.qd + s)
        return JointCommand(self._qd_ref.copy())

    def _eye_acceleration(self, state: JointState, T_W_E: F64) -> F64:
        """eq. 16-20: PD at acceleration level towards the angles that centre the target,
        from the estimate brought into the current hand frame (MFF)."""
        q, qd = state.q[self.head], state.qd[self.head]
        g = self.g
        if self.fixed:
            return np.asarray(g.eye_kp * (0.0 - q) + g.eye_kd * (0.0 - qd), dtype=np.float64)
        if self.T_W_M is None:
            return np.asarray(-g.eye_kd * qd, dtype=np.float64)
        p_E = inv_T(T_W_E) @ np.append(self.T_W_M[:3, 3], 1.0)
        q_d = desired_head_angles(p_E[:3], self.l8)
        dt = self.robot.dt
        if self._q_head_d is not None:
            a = dt / (g.velocity_filter_tau + dt)
            self._qd_head_d = (1 - a) * self._qd_head_d + a * (q_d - self._q_head_d) / dt
        self._q_head_d = q_d
        return np.asarray(g.eye_kp * (q_d - q) + g.eye_kd * (self._qd_head_d - qd), dtype=np.float64)

    def desired_pose(self) -> F64 | None:
        return self.T_W_Ed

    def task_error(self) -> F64:
        if self.T_W_Ed is None:
            return np.full(2, np.nan)
        T_W_E = self.robot.pose(self.end_effector)
        e_p = self.T_W_Ed[:3, 3] - T_W_E[:3, 3]
        e_o = quat_error(T_W_E[:3, :3], self.T_W_Ed[:3, :3])
        return np.array([np.linalg.norm(e_p), 2 * np.arcsin(min(1.0, float(np.linalg.norm(e_o))))])
