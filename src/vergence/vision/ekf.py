"""Model-based gripper pose estimation with an extended Kalman filter (seed 004 Sect. 2.3).

State ``x = [ρ, ρ̇]`` (eq. 11), ``ρ = [X, Y, Z, φ, θ, ψ]``: the gripper pose in the head base
frame B with roll-pitch-yaw angles, ``H_G^B(ρ)`` of eq. 10 (``R = Rz(ψ) Ry(θ) Rx(φ)``). The
dynamics are the constant-velocity model of eq. 12 with a constant diagonal Q; the measurement
is the B-frame position of each of the n_g model points (eq. 13), predicted by
``M(x) = H_G^B(ρ) g_i^G`` (eq. 14). A point that is not measured (occluded) keeps its row with
a huge variance in R (the seed's way of removing it), its residual set to zero.

Measurement noise: the seed's R is diagonal with one position variance. Stereo depth is much
less certain than the lateral position (at 0.5 m with b = 100 mm and f = 400 px about 5x), so
each point's 3x3 block here is eq. 8's pixel noise propagated into B
(:func:`vergence.vision.points.triangulation_cov`); ``diagonal_R=True`` gives the seed's form.

Why not filterpy: its ``ExtendedKalmanFilter`` has no iterated update, which the start-up needs
(the seed starts from the measured position of one point and zero angles; one linearised step
from zero angles does not reach a gripper turned by 90°, a few Gauss-Newton iterations on the
same measurements do), and the filter here is 12 states and a few dozen lines of numpy.

The seed's Euler angles are singular at θ = ±90° (the gripper's x axis along B's z): the tasks
keep away from it (see :mod:`vergence.tasks.humanoid`).

Stereo self-calibration (``camera_scale=True``, our extension of the seed's continuous
calibration): a wrong baseline or focal length in the model that turns pixels into points
(eq. 7-8) maps every true point ``p^C`` to ``S p^C``, exactly and linearly, with
``S = diag(c_l, c_l, c_d)`` in the camera frame (``c_l = b/b_true`` across, ``c_d =
f b/(f_true b_true)`` in depth). The gripper's LEDs have a known rigid shape, so the two scales
are observable from how the measured constellation is squashed: the state grows by
``c = [c_l, c_d]`` (a random walk of :attr:`EKFNoise.scale` per frame, kept across restarts)
and eq. 14 becomes ``M(x) = H_C^B S(c) H_B^C H_G^B(ρ) g_i^G``. The pose is then metric, and
:meth:`GripperEKF.correct` undoes ``S`` on any other point measured in the same frame (the
blocks' spots), so a target and the gripper are both metric, not only alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

#: variance given to an unmeasured (occluded) point's coordinates (m²)
OCCLUDED_VAR = 1.0e4


def euler_R(phi: float, theta: float, psi: float) -> F64:
    """Eq. 10's rotation ``Rz(ψ) Ry(θ) Rx(φ)``."""
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.array(
        [
            [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
            [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
            [-st, sf * ct, cf * ct],
        ]
    )


def euler_from_R(R: F64) -> F64:
    """(φ, θ, ψ) of a rotation (inverse of :func:`euler_R`, θ in [-π/2, π/2])."""
    theta = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    phi = np.arctan2(R[2, 1], R[2, 2])
    psi = np.arctan2(R[1, 0], R[0, 0])
    return np.array([phi, theta, psi])


def _euler_dR(phi: float, theta: float, psi: float) -> tuple[F64, F64, F64]:
    """∂R/∂φ, ∂R/∂θ, ∂R/∂ψ of eq. 10."""
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    Rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1.0]])
    Ry = np.array([[ct, 0, st], [0, 1.0, 0], [-st, 0, ct]])
    Rx = np.array([[1.0, 0, 0], [0, cf, -sf], [0, sf, cf]])
    dRz = np.array([[-sp, -cp, 0], [cp, -sp, 0], [0, 0, 0.0]])
    dRy = np.array([[-st, 0, ct], [0, 0, 0.0], [-ct, 0, -st]])
    dRx = np.array([[0.0, 0, 0], [0, -sf, -cf], [0, cf, -sf]])
    return Rz @ Ry @ dRx, Rz @ dRy @ Rx, dRz @ Ry @ Rx


def unsquash(p_B: F64, R_BC: F64, c: F64) -> F64:
    """A point measured through the camera model with the head at ``R_BC``, made metric with
    the stereo scales ``c`` = [c_l, c_d]: ``H_C^B S(c)⁻¹ H_B^C p`` (module docstring)."""
    return (R_BC * np.array([1 / c[0], 1 / c[0], 1 / c[1]])) @ R_BC.T @ np.asarray(p_B, dtype=np.float64)


