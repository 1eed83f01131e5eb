"""The closed loop and its clock.

One control tick = one physics step (1 kHz by default). Every ``1/frame_rate`` s the two
cameras expose a frame; the tracker's estimate from frame k reaches the controllers at frame
k + ``tracker.latency_frames`` (default 1: one frame of latency, as an image processed during
the next 33 ms would). The loop is
lockstep and deterministic for a given config and seed; ``run.realtime`` paces it to the
wall clock instead.

Data flow (one way): Scene → StereoFrame → PoseTracker → PoseEstimate → HandPBVS (outer) +
EyeVergence (inner) → SafetyLayer → joint servo → τ → Scene; the recorder taps each stage
and keeps the truth apart from what the tracker sees.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vergence.config import RunConfig, config_to_toml
from vergence.control.eye import EyeGains, EyeVergence
from vergence.control.hand import HandGains, HandPBVS
from vergence.control.safety import SafetyLayer
from vergence.control.servo import ComputedTorqueServo, VelocityPIServo
from vergence.errors import ConfigError, ModelError
from vergence.marker import DEFAULT_MARKER
from vergence.record import RunWriter
from vergence.robots.limits import JointLimits
from vergence.sim.ik import solve_hand_ik
from vergence.sim.motion import R_SEED, TargetMotion, pose_from_vector
from vergence.sim.render import StereoRenderer
from vergence.sim.scene import Distractor, SceneSpec
from vergence.sim.world import SimWorld
from vergence.spatial import R_to_quat, inv_T, make_T, transform_points
from vergence.vision.camera import CameraIntrinsics
from vergence.vision.frame import StereoFrame
from vergence.vision.oracle import OracleTracker
from vergence.vision.tracker import PoseEstimate, PoseTracker

F64 = NDArray[np.float64]
NAN7 = np.full(7, np.nan)

#: A sensible start posture of the arm for the seeds' hand pose (elbow up, q1 = 0).
Q_START_GUESS = np.array([0.0, -0.25, 0.0, -2.0, 0.0, 0.7, np.pi / 2, 0.0, 0.0, 0.0])


def pose7(T: F64) -> F64:
    return np.concatenate([T[:3, 3], R_to_quat(T[:3, :3])])


@dataclass
class Timing:
    physics: float = 0.0
    render: float = 0.0
    tracker: float = 0.0
    control: float = 0.0
    record: float = 0.0
    wall: float = 0.0
    sim: float = 0.0

    @property
    def realtime_factor(self) -> float:
        return self.sim / self.wall if self.wall > 0 else float("nan")


@dataclass
class RunResult:
    path: Path | None
    timing: Timing
    clamps: dict[str, Any]
    frames: int
    stop_reason: str = "finished"
    final_hand_error: F64 = field(default_factory=lambda: np.full(2, np.nan))


def load_path(path: str) -> tuple[F64, F64]:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"target.path_file {p} not found")
    try:
        a = np.loadtxt(p, delimiter=",", comments="#", ndmin=2)
    except ValueError as exc:
        raise ConfigError(f"target.path_file {p}: expected CSV rows t,x,y,z ({exc})") from None
    if a.shape[1] != 4:
        raise ConfigError(f"target.path_file {p}: expected 4 columns t,x,y,z, got {a.shape[1]}")
    return a[:, 0], a[:, 1:]


class ClosedLoop:
    """Everything one run needs, built from a :class:`RunConfig`."""

    def __init__(self, cfg: RunConfig, tracker: PoseTracker | None = None) -> None:
        self.cfg = cfg
        sc = cfg.scene
        intr = CameraIntrinsics.from_fov(sc.width, sc.height, sc.hfov_deg)
        spec = SceneSpec(
            camera_half_baseline=sc.camera_half_baseline,
            intrinsics=intr,
            floor=sc.floor,
            antialias_samples=sc.antialias_samples,
            distractors=tuple(Distractor(tuple(d[:3]), (0.04, 0.04, 0.04), tuple(d[3:]))  # type: ignore[arg-type]
                              for d in sc.distractors),
        )
        self.world = SimWorld(spec)
        self.limits = JointLimits.from_model(self.world.model)
        self.safety = SafetyLayer(self.limits)
        tg = cfg.target
        path_t = path_xyz = None
        if tg.trajectory == "path":
            if not tg.path_file:
                raise ConfigError("target.trajectory = 'path' needs target.path_file")
            path_t, path_xyz = load_path(tg.path_file)
        self.motion = TargetMotion(
            T0=make_T(R_SEED, tg.initial_position), kind=tg.trajectory, amplitude=tg.amplitude,
            omega=tg.omega, sign=float(tg.sign), path_t=path_t, path_xyz=path_xyz,
            hide=tg.hide,
        )
        self.T_Ed_M = pose_from_vector(cfg.control.desired_relation)
        # start posture: the seeds' hand pose, head at zero, at rest
        T_E0 = make_T(R_SEED, cfg.robot.initial_hand_pose)
        q0 = solve_hand_ik(self.world, T_E0, Q_START_GUESS, q_rest=Q_START_GUESS)
        self.world.set_q(q0)
        self.world.set_target(self.motion.pose(0.0))
        self.world.forward()
        c = cfg.control
        self.hand = HandPBVS(self.T_Ed_M, HandGains(c.kp_pos, c.kv_pos, c.kp_ori, c.kv_ori,
                                                    k_ik=c.k_ik), ik=self._ik)
        self.eye = EyeVergence(sc.camera_half_baseline, EyeGains(c.eye_kp, c.eye_kd, c.eye_qd_max),
                               fixed=cfg.robot.head == "fixed")
        M = self.world.mass_matrix()
        dt = self.world.dt
        if cfg.robot.servo == "velocity_pi":
            self.servo: VelocityPIServo | ComputedTorqueServo = VelocityPIServo(
                np.diag(M), self.world.bias_forces(), dt)
        else:
            self.servo = ComputedTorqueServo(self.world.damping, dt)
        self.tracker = tracker if tracker is not None else self._make_tracker()
        self.tracker.reset(cfg.run.seed)
        needs_images = self.tracker.name != "oracle"
        self.renderer = StereoRenderer(self.world) if (cfg.run.render or needs_images) else None
        self.marker_pts = DEFAULT_MARKER.centers()

    def _ik(self, T_W_Ed: F64, q: F64) -> F64 | None:
        """q_Ed = f⁻¹(W ψ_d) of seed 001 eq. 11, resolved near the current posture (seed 001
        holds q1 = 0 in its longitudinal runs; here q1 stays free so lateral targets work)."""
        try:
            return solve_hand_ik(self.world, T_W_Ed, q, q_rest=q, iters=60)
        except ModelError:
            return None

    def _make_tracker(self) -> PoseTracker:
        tc = self.cfg.tracker
        if tc.kind == "oracle":
            return OracleTracker(self.motion.pose, tc.oracle_pos_noise, tc.oracle_ori_noise,
                                 seed=self.cfg.run.seed, marker_points=DEFAULT_MARKER.centers())
        from vergence.vision.factory import make_tracker

        return make_tracker(self.cfg)

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()

    # --- one run ---------------------------------------------------------------------
    def run(
        self,
        out: str | Path | None,
        progress: Callable[[float], None] | None = None,
    ) -> RunResult:
        cfg, w = self.cfg, self.world
        timing = Timing()
        n_ticks = round(cfg.run.duration / w.dt)
        frame_period = 1.0 / cfg.run.frame_rate
        next_frame = 0.0
        pending: deque[tuple[PoseEstimate, F64]] = deque()
        latency = cfg.tracker.latency_frames
        current = PoseEstimate.invalid(0.0)
        current_world = NAN7
        frames = 0
        writer = RunWriter(out, config_to_toml(cfg), cfg.run.seed) if out is not None else None
        every = cfg.record.every
        last_frame: StereoFrame | None = None
        last_est, last_T_M = current, self.motion.pose(0.0)
        wall0 = time.perf_counter()
        recorded_clamps = 0
        snaps = sorted(cfg.record.snapshots)
        n_snap = 0
        reason = "finished"
        try:
            for k in range(n_ticks):
                t = w.t
                T_M = self.motion.pose(t)
                w.set_target(T_M)
                if t >= next_frame - 1e-9:
                    next_frame += frame_period
                    w.forward()
                    st = w.state()
                    # 1) expose a new frame and run the tracker on it
                    t0 = time.perf_counter()
                    if self.renderer is not None:
                        frame = self.renderer.capture()
                    else:
                        empty = np.zeros((0, 0, 3), np.uint8)
                        frame = StereoFrame(t, empty, empty, w.stereo_rig(), frames)
                    t1 = time.perf_counter()
                    est = self.tracker.update(frame)
                    t2 = time.perf_counter()
                    timing.render += t1 - t0
                    timing.tracker += t2 - t1
                    pending.append((est, frame.rig.T_world_ref))
                    # 2) deliver the estimate of `latency_frames` frames ago to the controllers
                    if len(pending) > latency:
                        current, T_w_ref = pending.popleft()
                        ok = current.valid and current.fitness >= cfg.control.fitness_threshold
                        T_ref_M = current.T_ref_target if ok else None
                        self.hand.set_estimate(current.t, ok, T_w_ref, T_ref_M, st.q)
                        self.eye.update(t, ok, current.position if ok else None, st.q[7:], st.qd[7:])
                        current_world = pose7(T_w_ref @ current.T_ref_target) if ok else NAN7
                    else:
                        self.eye.update(t, False, None, st.q[7:], st.qd[7:])
                    if writer is not None:
                        T_wr = frame.rig.T_world_ref
                        est_ref = pose7(est.T_ref_target) if est.valid else NAN7
                        writer.frame(t=t, est=pose7(T_wr @ est.T_ref_target) if est.valid else NAN7,
                                     est_ref=est_ref, true=pose7(T_M), fitness=est.fitness,
                                     valid=float(est.valid), track_s=t2 - t1)
                        if cfg.record.all_frames and frame.left.size:
                            rg = frame.rig
                            writer.stereo(frame.left, frame.right, {
                                "K": rg.left.K, "t": t,
                                "T_world_left": rg.T_world_ref @ rg.T_ref_left,
                                "T_world_right": rg.T_world_ref @ rg.T_ref_right})
                        while snaps and t >= snaps[0] - 1e-9 and frame.left.size:
                            self._save_images(writer, f"snap{n_snap}", frame, est, T_M)
                            snaps.pop(0)
                            n_snap += 1
                        if frames == 0 and cfg.record.save_frames and frame.left.size:
                            self._save_images(writer, "first", frame, est, T_M)
                    last_frame, last_est, last_T_M = frame, est, T_M
                    frames += 1
                    if progress is not None:
                        progress(t)
                    if cfg.run.realtime:
                        lag = t - (time.perf_counter() - wall0)
                        if lag > 0:
                            time.sleep(lag)
                # --- control tick --------------------------------------------------------
                t3 = time.perf_counter()
                st = w.state()
                T_W_E = w.hand_pose()
                J = w.hand_jacobian()
                qd_d = np.concatenate([self.hand.command(T_W_E, J, st.q, st.qd), self.eye.command()])
                qd_cmd = self.safety.velocity(qd_d, st.q)
                if isinstance(self.servo, VelocityPIServo):
                    tau = self.servo.torque(qd_cmd, st.qd, self.limits.tau_max)
                else:
                    tau = self.servo.torque(qd_cmd, st.qd, w.mass_matrix(), w.bias_forces())
                tau = self.safety.torque(tau)
                t4 = time.perf_counter()
                if writer is not None and k % every == 0:
                    clamped = self.safety.total - recorded_clamps
                    recorded_clamps = self.safety.total
                    self._record(writer, t, st.q, st.qd, tau, qd_cmd, T_W_E, T_M, current,
                                 current_world, float(clamped))
                t5 = time.perf_counter()
                w.step(tau)
                t6 = time.perf_counter()
                timing.control += t4 - t3
                timing.record += t5 - t4
                timing.physics += t6 - t5
        except KeyboardInterrupt:
            reason = "interrupted (Ctrl-C)"
            raise
        except BaseException as exc:
            reason = f"error: {type(exc).__name__}: {exc}"
            raise
        finally:
            timing.wall = time.perf_counter() - wall0
            timing.sim = w.t
            clamps = self.safety.counts()
            if writer is not None:
                writer.set_attrs(
                    clamps_speed=clamps["speed"], clamps_position=clamps["position"],
                    clamps_torque=clamps["torque"], nonfinite_commands=clamps["nonfinite"],
                    wall_s=timing.wall, sim_s=timing.sim,
                )
                if last_frame is not None and cfg.record.save_frames and last_frame.left.size:
                    self._save_images(writer, "last", last_frame, last_est, last_T_M)
                writer.close(reason == "finished", reason)
        err = np.full(2, np.nan)
        if self.hand.T_W_Ed is not None:
            e_p, e_o = self.hand.error(w.hand_pose())
            err = np.array([np.linalg.norm(e_p), 2 * np.arcsin(min(1.0, float(np.linalg.norm(e_o))))])
        return RunResult(Path(out) if out else None, timing, clamps, frames, reason, err)

    @staticmethod
    def _save_images(writer: RunWriter, which: str, frame: StereoFrame, est: PoseEstimate,
                     T_M: F64) -> None:
        rig = frame.rig
        est_w = pose7(rig.T_world_ref @ est.T_ref_target) if est.valid else NAN7
        for side, img, cam, T_rc in (("left", frame.left, rig.left, rig.T_ref_left),
                                     ("right", frame.right, rig.right, rig.T_ref_right)):
            writer.image(f"{which}_{side}", img, K=cam.K, T_world_cam=rig.T_world_ref @ T_rc,
                         T_world_ref=rig.T_world_ref, t=frame.t, est=est_w, true=pose7(T_M),
                         est_ref=pose7(est.T_ref_target) if est.valid else NAN7,
                         fitness=est.fitness, valid=est.valid)

    def _record(self, writer: RunWriter, t: float, q: F64, qd: F64, tau: F64, qd_cmd: F64,
                T_W_E: F64, T_M: F64, est: PoseEstimate, est_world: F64, clamped: float) -> None:
        w = self.world
        T_Ed = self.hand.T_W_Ed
        pts_w = transform_points(T_M, self.marker_pts)
        normal = T_W_E[:3, 2]
        gaze, in_cam = {}, {}
        seen = True
        intr = w.spec.intrinsics
        for side in ("right", "left"):
            T_wc = w.camera_pose(side)
            c, d = T_wc[:3, 3], T_wc[:3, 2]
            denom = float(d @ normal)
            s = float((T_M[:3, 3] - c) @ normal) / denom if abs(denom) > 1e-9 else np.nan
            gaze[side] = c + s * d
            T_cw = inv_T(T_wc)
            in_cam[side] = T_cw[:3, :3] @ T_M[:3, 3] + T_cw[:3, 3]
            uv = intr.project(transform_points(T_cw, pts_w))
            seen = seen and bool(intr.in_image(uv).all())
        writer.tick(
            t=t, q=q, qd=qd, tau=tau, qd_cmd=qd_cmd, hand=pose7(T_W_E),
            hand_desired=pose7(T_Ed) if T_Ed is not None else NAN7,
            target_true=pose7(T_M), target_est=est_world,
            fitness=est.fitness, valid=float(est.valid and np.isfinite(est_world).all()),
            gaze_right=gaze["right"], gaze_left=gaze["left"], target_in_right=in_cam["right"],
            target_in_left=in_cam["left"], in_view=float(seen),
            clamps=clamped,
        )


def run_config(cfg: RunConfig, out: str | Path | None,
               progress: Callable[[float], None] | None = None,
               tracker: PoseTracker | None = None) -> RunResult:
    loop = ClosedLoop(cfg, tracker)
    try:
        return loop.run(out, progress)
    finally:
        loop.close()
