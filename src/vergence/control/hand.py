"""Hand visual servoing, the outer loop (PBVS).

Desired hand pose from the estimate (seed 002 eq. 3):
``W T_Ed = W T_E(exposure) · E T_M̂ · (Ed T_M)⁻¹`` — refreshed whenever a new valid estimate
arrives (every 33 ms); between frames the loop runs at the control rate on the measured hand
pose.

Control law (seed 000 eq. 3-5, seed 001 eq. 9-13)::

    W ṙ_d = K_Pp · W r_{E,Ed} + K_Vp · W ṙ_{E,Ed}                  (eq. 3 / 9)
    W ω_d = K_Po · W R_E · E Δε + K_Vo · W ω_{E,Ed}                (eq. 4 / 10)
    q̇_d   = J⁺(q) [W ṙ_d; W ω_d]                                   (eq. 5 / 12)
    q̇_d  += k_p (q_Ed − q)        optional IK-assisted term          (seed 001 eq. 13)

``J⁺`` is the damped pseudo-inverse ``Jᵀ(J Jᵀ + λ² I)⁻¹`` with λ growing near singularities
(the smallest singular value below ``sigma_min``). The error velocity uses the desired pose's
velocity (finite difference between estimates, low-pass filtered) minus the measured hand
velocity ``J q̇``. With an invalid estimate the loop outputs zero velocity (feedback cut,
seed 000 Sect. 4: the hand holds still).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vergence.control import kernels
from vergence.spatial import inv_T, quat_error

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class HandGains:
    kp_pos: float = 4.0
    kv_pos: float = 0.3
    kp_ori: float = 4.0
    kv_ori: float = 0.1
    sigma_min: float = 0.05
    """Below this smallest singular value of J, damping λ grows (damped least squares)."""
    lambda_max: float = 0.08
    k_ik: float = 0.0
    """Gain of seed 001 eq. 13's IK term (0 = off)."""
    velocity_filter_tau: float = 0.1
    """Time constant (s) of the low-pass on the desired pose's velocity."""


def damping_for(J: F64, sigma_min: float, lambda_max: float) -> float:
    """λ² of the damped least squares: 0 while the smallest singular value of J is above
    ``sigma_min``, growing smoothly to ``lambda_max²`` at the singularity."""
    smin = float(np.linalg.svd(J, compute_uv=False)[-1])
    return 0.0 if smin >= sigma_min else (1.0 - (smin / sigma_min) ** 2) * lambda_max**2


def damped_pinv(J: F64, sigma_min: float, lambda_max: float, lam2: float | None = None) -> F64:
    """``Jᵀ (J Jᵀ + λ² I)⁻¹`` with λ = 0 away from singularities (plain pseudo-inverse)."""
    if lam2 is None:
        lam2 = damping_for(J, sigma_min, lambda_max)
    if kernels.AVAILABLE and _contiguous(J):
        X, info = kernels.damped_solve(J, float(lam2))  # the same floats, compiled
        if info == 0:
            return X.T  # type: ignore[no-any-return]
    return _damped_pinv_numpy(J, lam2)