def pose_matrix(rho: F64) -> F64:
    """``H_G^B(ρ)`` (eq. 10) as a 4x4."""
    T = np.eye(4)
    T[:3, :3] = euler_R(rho[3], rho[4], rho[5])
    T[:3, 3] = rho[:3]
    return T


@dataclass(frozen=True)
class EKFNoise:
    """Q per frame (diagonal, eq. 12's unmodelled dynamics) and the pixel noise behind R."""

    pos: float = 0.5e-3
    """σ of position per frame (m)."""
    ang: float = 0.01
    """σ of each Euler angle per frame (rad)."""
    vel: float = 0.01
    """σ of the linear velocity change per frame (m/s)."""
    rate: float = 0.1
    """σ of the Euler-rate change per frame (rad/s)."""
    pixel: float = 0.5
    """σ of a feature's centroid (px), propagated through eq. 8 into R."""
    scale: float = 2e-4
    """σ of each stereo scale's change per frame (``camera_scale``; calibration drifts little)."""
    scale0: float = 0.1
    """σ of the stereo scales before the first fit (10 %)."""


class GripperEKF:
    """Eq. 10-14 over ``n`` model points; with ``camera_scale`` also the stereo scales ``c``
    (state 14: ``[ρ, ρ̇, c_l, c_d]``, see the module docstring)."""

    SCALE_RANGE = (0.75, 1.33)
    """The stereo scales are kept inside this range (a 25 % camera model error at most)."""

    def __init__(
        self, noise: EKFNoise | None = None, diagonal_R: bool = False, camera_scale: bool = False
    ) -> None:
        self.noise = noise or EKFNoise()
        self.diagonal_R = diagonal_R
        self.camera_scale = camera_scale
        self.ns = 14 if camera_scale else 12
        self.x = np.zeros(self.ns)
        self.P = np.eye(self.ns)
        nz = self.noise
        q = [nz.pos**2] * 3 + [nz.ang**2] * 3 + [nz.vel**2] * 3 + [nz.rate**2] * 3
        self.Q = np.diag(q + [nz.scale**2] * (self.ns - 12))
        self.t: float | None = None
        self.R_BC = np.eye(3)
        """The cameras' orientation in B of the frame being fused (eq. 9; ``camera_scale``)."""
        if camera_scale:
            self.x[12:] = 1.0
            self.P[12:, 12:] = np.eye(2) * nz.scale0**2

    # --- model -----------------------------------------------------------------------------
    @staticmethod
    def measure(rho: F64, g_G: F64) -> tuple[F64, F64]:
        """``M(x)`` (eq. 14): (n, 3) model points in B, and its (3n, 12) Jacobian."""
        R = euler_R(rho[3], rho[4], rho[5])
        dR = _euler_dR(rho[3], rho[4], rho[5])
        n = len(g_G)
        m = g_G @ R.T + rho[:3]
        H = np.zeros((3 * n, 12))
        for i in range(n):
            r = slice(3 * i, 3 * i + 3)
            H[r, 0:3] = np.eye(3)
            for k in range(3):
                H[r, 3 + k] = dR[k] @ g_G[i]
        return m, H

    def scales(self) -> F64:
        """``[c_l, c_d]`` (ones without ``camera_scale``)."""
        return self.x[12:14].copy() if self.camera_scale else np.ones(2)

    def _S_B(self, c: F64) -> F64:
        """``S(c)`` in B: ``H_C^B diag(c_l, c_l, c_d) H_B^C``."""
        return (self.R_BC * np.array([c[0], c[0], c[1]])) @ self.R_BC.T

    def measure_full(self, x: F64, g_G: F64) -> tuple[F64, F64]:
        """The measured (scaled) model points and the (3n, ns) Jacobian of the whole state."""
        m, H6 = self.measure(x[:6], g_G)
        n = len(g_G)
        H = np.zeros((3 * n, self.ns))
        if not self.camera_scale:
            H[:, :12] = H6
            return m, H
        A = self._S_B(x[12:14])
        El = (self.R_BC * np.array([1.0, 1.0, 0.0])) @ self.R_BC.T
        Ed = (self.R_BC * np.array([0.0, 0.0, 1.0])) @ self.R_BC.T
        for i in range(n):
            r = slice(3 * i, 3 * i + 3)
            H[r, :12] = A @ H6[r]
            H[r, 12] = El @ m[i]
            H[r, 13] = Ed @ m[i]
        return m @ A.T, H

    def predicted(self, g_G: F64) -> F64:
        """The model points where the cameras' model will measure them (projection windows)."""
        return self.measure_full(self.x, g_G)[0]

    def correct(self, p_B: F64) -> F64:
        """A point measured through the camera model in this frame, made metric: ``S(c)⁻¹ p``."""
        if not self.camera_scale:
            return np.asarray(p_B, dtype=np.float64).copy()
        return unsquash(p_B, self.R_BC, self.x[12:14])

    # --- filter ----------------------------------------------------------------------------
    def initialize(self, t: float, p0: F64, pos_sigma: float = 0.05, ang_sigma: float = 2.0) -> None:
        """The seed's start: translation at a measured gripper point, every other element 0
        (the stereo scales, a calibration, are kept with their covariance)."""
        c, Pc = self.x[12:].copy(), self.P[12:, 12:].copy()
        self.x = np.zeros(self.ns)
        self.x[:3] = p0
        self.P = np.zeros((self.ns, self.ns))
        self.P[:12, :12] = np.diag([pos_sigma**2] * 3 + [ang_sigma**2] * 3 + [0.05**2] * 3 + [0.2**2] * 3)
        self.x[12:], self.P[12:, 12:] = c, Pc
        self.t = t

    def predict(self, t: float) -> None:
        """Eq. 12 from the last sample to ``t``."""
        if self.t is None:
            self.t = t
            return
        dt = t - self.t
        if dt <= 0:
            return
        F = np.eye(self.ns)
        F[:6, 6:12] = dt * np.eye(6)
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + self.Q
        self.t = t

    def _R(self, covs: list[F64 | None]) -> F64:
        n = len(covs)
        R = np.zeros((3 * n, 3 * n))
        for i, c in enumerate(covs):
            r = slice(3 * i, 3 * i + 3)
            if c is None:
                R[r, r] = OCCLUDED_VAR * np.eye(3)
            else:
                R[r, r] = np.diag(np.diag(c)) if self.diagonal_R else c
        return R

    def update(
        self, g_G: F64, z: F64, covs: list[F64 | None], iterations: int = 1, fit_scale: bool = True
    ) -> F64:
        """Measurement update with model points ``g_G`` (n, 3) and measured ``z`` (n, 3) in B;
        ``covs[i]`` None = point i unmeasured. ``iterations`` > 1: iterated EKF (start-up).
        ``fit_scale=False`` (``camera_scale`` only): the stereo scales are *considered* (their
        uncertainty enters the pose's gain) but not updated (Schmidt-Kalman: their gain rows
        zeroed, the covariance by the Joseph form, valid for any gain). With few points and
        uncertain scales this leaves the pose short of a full fit, so a one-shot fit (the
        start-up) should fit the scales too. (Taking the scales as known instead makes the
        pose over-confident, and the scales then learn slowly.)
        Returns the (n, 3) residuals of the measured points after the update (NaN unmeasured)."""
        seen = np.array([c is not None for c in covs])
        R = self._R(covs)
        x_prior, P_prior = self.x.copy(), self.P
        x_i = x_prior.copy()
        K = H = None
        for _ in range(max(1, iterations)):
            m, H = self.measure_full(x_i, g_G)
            res = np.where(seen[:, None], z - m, 0.0).ravel()
            S = H @ P_prior @ H.T + R
            K = np.linalg.solve(S, H @ P_prior).T
            if self.camera_scale and not fit_scale:
                K[12:] = 0.0
            # iterated EKF (Gauss-Newton on the same measurement): linearise at x_i
            x_i = x_prior + K @ (res - H @ (x_prior - x_i))
        assert K is not None and H is not None
        self.x = x_i
        IKH = np.eye(self.ns) - K @ H
        self.P = IKH @ P_prior @ IKH.T + K @ R @ K.T  # Joseph form
        self.x[3:6] = (self.x[3:6] + np.pi) % (2 * np.pi) - np.pi
        if self.camera_scale:
            self.x[12:] = np.clip(self.x[12:], *self.SCALE_RANGE)
        m, _ = self.measure_full(self.x, g_G)
        return np.where(seen[:, None], z - m, np.nan)

    @property
    def rho(self) -> F64:
        return self.x[:6].copy()

    def pose(self) -> F64:
        """``H_G^B`` of the current estimate (4x4)."""
        return pose_matrix(self.x[:6])
