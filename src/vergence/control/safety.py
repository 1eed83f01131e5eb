"""The safety layer: every command to the robot passes through here.

It clamps joint velocity commands to the speed limits and, near a joint's position limit,
to the speed that stops the joint before the limit (a braking margin); it keeps desired joint
positions (position-servoed systems) inside the limits less that margin; it clamps torques to
the actuator limits; and it replaces any non-finite command entry by zero (a non-finite
desired position by the measured one) and counts it. Every clamp is counted per joint so the
run file shows how often the limits acted. Works on any robot: arrays in its joint order.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vergence.control import kernels
from vergence.robots.limits import JointLimits
from vergence.robots.protocols import JointCommand

F64 = NDArray[np.float64]


class SafetyLayer:
    """Clamp and count. ``margin`` (rad) is the braking zone before a position limit (one
    number, or one per joint: a slide joint's in m)."""

    def __init__(self, limits: JointLimits, margin: float | F64 = 0.05, brake_gain: float = 10.0):
        self.limits = limits
        self.margin = margin
        self.brake_gain = brake_gain
        n = len(limits.q_min)
        self.speed_clamps = np.zeros(n, dtype=np.int64)
        self.position_clamps = np.zeros(n, dtype=np.int64)
        self.torque_clamps = np.zeros(n, dtype=np.int64)
        self.nonfinite = 0
        self.total = 0
        """Running total of clamped command entries (all kinds)."""
        self._q_hi = limits.q_max - margin
        self._q_lo = limits.q_min + margin
        self._last_q: F64 | None = None
        # the compiled clamps (same floats as the NumPy code below) take these as they are
        self._qd_max = np.ascontiguousarray(limits.qd_max, dtype=np.float64)
        self._tau_max = np.ascontiguousarray(limits.tau_max, dtype=np.float64)
        self._fast = (kernels.AVAILABLE and np.ndim(brake_gain) == 0
                      and self._q_hi.shape == self._q_lo.shape == (n,)
                      and self._qd_max.shape == self._tau_max.shape == (n,))

    def velocity(self, qd_cmd: F64, q: F64) -> F64:
        """Joint velocity command within speed limits, slowing to 0 at the position limits.

        Inside ``margin`` of a limit the allowed speed towards it is
        ``brake_gain · (distance left to limit − margin)``, so a joint never passes its limit.
        """
        cmd = np.asarray(qd_cmd, dtype=np.float64)
        q = np.asarray(q, dtype=np.float64)
        if self._fast and cmd.shape == q.shape == self._qd_max.shape:
            # finite command and reading (the common case): one compiled call
            out, changed = kernels.clamp_velocity_finite(
                cmd, q, self._q_lo, self._q_hi, self._qd_max, float(self.brake_gain),
                self.speed_clamps, self.position_clamps)
            if changed >= 0:
                self.total += int(changed)
                return out  # type: ignore[no-any-return]
        return self._velocity_numpy(cmd, q)

    def _velocity_numpy(self, cmd: F64, q: F64) -> F64:
        lim = self.limits
        if not np.isfinite(cmd).all():
            bad = ~np.isfinite(cmd)
            self.nonfinite += int(bad.sum())
            cmd = np.where(bad, 0.0, cmd)
        if not np.isfinite(q).all():
            # a joint whose reading is not finite cannot be kept off its limits: hold it
            # (without this the brake bounds below turn NaN and the NaN passes to the robot)
            badq = ~np.isfinite(q)
            self.nonfinite += int(badq.sum())
            q = np.where(badq, 0.5 * (self._q_lo + self._q_hi), q)
            cmd = np.where(badq, 0.0, cmd)
        hi = np.minimum(lim.qd_max, np.maximum(self.brake_gain * (self._q_hi - q), 0.0))
        lo = -np.minimum(lim.qd_max, np.maximum(self.brake_gain * (q - self._q_lo), 0.0))
        out = np.minimum(np.maximum(cmd, lo), hi)
        changed = out != cmd
        if changed.any():
            near = (hi < lim.qd_max) | (lo > -lim.qd_max)
            self.position_clamps += changed & near
            self.speed_clamps += changed & ~near
            self.total += int(changed.sum())
        return out

    def position(self, q_cmd: F64, q: F64) -> F64:
        """Desired joint positions inside ``[q_min + margin, q_max − margin]`` (a non-finite
        entry becomes the measured angle ``q``)."""
        cmd = np.asarray(q_cmd, dtype=np.float64)
        if not np.isfinite(cmd).all():
            bad = ~np.isfinite(cmd)
            self.nonfinite += int(bad.sum())
            cmd = np.where(bad, q, cmd)
        if not np.isfinite(cmd).all():  # the measured angle was not finite either: keep the
            bad = ~np.isfinite(cmd)     # last desired angle sent (else the mid-range)
            keep = self._last_q if self._last_q is not None else 0.5 * (self._q_lo + self._q_hi)
            cmd = np.where(bad, keep, cmd)
        out = np.clip(cmd, self._q_lo, self._q_hi)
        self._last_q = out
        changed = out != cmd
        if changed.any():
            self.position_clamps += changed
            self.total += int(changed.sum())
        return out

    def command(self, cmd: JointCommand, q: F64) -> JointCommand:
        """The whole joint command within the limits (:meth:`velocity`, :meth:`position`)."""
        qd = self.velocity(cmd.qd, q)
        return JointCommand(qd, None if cmd.q is None else self.position(cmd.q, q))

    def torque(self, tau: F64) -> F64:
        """Torques within the actuator limits (non-finite entries become 0 and are counted)."""
        t = np.asarray(tau, dtype=np.float64)
        if self._fast and t.shape == self._tau_max.shape:
            out, bad_n, hit_n = kernels.clamp_torque(t, self._tau_max, self.torque_clamps)
            self.nonfinite += int(bad_n)
            self.total += int(hit_n)
            return out  # type: ignore[no-any-return]
        return self._torque_numpy(t)

    def _torque_numpy(self, tau: F64) -> F64:
        t = np.asarray(tau, dtype=np.float64).copy()
        bad = ~np.isfinite(t)
        if bad.any():
            self.nonfinite += int(bad.sum())
            t[bad] = 0.0
        m = self.limits.tau_max
        hit = (t > m) | (t < -m)
        if hit.any():
            self.torque_clamps += hit
            self.total += int(hit.sum())
            np.minimum(np.maximum(t, -m, out=t), m, out=t)  # = np.clip (t is finite), 4x cheaper
        return t

    def counts(self) -> dict[str, NDArray[np.int64] | int]:
        return {
            "speed": self.speed_clamps.copy(),
            "position": self.position_clamps.copy(),
            "torque": self.torque_clamps.copy(),
            "nonfinite": self.nonfinite,
        }
