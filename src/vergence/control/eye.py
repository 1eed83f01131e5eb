"""Eye-vergence visual servoing, the inner loop (seed 001 eq. 15-20, seed 000 eq. 7-12).

Desired head angles from the estimated target position in the hand frame ``E p_M̂``::

    q8d  = atan2(E y_M̂, E z_M̂)                     (eq. 15)   common tilt
    q9d  = atan2(−l8R + E x_M̂, z')                 (eq. 16)   right pan
    q10d = atan2( l8L + E x_M̂, z')                 (eq. 17)   left pan

with ``z' = sqrt(E y_M̂² + E z_M̂²)`` the depth in the tilted frame (equal to the seeds'
``E z_M̂`` when the target is level, and exact for this head's geometry otherwise).
Control, updated every 33 ms and held in between, limited to ``qd_max``::

    q̇_Cd = K_P (q_d − q) [+ K_D (q̇_d − q̇)]          (eq. 18-20 P / seed 000 eq. 10-12 PD)

In fixed-camera mode the head holds q8 = q9 = q10 = 0 (parallel optical axes). With an
invalid estimate the eyes hold their angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class EyeGains:
    kp: float = 8.0
    kd: float = 0.0
    qd_max: float = 3.0
    """Limit of the commanded eye speed (rad/s)."""


def desired_head_angles(p_E: F64, half_baseline: float) -> F64:
    """(q8d, q9d, q10d) for a target at ``p_E`` in the hand frame (eq. 15-17)."""
    x, y, z = (float(v) for v in p_E)
    q8 = np.arctan2(y, z)
    zt = np.hypot(y, z)
    return np.array([q8, np.arctan2(x - half_baseline, zt), np.arctan2(x + half_baseline, zt)])


class EyeVergence:
    """Inner loop; :meth:`update` once per frame, :meth:`command` every tick (held value)."""

    def __init__(self, half_baseline: float, gains: EyeGains | None = None, fixed: bool = False):
        self.l8 = half_baseline
        self.gains = gains or EyeGains()
        self.fixed = fixed
        self.q_d: F64 | None = None
        self._q_d_prev: F64 | None = None
        self._t_prev: float | None = None
        self._cmd = np.zeros(3)

    def update(self, t: float, valid: bool, p_E: F64 | None, q_head: F64, qd_head: F64) -> None:
        g = self.gains
        if self.fixed:
            self.q_d = np.zeros(3)
        elif valid and p_E is not None and np.isfinite(p_E).all():
            self.q_d = desired_head_angles(p_E, self.l8)
        else:
            self._cmd = np.zeros(3)  # hold
            self._t_prev = None
            return
        assert self.q_d is not None
        qdd = np.zeros(3)
        if self._q_d_prev is not None and self._t_prev is not None and t > self._t_prev:
            qdd = (self.q_d - self._q_d_prev) / (t - self._t_prev)
        self._q_d_prev, self._t_prev = self.q_d.copy(), t
        cmd = g.kp * (self.q_d - q_head) + g.kd * (qdd - qd_head)
        self._cmd = np.clip(cmd, -g.qd_max, g.qd_max)

    def command(self) -> F64:
        return self._cmd.copy()
