"""The recorder: taps every stage of the closed loop into a run file (:mod:`vergence.record`).

Per vision frame it stores the tracker's output beside the true target pose (and images when
asked); per recorded control tick the joint state and command, the end-effector and its
desired pose, the estimate in use, and truth-only quantities for analysis: where each
camera's optical axis points (gaze points), the target in each camera frame, whether the
target is in both views. Truth is kept apart from what the tracker saw and never flows back.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vergence.config import RecordSection
from vergence.control import kernels
from vergence.record import RunWriter
from vergence.robots.protocols import JointCommand, JointState
from vergence.spatial import R_to_quat, inv_T, transform_points
from vergence.vision.frame import StereoFrame
from vergence.vision.tracker import PoseEstimate

if TYPE_CHECKING:
    from vergence.systems.base import System

F64 = NDArray[np.float64]
NAN7 = np.full(7, np.nan)


def pose7(T: F64) -> F64:
    """``[x, y, z, qw, qx, qy, qz]`` of a 4x4 pose."""
    return np.concatenate([T[:3, 3], R_to_quat(T[:3, :3])])


def truth7(T_M: F64) -> F64:
    """The true target pose as a 7-vector, NaN where the scene knows no truth."""
    return pose7(T_M) if np.isfinite(T_M).all() else NAN7


def est_world(est: PoseEstimate, T_world_ref: F64) -> F64:
    """The estimate as a world pose 7-vector (NaN if invalid)."""
    return pose7(T_world_ref @ est.T_ref_target) if est.valid else NAN7


def truth_geometry(T_M: F64, points: F64, T_ref: F64, T_wc_right: F64, T_wc_left: F64,
                   intr_right: Any, intr_left: Any) -> tuple[F64, F64, F64, F64, bool]:
    """The recorder's truth of one tick in NumPy: gaze points right, left (where each optical
    axis meets the plane through the target normal to the reference's z axis, seed 002
    eq. 50-52), the target origin in the right and left camera frames, and whether every
    model point is inside both images. The reference of the compiled
    :func:`vergence.control.kernels.record_truth`."""
    pts_w = transform_points(T_M, points)
    normal = T_ref[:3, 2]
    out: list[F64] = []
    seen = True
    for T_wc, intr in ((T_wc_right, intr_right), (T_wc_left, intr_left)):
        c, d = T_wc[:3, 3], T_wc[:3, 2]
        denom = float(d @ normal)
        s = float((T_M[:3, 3] - c) @ normal) / denom if abs(denom) > 1e-9 else np.nan
        T_cw = inv_T(T_wc)
        out += [c + s * d, T_cw[:3, :3] @ T_M[:3, 3] + T_cw[:3, 3]]
        uv = intr.project(transform_points(T_cw, pts_w))
        seen = seen and bool(intr.in_image(uv).all())
    return out[0], out[2], out[1], out[3], seen


def _all_c64(*arrays: F64) -> bool:
    return all(a.dtype == np.float64 and a.shape == (4, 4) and a.flags.c_contiguous
               for a in arrays)


def _cam_params(intr: Any) -> F64:
    """What :func:`vergence.control.kernels.record_truth` needs of a camera's intrinsics."""
    lens = tuple(float(v) for v in intr.dist5)
    return np.array([intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height, *lens,
                     1.0 if any(intr.dist) else 0.0], dtype=np.float64)


