"""Inverse kinematics of the hand frame by damped least squares (for initial postures and for
the IK-assisted term of seed 001 eq. 13)."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.errors import ModelError
from vergence.sim.world import SimWorld
from vergence.spatial import quat_error

F64 = NDArray[np.float64]


def solve_hand_ik(
    world: SimWorld,
    T_target: F64,
    q_init: F64,
    *,
    q_rest: F64 | None = None,
    iters: int = 200,
    tol: float = 1e-6,
    damping: float = 1e-3,
    fix_q1: bool = False,
) -> F64:
    """Arm joints q1..q7 that put Σ_E at ``T_target`` (head joints kept as in ``q_init``).

    Works on a scratch copy of the world's data. ``q_rest`` biases the redundant direction
    (null-space step). ``fix_q1`` holds q1 (seed 001 Sect. 3.1 sets q1 = 0). Raises
    :class:`ModelError` if the pose is not reached.
    """
    m = world.model
    d = mujoco.MjData(m)
    q = np.asarray(q_init, dtype=np.float64).copy()
    rest = q[:7].copy() if q_rest is None else np.asarray(q_rest, dtype=np.float64)[:7]
    lo, hi = world.joint_range[:7, 0], world.joint_range[:7, 1]
    jacp = np.zeros((3, m.nv))
    jacr = np.zeros((3, m.nv))
    cols = world.dadr[:7]
    err = np.inf
    for _ in range(iters):
        d.qpos[world.qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        p = d.site_xpos[world.hand_site]
        R = d.site_xmat[world.hand_site].reshape(3, 3)
        e = np.concatenate([T_target[:3, 3] - p, 2.0 * R @ quat_error(R, T_target[:3, :3])])
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        mujoco.mj_jacSite(m, d, jacp, jacr, world.hand_site)
        J = np.vstack([jacp[:, cols], jacr[:, cols]])
        if fix_q1:
            J[:, 0] = 0.0
        JJt = J @ J.T + damping * np.eye(6)
        Jp = J.T @ np.linalg.solve(JJt, np.eye(6))
        dq = Jp @ e
        if err > 1e-2:  # bias the redundancy only while far; then converge exactly
            dq += 0.1 * (np.eye(7) - Jp @ J) @ (rest - q[:7])
        if fix_q1:
            dq[0] = 0.0
        q[:7] = np.clip(q[:7] + dq, lo + 1e-3, hi - 1e-3)
    if err > 1e-4:
        raise ModelError(
            f"inverse kinematics did not reach the hand pose (residual {err:.3g}); the pose "
            f"{np.round(T_target[:3, 3], 3)} m may be out of the PA-10's reach or limits"
        )
    return q
