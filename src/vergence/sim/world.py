"""The physics world: MuJoCo model + data with named access to joints, sites, cameras, target.

Joint arrays follow the robot model's layout (:class:`~vergence.robots.joints.JointLayout`):
one entry per joint, groups one after the other. Nothing here knows which robot it is.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.errors import ModelError
from vergence.robots.protocols import JointState
from vergence.sim.scene import TARGET_BODY, SceneSpec, build_model, joint_actuators, resolve_robot
from vergence.spatial import R_to_quat, make_T
from vergence.vision.camera import StereoRig

F64 = NDArray[np.float64]

_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])

#: MuJoCo camera frame (x right, y up, looking along -z) to OpenCV (x right, y down, z forward).
MJ_TO_CV = np.diag([1.0, -1.0, -1.0])

#: Kept for callers of the first API; the state of the robot's joints at time ``t``.
RobotState = JointState


class SimWorld:
    """MuJoCo physics of one system's robot + target scene."""

    def __init__(self, spec: SceneSpec | None = None) -> None:
        self.spec = spec or SceneSpec()
        self.robot = resolve_robot(self.spec.robot)
        self.layout = self.robot.layout
        self.model = build_model(self.spec)
        self.data = mujoco.MjData(self.model)
        m = self.model
        names = self.layout.names
        try:
            jids = [m.joint(n).id for n in names]
            self.ee_site = m.site(self.robot.end_effector).id
            self.ref_site = m.site(self.robot.reference).id
            left, right = self.robot.cameras
            self.cam_ids = {"left": m.camera(left).id, "right": m.camera(right).id}
        except KeyError as exc:  # pragma: no cover - model file broken
            raise ModelError(f"robot model {self.robot.asset} lacks {exc}") from exc
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self.dadr = np.array([m.jnt_dofadr[j] for j in jids])
        self.act_ids = np.array(joint_actuators(m, names))
        self.joint_range = np.array([m.jnt_range[j] for j in jids])
        self.damping = np.array([m.dof_damping[d] for d in self.dadr])
        self.frictionloss = np.array([m.dof_frictionloss[d] for d in self.dadr])
        self.ee_cols = self.dadr[self.layout.slice(self.robot.end_effector_group)]
        self.target_mocap = int(m.body(TARGET_BODY).mocapid[0])
        self._jac = np.zeros((6, m.nv))
        self._jacp, self._jacr = self._jac[:3], self._jac[3:]
        self._M = np.zeros((m.nv, m.nv))
        self._target_R: tuple[bytes, F64] | None = None
        mujoco.mj_forward(m, self.data)

    # --- state -------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return float(self.data.time)

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    def state(self) -> JointState:
        d = self.data
        # indexing with the address arrays already copies (no second .copy())
        return JointState(float(d.time), d.qpos[self.qadr], d.qvel[self.dadr])

    def set_q(self, q: F64, qd: F64 | None = None) -> None:
        self.data.qpos[self.qadr] = q
        self.data.qvel[self.dadr] = 0.0 if qd is None else qd
        mujoco.mj_forward(self.model, self.data)

    def step(self, tau: F64) -> None:
        """Apply joint torques (already clamped by the safety layer) for one physics step.

        MuJoCo's split step: ``mj_step2`` (actuation, acceleration, integration) on the
        position/velocity stage computed for the current state, then ``mj_step1`` for the new
        state. A plain ``mj_step`` computes kinematics *before* integrating, so between frames
        the site poses and Jacobians the controllers read would be one physics step old; with
        the split they always belong to the measured ``q``, ``q̇`` (the same cost: each stage
        runs once per step).
        """
        self.data.ctrl[self.act_ids] = tau
        mujoco.mj_step2(self.model, self.data)
        mujoco.mj_step1(self.model, self.data)

    # --- kinematics --------------------------------------------------------------------
    def site_pose(self, site: int | str, data: mujoco.MjData | None = None) -> F64:
        """``W T_site`` of a site (id or name), from ``data`` (default: this world's)."""
        sid = site if isinstance(site, int) else self.model.site(site).id
        d = self.data if data is None else data
        T = np.empty((4, 4))  # = make_T(xmat, xpos), without its checks (a few µs a tick)
        T[:3, :3] = d.site_xmat[sid].reshape(3, 3)
        T[:3, 3] = d.site_xpos[sid]
        T[3] = _LAST_ROW
        return T

    def site_jacobian(self, site: int | str, cols: NDArray[np.int_] | None = None) -> F64:
        """(6, n) geometric Jacobian of a site (linear; angular, world frame) over the dofs
        ``cols`` (default: every joint of the layout)."""
        sid = site if isinstance(site, int) else self.model.site(site).id
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, sid)
        c = self.dadr if cols is None else cols
        return self._jac[:, c]  # rows 0-2: _jacp, 3-5: _jacr (views of one buffer)

    def hand_pose(self) -> F64:
        """``W T_E``: the end-effector frame Σ_E (the seeds' hand) in the world."""
        return self.site_pose(self.ee_site)

    def hand_jacobian(self) -> F64:
        """(6, n) geometric Jacobian of Σ_E over the joints of the end-effector's group."""
        return self.site_jacobian(self.ee_site, self.ee_cols)

    def camera_pose(self, side: str, data: mujoco.MjData | None = None) -> F64:
        """``W T_C`` of one camera in the OpenCV convention, from ``data`` (default: this
        world's)."""
        cid = self.cam_ids[side]
        d = self.data if data is None else data
        return make_T(d.cam_xmat[cid].reshape(3, 3) @ MJ_TO_CV, d.cam_xpos[cid])

    def stereo_rig(self) -> StereoRig:
        """The rig at this instant, with the robot model's reference site as reference frame."""
        T_wr = self.site_pose(self.ref_site)
        T_rw = np.linalg.inv(T_wr)
        intr = self.spec.intrinsics
        return StereoRig(
            left=intr,
            right=intr,
            T_ref_left=T_rw @ self.camera_pose("left"),
            T_ref_right=T_rw @ self.camera_pose("right"),
            T_world_ref=T_wr,
        )

    # --- dynamics ----------------------------------------------------------------------
    def mass_matrix(self) -> F64:
        """Joint-space inertia M(q) over the layout's joints (armature included)."""
        mujoco.mj_fullM(self.model, self.data, self._M)
        return self._M[np.ix_(self.dadr, self.dadr)].copy()

    def bias_forces(self) -> F64:
        """h(q, q̇) + g(q): Coriolis, centrifugal and gravity torques (seed 002 eq. 1)."""
        return self.data.qfrc_bias[self.dadr].copy()

    # --- target ------------------------------------------------------------------------
    def set_target(self, T_world_target: F64) -> None:
        self.data.mocap_pos[self.target_mocap] = T_world_target[:3, 3]
        R = T_world_target[:3, :3]
        key = R.tobytes()  # the same bytes: the same rotation (cheaper than np.array_equal)
        last = self._target_R
        if last is None or key != last[0]:  # most motions only translate
            last = self._target_R = (key, R_to_quat(R))
        self.data.mocap_quat[self.target_mocap] = last[1]

    def target_pose(self) -> F64:
        d = self.data
        bid = self.model.body(TARGET_BODY).id
        return make_T(d.xmat[bid].reshape(3, 3), d.xpos[bid])

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)