class Recorder:
    """Writes one run of ``system`` to ``path`` (see :mod:`vergence.record` for the schema)."""

    def __init__(self, path: str | Path, system: System, rec: RecordSection, config_toml: str,
                 seed: int) -> None:
        lay = system.robot.layout
        self.writer = RunWriter(path, config_toml, seed, system=system.name, joints=lay.names,
                                groups=lay.as_dict(), labels=lay.labels())
        self.system = system
        self.rec = rec
        self.snaps = sorted(rec.snapshots)
        self.n_snap = 0
        self._clamps_seen = 0
        self.last: tuple[StereoFrame, PoseEstimate, F64] | None = None
        # the compiled truth of :meth:`tick` (same floats): model points and lens per camera
        pts = np.asarray(system.target_points, dtype=np.float64)
        self._points = pts if pts.ndim == 2 and pts.shape[1:] == (3,) else None
        self._cams = tuple(_cam_params(i) for i in (system.intrinsics[1], system.intrinsics[0]))
        self._fast = (kernels.AVAILABLE and self._points is not None
                      and self._points.flags.c_contiguous and len(self._points) > 0)

    # --- per frame ---------------------------------------------------------------------
    def frame(self, index: int, frame: StereoFrame, est: PoseEstimate, T_M: F64, track_s: float) -> None:
        w, rec = self.writer, self.rec
        t = frame.t
        T_wr = frame.rig.T_world_ref
        w.frame(t=t, est=est_world(est, T_wr), est_ref=pose7(est.T_ref_target) if est.valid else NAN7,
                true=truth7(T_M), fitness=est.fitness, valid=float(est.valid), track_s=track_s,
                reason=getattr(est, "reason", ""))
        if frame.left.size:
            if rec.all_frames:
                rg = frame.rig
                w.stereo(frame.left, frame.right, {
                    "K": rg.left.K, "t": t,
                    "T_world_left": rg.T_world_ref @ rg.T_ref_left,
                    "T_world_right": rg.T_world_ref @ rg.T_ref_right})
            while self.snaps and t >= self.snaps[0] - 1e-9:
                self.images(f"snap{self.n_snap}", frame, est, T_M)
                self.snaps.pop(0)
                self.n_snap += 1
            if index == 0 and rec.save_frames:
                self.images("first", frame, est, T_M)
        self.last = (frame, est, T_M)

    def images(self, which: str, frame: StereoFrame, est: PoseEstimate, T_M: F64) -> None:
        """Both images of ``frame`` as ``images/<which>_left|right`` with the rig and poses."""
        rig = frame.rig
        e_w = est_world(est, rig.T_world_ref)
        for side, img, cam, T_rc in (("left", frame.left, rig.left, rig.T_ref_left),
                                     ("right", frame.right, rig.right, rig.T_ref_right)):
            self.writer.image(f"{which}_{side}", img, K=cam.K, T_world_cam=rig.T_world_ref @ T_rc,
                              T_world_ref=rig.T_world_ref, t=frame.t, est=e_w, true=truth7(T_M),
                              est_ref=pose7(est.T_ref_target) if est.valid else NAN7,
                              fitness=est.fitness, valid=est.valid)

    # --- per recorded tick -------------------------------------------------------------
    def tick(self, st: JointState, cmd: JointCommand, tau: F64, T_M: F64, est: PoseEstimate,
             est_w: F64) -> None:
        sy = self.system
        robot = sy.robot
        T_W_E = robot.pose(sy.end_effector)
        T_ref = T_W_E if sy.reference == sy.end_effector else robot.pose(sy.reference)
        T_Ed = sy.controller.desired_pose()
        if self._fast:
            T_wr, T_wl = robot.camera_pose("right"), robot.camera_pose("left")
            if _all_c64(T_M, T_W_E, T_ref, T_wr, T_wl) and np.isfinite(T_M).all():
                v = np.empty(13 + 7 + 7 + 7)  # one buffer per row: the writer keeps its views
                kernels.record_truth(T_M, self._points, T_ref[:3, 2], T_wr, T_wl, self._cams[0],
                                     self._cams[1], v)
                ok = kernels.pose7_into(T_W_E, v[13:20]) and kernels.pose7_into(T_M, v[20:27])
                if T_Ed is not None and not (_all_c64(T_Ed) and kernels.pose7_into(T_Ed, v[27:])):
                    ok = False
                if ok:  # (else a rotation without a quaternion: NumPy's code raises below)
                    self._write(st, cmd, tau, est, est_w, v[13:20],
                                v[27:] if T_Ed is not None else NAN7, v[20:27],
                                v[0:3], v[3:6], v[6:9], v[9:12], float(v[12]))
                    return
        self._tick_numpy(T_M, T_W_E, T_ref, T_Ed, st, cmd, tau, est, est_w)

    def _write(self, st: JointState, cmd: JointCommand, tau: F64, est: PoseEstimate, est_w: F64,
               hand: F64, hand_desired: F64, true: F64, gaze_right: F64, gaze_left: F64,
               in_right: F64, in_left: F64, seen: float) -> None:
        total = self.system.safety.total
        clamped, self._clamps_seen = total - self._clamps_seen, total
        self.writer.tick(
            t=st.t, q=st.q, qd=st.qd, tau=tau, qd_cmd=cmd.qd, hand=hand,
            hand_desired=hand_desired, target_true=true, target_est=est_w,
            fitness=est.fitness, valid=float(est.valid and np.isfinite(est_w).all()),
            gaze_right=gaze_right, gaze_left=gaze_left, target_in_right=in_right,
            target_in_left=in_left, in_view=seen if np.isfinite(true[0]) else np.nan,
            clamps=float(clamped),
        )

    def _tick_numpy(self, T_M: F64, T_W_E: F64, T_ref: F64, T_Ed: F64 | None, st: JointState,
                    cmd: JointCommand, tau: F64, est: PoseEstimate, est_w: F64) -> None:
        """:meth:`tick` in NumPy (the reference of the compiled truth)."""
        sy, robot = self.system, self.system.robot
        g_r, g_l, c_r, c_l, seen = truth_geometry(
            T_M, sy.target_points, T_ref, robot.camera_pose("right"), robot.camera_pose("left"),
            sy.intrinsics[1], sy.intrinsics[0])
        self._write(st, cmd, tau, est, est_w, pose7(T_W_E),
                    pose7(T_Ed) if T_Ed is not None else NAN7, truth7(T_M), g_r, g_l, c_r, c_l,
                    float(seen))

    # --- end ---------------------------------------------------------------------------
    def close(self, complete: bool, reason: str, **attrs: Any) -> None:
        """Final attributes (clamp totals, timing), the last images, then close the file."""
        w = self.writer
        if w.f.id.valid:
            w.set_attrs(**attrs)
            if self.last is not None and self.rec.save_frames and self.last[0].left.size:
                self.images("last", *self.last)
        w.close(complete, reason)
