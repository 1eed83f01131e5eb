"""Position-based visual servoing of the gripper in its own frame (seed 004 Sect. 2 and 2.4).

* Position error (eq. 15): ``Δd = p^G − r^G`` with ``p^G = (H_G^B)⁻¹ p^B`` the target point
  in the gripper frame (``H_G^B`` the EKF's gripper pose, ``p^B`` the target measured by eq. 8-9)
  and ``r^G`` where that point should be in the gripper frame.
* Orientation error (eq. 16-19): the quaternion ``q_δ^σ = (q_σ^B)⁻¹ q_δ^B`` from the current to
  the desired orientation, its angle γ and axis ``u^G``; ``Δσ = γ u^G``.
* Control (eq. 3): ``ρ̇^G = (c1 Δd, c2 Δσ)`` in the gripper frame, turned into joint rates with
  the arm's *model* kinematics only: ``ρ̇^G = [H_G^R(φ)]⁻¹ J(φ) φ̇`` (eq. 1, 3). Hand-eye
  calibration never enters: both errors come from the images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vergence.spatial import R_to_quat, quat_conj, quat_mul

F64 = NDArray[np.float64]


def position_error(T_BG: F64, p_B: F64, r_G: F64) -> F64:
    """Eq. 15: ``Δd = (H_G^B)⁻¹ p^B − r^G`` (m, gripper frame)."""
    R, t = T_BG[:3, :3], T_BG[:3, 3]
    return R.T @ (np.asarray(p_B, dtype=np.float64) - t) - np.asarray(r_G, dtype=np.float64)


def orientation_error(R_BG: F64, R_B_desired: F64) -> F64:
    """Eq. 16-19: ``Δσ = γ u^G`` (rad, gripper frame) from the current and desired gripper
    orientations in B (eq. 17's quaternions from rotation matrices; the shorter way round)."""
    q_s = R_to_quat(R_BG)
    q_d = R_to_quat(R_B_desired)
    q = quat_mul(quat_conj(q_s), q_d)  # eq. 18
    if q[0] < 0:
        q = -q
    s, v = float(q[0]), q[1:]
    sn = float(np.linalg.norm(v))
    if sn < 1e-12:
        return np.zeros(3)
    gamma = 2.0 * np.arctan2(sn, s)  # inverse of eq. 16
    return gamma * v / sn


@dataclass(frozen=True)
class PBVSGains:
    c1: float = 2.0
    """Position gain (1/s)."""
    c2: float = 2.0
    """Orientation gain (1/s)."""
    v_max: float = 0.08
    """Gripper speed cap (m/s)."""
    w_max: float = 0.8
    """Rotation-rate cap (rad/s)."""
    damping: float = 1e-3
    """Damped least squares λ² for the Jacobian inverse near singular postures."""


def gripper_twist(gains: PBVSGains, dd: F64, ds: F64) -> F64:
    """``ρ̇^G = (c1 Δd, c2 Δσ)`` with the speed caps applied (direction kept)."""
    v = gains.c1 * np.asarray(dd, dtype=np.float64)
    w = gains.c2 * np.asarray(ds, dtype=np.float64)
    nv, nw = float(np.linalg.norm(v)), float(np.linalg.norm(w))
    if nv > gains.v_max:
        v = v * (gains.v_max / nv)
    if nw > gains.w_max:
        w = w * (gains.w_max / nw)
    return np.concatenate([v, w])


def joint_rates(
    twist_G: F64,
    R_WG: F64,
    J_W: F64,
    damping: float = 1e-3,
    blocked: NDArray[np.bool_] | None = None,
    weights: F64 | None = None,
) -> F64:
    """Eq. 3 solved for φ̇: the model's world-frame Jacobian ``J_W`` (6, n) of the gripper
    site turned into the gripper frame (``[H_G^R]⁻¹ J``), inverted by damped least squares.
    ``blocked`` joints (at a limit) get no rate; the others take over their share. ``weights``
    (6,) weigh the twist's rows for when the arm cannot do all of it (a joint blocked): a low
    weight gives that component up first (with every joint free a 6-DoF arm does it all)."""
    Rt = R_WG.T
    J_G = np.vstack([Rt @ J_W[:3], Rt @ J_W[3:]])
    tw = np.asarray(twist_G, dtype=np.float64)
    if weights is not None:
        J_G = weights[:, None] * J_G
        tw = weights * tw
    if blocked is not None and blocked.any():
        J_G = J_G * (~blocked)[None, :]
    JJt = J_G @ J_G.T
    return J_G.T @ np.linalg.solve(JJt + damping * np.eye(6), tw)


def limit_aware_rates(
    twist_G: F64,
    R_WG: F64,
    J_W: F64,
    q: F64,
    q_min: F64,
    q_max: F64,
    margin: float = 0.08,
    damping: float = 1e-3,
    weights: F64 | None = None,
) -> F64:
    """:func:`joint_rates` that leaves out joints within ``margin`` of a limit and driven
    towards it (so the safety layer never has to brake the servo's motion away), twice."""
    blocked = np.zeros(len(q), dtype=bool)
    qd = joint_rates(twist_G, R_WG, J_W, damping, weights=weights)
    for _ in range(2):
        hit = ((q > q_max - margin) & (qd > 0)) | ((q < q_min + margin) & (qd < 0))
        if not (hit & ~blocked).any():
            break
        blocked |= hit
        qd = joint_rates(twist_G, R_WG, J_W, damping, blocked, weights)
    return qd
