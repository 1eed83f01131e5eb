"""The physics world: MuJoCo model + data with named access to joints, hand, cameras, target.

Joint order everywhere in vergence: q1..q7 (PA-10), q8 (tilt), q9 (right pan), q10 (left pan).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.errors import ModelError
from vergence.sim.scene import ALL_JOINTS, SceneSpec, build_model
from vergence.spatial import R_to_quat, make_T
from vergence.vision.camera import StereoRig

F64 = NDArray[np.float64]

#: MuJoCo camera frame (x right, y up, looking along -z) to OpenCV (x right, y down, z forward).
MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class RobotState:
    """Measured joint state of the 10 joints at time ``t``."""

    t: float
    q: F64
    qd: F64


class SimWorld:
    """MuJoCo physics of the PA-10 + head + target scene."""

    def __init__(self, spec: SceneSpec | None = None) -> None:
        self.spec = spec or SceneSpec()
        self.model = build_model(self.spec)
        self.data = mujoco.MjData(self.model)
        m = self.model
        try:
            jids = [m.joint(n).id for n in ALL_JOINTS]
        except KeyError as exc:  # pragma: no cover - model file broken
            raise ModelError(f"robot model lacks joint {exc}; check assets/pa10_head.xml") from exc
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self.dadr = np.array([m.jnt_dofadr[j] for j in jids])
        self.joint_range = np.array([m.jnt_range[j] for j in jids])
        self.damping = np.array([m.dof_damping[d] for d in self.dadr])
        self.frictionloss = np.array([m.dof_frictionloss[d] for d in self.dadr])
        self.hand_site = m.site("hand").id
        self.cam_ids = {"left": m.camera("cam_left").id, "right": m.camera("cam_right").id}
        self.target_mocap = int(m.body("target").mocapid[0])
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._M = np.zeros((m.nv, m.nv))
        mujoco.mj_forward(m, self.data)

    # --- state -------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return float(self.data.time)

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    def state(self) -> RobotState:
        d = self.data
        return RobotState(float(d.time), d.qpos[self.qadr].copy(), d.qvel[self.dadr].copy())

    def set_q(self, q: F64, qd: F64 | None = None) -> None:
        self.data.qpos[self.qadr] = q
        self.data.qvel[self.dadr] = 0.0 if qd is None else qd
        mujoco.mj_forward(self.model, self.data)

    def step(self, tau: F64) -> None:
        """Apply joint torques (already clamped by the safety layer) for one physics step."""
        self.data.ctrl[:] = tau
        mujoco.mj_step(self.model, self.data)

    # --- kinematics --------------------------------------------------------------------
    def hand_pose(self) -> F64:
        """``W T_E``: the hand frame Σ_E in the world."""
        d = self.data
        return make_T(d.site_xmat[self.hand_site].reshape(3, 3), d.site_xpos[self.hand_site])

    def hand_jacobian(self) -> F64:
        """(6, 7) geometric Jacobian of Σ_E (linear; angular, world frame) over q1..q7."""
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.hand_site)
        cols = self.dadr[:7]
        return np.vstack([self._jacp[:, cols], self._jacr[:, cols]])

    def camera_pose(self, side: str) -> F64:
        """``W T_C`` of one camera in the OpenCV convention."""
        cid = self.cam_ids[side]
        R = self.data.cam_xmat[cid].reshape(3, 3) @ MJ_TO_CV
        return make_T(R, self.data.cam_xpos[cid])

    def stereo_rig(self) -> StereoRig:
        """The rig at this instant, with the hand frame as reference frame."""
        T_we = self.hand_pose()
        T_ew = np.linalg.inv(T_we)
        intr = self.spec.intrinsics
        return StereoRig(
            left=intr,
            right=intr,
            T_ref_left=T_ew @ self.camera_pose("left"),
            T_ref_right=T_ew @ self.camera_pose("right"),
            T_world_ref=T_we,
        )

    # --- dynamics ----------------------------------------------------------------------
    def mass_matrix(self) -> F64:
        """Joint-space inertia M(q) (10x10, armature included)."""
        mujoco.mj_fullM(self.model, self.data, self._M)
        return self._M[np.ix_(self.dadr, self.dadr)].copy()

    def bias_forces(self) -> F64:
        """h(q, q̇) + g(q): Coriolis, centrifugal and gravity torques (seed 002 eq. 1)."""
        return self.data.qfrc_bias[self.dadr].copy()

    # --- target ------------------------------------------------------------------------
    def set_target(self, T_world_target: F64) -> None:
        self.data.mocap_pos[self.target_mocap] = T_world_target[:3, 3]
        self.data.mocap_quat[self.target_mocap] = R_to_quat(T_world_target[:3, :3])

    def target_pose(self) -> F64:
        d = self.data
        bid = self.model.body("target").id
        return make_T(d.xmat[bid].reshape(3, 3), d.xpos[bid])

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)
