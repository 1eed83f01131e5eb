"""Joint servos: from joint commands (desired velocities q̇_d) to torques τ.

A servo is part of the simulated robot (:class:`vergence.robots.sim.SimRobot` calls it every
tick with the safety-clamped command, and clamps its torques again): a real arm's controller
does this in hardware, or a torque-interface :class:`~vergence.robots.protocols.Robot` calls
one of these itself. Each has ``torque(command, state, plant)``; ``plant`` gives the model
terms M(q) and h(q, q̇) + g(q) (``mass_matrix()``, ``bias_forces()``).

* :class:`VelocityPIServo` — the PA-10's velocity-based servo, seed 000 eq. (6)::

      τ = K_SP (q̇_d − q̇) + K_SI ∫ (q̇_d − q̇) dt

  The gains are set per joint as ``K_SP = ω_v · M_ii`` and ``K_SI = ω_i · K_SP`` from the
  diagonal of the inertia matrix at the start posture, so every joint gets roughly the same
  velocity-loop bandwidth ω_v. The integrator starts at the gravity torque of the start
  posture (the arm starts at rest, held, as a real servo does after brake release).

* :class:`ComputedTorqueServo` — the computed-torque law of seed 002 eq. (21)-(23) over all the
  robot's joints::

      q̈_d = K_D (q̇_d − q̇) + K_I ∫ (q̇_d − q̇) dt
      τ    = M(q) q̈_d + h(q, q̇) + g(q) + B q̇

  The model's viscous friction B is compensated too (seed 002 assumes d(q̇) = 0; our arm model
  has friction). Coulomb friction is left to the integral term: compensating it with a smooth
  sign function made the loop hunt (measured: 1.7 mm / 1.1° residual after 6 s on a static
  target, against 0.002 mm / 0.001° without it). Away from friction the closed loop is the
  decoupled ``q̈ = q̈_d`` of seed 002 eq. (24).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from vergence.control import kernels
from vergence.robots.protocols import JointCommand, JointState

F64 = NDArray[np.float64]


class Plant(Protocol):
    """Model terms a model-based servo needs (the simulated world provides them)."""

    def mass_matrix(self) -> F64:
        ...

    def bias_forces(self) -> F64:
        ...


class JointServo(Protocol):
    """Joint command → torques, one call per control tick."""

    def torque(self, command: JointCommand, state: JointState, plant: Plant) -> F64:
        ...


@dataclass(frozen=True)
class ServoGains:
    omega_v: float = 150.0
    """Velocity-loop bandwidth (rad/s) of the PI servo."""
    omega_i: float = 20.0
    """Integral corner (rad/s): K_SI = omega_i · K_SP. Lower values let Coulomb friction make
    the arm stick and slip (at 60/8 rad/s a static target saw 10 mm limit cycles)."""
    ct_kd: float = 100.0
    ct_ki: float = 2500.0


class VelocityPIServo:
    """Seed 000 eq. 6 on every joint; ``tau_max`` (the torque limits) enables anti-windup."""

    def __init__(self, M_diag: F64, tau_gravity: F64, dt: float, gains: ServoGains | None = None,
                 tau_max: F64 | None = None):
        g = gains or ServoGains()
        self.ksp = g.omega_v * np.asarray(M_diag, dtype=np.float64)
        self.ksi = g.omega_i * self.ksp
        self.dt = dt
        self.tau_max = tau_max
        # ∫ e dt such that K_SI ∫ = τ_gravity at start
        self.integral = np.asarray(tau_gravity, dtype=np.float64) / self.ksi
        self._tau_max = (None if tau_max is None
                         else np.ascontiguousarray(tau_max, dtype=np.float64))
        self._fast = (kernels.AVAILABLE and self._tau_max is not None
                      and self.ksp.shape == self.ksi.shape == self._tau_max.shape == (len(self.ksp),))

    def torque(self, command: JointCommand, state: JointState, plant: Plant | None = None) -> F64:
        qd_cmd, qd = command.qd, state.qd
        if (self._fast and qd_cmd.shape == qd.shape == self.integral.shape == self.ksp.shape
                and qd_cmd.dtype == qd.dtype == np.float64):
            # one compiled call, the same floats as the NumPy lines below
            tau, self.integral = kernels.pi_servo(qd_cmd, qd, self.integral, self.ksp, self.ksi,
                                                  float(self.dt), self._tau_max)
            return tau  # type: ignore[no-any-return]
        return self._torque_numpy(command, state)

    def _torque_numpy(self, command: JointCommand, state: JointState) -> F64:
        e = command.qd - state.qd
        tau = self.ksp * e + self.ksi * (self.integral + e * self.dt)
        tau_max = self.tau_max
        if tau_max is not None:
            # anti-windup: integrate only where the output is not saturated
            free = np.abs(tau) < tau_max
            self.integral = self.integral + np.where(free, e * self.dt, 0.0)
        else:
            self.integral = self.integral + e * self.dt
        return tau


class ComputedTorqueServo:
    """Seed 002 eq. 21-23 with viscous-friction compensation; needs M, h+g from the model."""

    def __init__(self, damping: F64, dt: float, gains: ServoGains | None = None):
        self.g = gains or ServoGains()
        self.B = np.asarray(damping, dtype=np.float64)
        self.dt = dt
        self.integral = np.zeros_like(self.B)

    def torque(self, command: JointCommand, state: JointState, plant: Plant) -> F64:
        qd = state.qd
        e = command.qd - qd
        self.integral = self.integral + e * self.dt
        qdd_d = self.g.ct_kd * e + self.g.ct_ki * self.integral
        return plant.mass_matrix() @ qdd_d + plant.bias_forces() + self.B * qd