class HandPBVS:
    """Outer loop. Call :meth:`set_estimate` at the vision rate, :meth:`command` every tick."""

    def __init__(
        self,
        T_Ed_M: F64,
        gains: HandGains | None = None,
        ik: Callable[[F64, F64], F64 | None] | None = None,
    ) -> None:
        """``ik(W T_Ed, q) -> q_Ed`` (the arm group's joints, or None if unreachable) feeds
        seed 001 eq. 13's term; it is called once per new estimate, only when
        ``gains.k_ik > 0``. Joint arrays here are the arm group's (the columns of J)."""
        self.gains = gains or HandGains()
        self.ik = ik
        self.T_M_Ed = inv_T(T_Ed_M)
        self.T_W_Ed: F64 | None = None
        self.v_d = np.zeros(6)  # velocity of the desired pose (world), filtered
        self._last_t: float | None = None
        self.valid = False
        self.q_Ed: F64 | None = None
        self._lam2 = 0.0
        self._ticks = 0

    def set_estimate(self, t: float, valid: bool, T_W_E_exposure: F64, T_E_M: F64 | None,
                     q: F64 | None = None) -> None:
        """New estimate from the frame exposed at ``t`` (hand pose at that exposure);
        ``q`` (current joints, passed to ``ik`` as they are) warm-starts the IK of the
        optional eq. 13 term."""
        if not valid or T_E_M is None or not np.isfinite(T_E_M).all():
            self.valid = False
            self._last_t = None
            self.v_d[:] = 0.0
            return
        T_new = T_W_E_exposure @ T_E_M @ self.T_M_Ed
        if self.T_W_Ed is not None and self._last_t is not None and t > self._last_t:
            dt = t - self._last_t
            lin = (T_new[:3, 3] - self.T_W_Ed[:3, 3]) / dt
            R_old = self.T_W_Ed[:3, :3]
            ang = 2.0 * R_old @ quat_error(R_old, T_new[:3, :3]) / dt
            a = dt / (self.gains.velocity_filter_tau + dt)
            self.v_d = (1 - a) * self.v_d + a * np.concatenate([lin, ang])
        self.T_W_Ed = T_new
        self._last_t = t
        self.valid = True
        if self.gains.k_ik > 0 and self.ik is not None and q is not None:
            q_new = self.ik(T_new, q)
            if q_new is not None:  # unreachable: keep the previous q_Ed (or none)
                self.q_Ed = np.asarray(q_new, dtype=np.float64)

    def error(self, T_W_E: F64) -> tuple[F64, F64]:
        """(position error W r_{E,Ed}, world rotation-error vector W R_E E Δε)."""
        assert self.T_W_Ed is not None
        e_p = self.T_W_Ed[:3, 3] - T_W_E[:3, 3]
        e_o = T_W_E[:3, :3] @ quat_error(T_W_E[:3, :3], self.T_W_Ed[:3, :3])
        return e_p, e_o

    def command(self, T_W_E: F64, J: F64, q: F64, qd: F64) -> F64:
        """Desired arm joint velocities q̇_d (one per column of J) from the arm's ``q``, ``qd``."""
        if not self.valid or self.T_W_Ed is None:
            return np.zeros(J.shape[1])
        g = self.gains
        if self._ticks % 10 == 0:  # singular values change slowly: refresh λ every 10 ticks
            self._lam2 = damping_for(J, g.sigma_min, g.lambda_max)
        self._ticks += 1
        qd_d: F64 | None = None
        if kernels.AVAILABLE and _contiguous(J) and _kernel_ok(T_W_E, self.T_W_Ed, qd, self.v_d):
            out, info = kernels.pbvs_command(T_W_E, self.T_W_Ed, J, qd, self.v_d, g.kp_pos,
                                             g.kv_pos, g.kp_ori, g.kv_ori, self._lam2)
            if info == 0:  # the same floats as _command_numpy (tests/test_tick.py)
                qd_d = out
        if qd_d is None:
            qd_d = self._command_numpy(T_W_E, J, qd)
        if g.k_ik > 0 and self.q_Ed is not None:
            qd_d = qd_d + g.k_ik * (self.q_Ed - q)
        return qd_d

    def _command_numpy(self, T_W_E: F64, J: F64, qd: F64) -> F64:
        """Seed 000 eq. 3-5 in NumPy (the reference the compiled :meth:`command` matches)."""
        g = self.gains
        e_p, e_o = self.error(T_W_E)
        v_hand = J @ qd
        rd = g.kp_pos * e_p + g.kv_pos * (self.v_d[:3] - v_hand[:3])
        wd = g.kp_ori * e_o + g.kv_ori * (self.v_d[3:] - v_hand[3:])
        Jp = _damped_pinv_numpy(J, self._lam2)
        return np.asarray(Jp @ np.concatenate([rd, wd]), dtype=np.float64)


def _kernel_ok(*arrays: F64) -> bool:
    """All float64 and C-contiguous (what the compiled kernels are built for)."""
    return all(a.dtype == np.float64 and a.flags.c_contiguous for a in arrays)


def _contiguous(J: F64) -> bool:
    """A float64 Jacobian in one block, C or Fortran order: the compiled products then call
    BLAS with the same layout as NumPy's (a site Jacobian's columns picked out of MuJoCo's
    buffer come in Fortran order; gemv sums in a different order for the two)."""
    f = J.flags
    return J.dtype == np.float64 and J.ndim == 2 and (f.c_contiguous or f.f_contiguous)


def _damped_pinv_numpy(J: F64, lam2: float) -> F64:
    """:func:`damped_pinv` in NumPy (the reference of the compiled one)."""
    A = J @ J.T
    A.flat[:: A.shape[0] + 1] += lam2  # the diagonal (np.diag_indices_from costs ~5 µs a tick)
    return np.asarray(np.linalg.solve(A, J).T, dtype=np.float64)
