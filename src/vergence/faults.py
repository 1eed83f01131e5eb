"""Fault injection on the closed loop: wrappers around the loop's protocols.

Each wrapper stands between the loop (:mod:`vergence.runner`) and one protocol of a
:class:`~vergence.systems.base.System` (:mod:`vergence.robots.protocols`) and, while a
:class:`Fault` is active (``t0 <= t < t1`` on the robot's clock), spoils what passes:

* :class:`FaultySource` (StereoSource): frames dropped (no pixels), late (latency spike: the
  frame exposed ``k`` periods earlier arrives now), noisy, one ball or the whole marker
  covered by a grey occluder, hue shifted, darker, the camera gone (no pixels for 1-3 s),
  images holding NaN/inf (float pixels), camera poses holding NaN/inf;
* :class:`FaultyScene` (Scene, simulation): the target stepped beyond the tracker's search
  range, or carried away from the arm's base so the arm stretches toward its singular,
  fully extended pose;
* :class:`MonitoredRobot` (Robot): joint readings holding NaN; and, whatever the fault, it
  checks every command the robot receives (after the safety layer) and every measured state
  against the joint limits, and counts non-finite commands that reach the robot.

Faults happen where a real rig has them (the camera, the scene, the sensors): the tracker,
controllers and safety layer run unchanged and never learn that a fault is injected. The
wrappers use the simulation's truth only to place an occluder over the marker, as a real
object in front of it would be. The study that runs the matrix is
:mod:`vergence.experiments.faults`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from vergence.marker import DEFAULT_MARKER, Marker3D
from vergence.robots.joints import JointLayout
from vergence.robots.limits import JointLimits
from vergence.robots.protocols import JointCommand, JointState, Robot, StereoSource
from vergence.spatial import inv_T, transform_points
from vergence.vision.camera import CameraIntrinsics, StereoRig
from vergence.vision.frame import StereoFrame

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]

#: Which wrapper injects each fault case.
SOURCE_CASES = (
    "frame_drop",
    "latency_spike",
    "image_noise",
    "occlusion_one",
    "occlusion_full",
    "hue_shift",
    "lighting",
    "disconnect",
    "nan_image",
    "nan_pose",
)
SCENE_CASES = ("beyond_range", "singular")
ROBOT_CASES = ("nan_joint_state",)
CASES = SOURCE_CASES + SCENE_CASES + ROBOT_CASES
#: Occluder radius as a multiple of the covered ball's projected radius.
OCCLUDER_SCALE = 1.6


@dataclass(frozen=True)
class Fault:
    """One fault: ``case`` (one of :data:`CASES`) at strength ``level`` (the case's unit, see
    :mod:`vergence.experiments.faults`), active for ``t0 <= t < t1`` (s, robot clock)."""

    case: str
    level: float
    t0: float
    t1: float
    seed: int = 0

    def __post_init__(self) -> None:
        if self.case not in CASES:
            raise ValueError(f"unknown fault case {self.case!r}; one of {', '.join(CASES)}")
        if not self.t0 < self.t1:
            raise ValueError(f"fault window needs t0 < t1, got [{self.t0}, {self.t1}]")

    def active(self, t: float) -> bool:
        return self.t0 <= t < self.t1


def _empty() -> U8:
    return np.zeros((0, 0, 3), np.uint8)


def _frame(f: StereoFrame, left: Any, right: Any, rig: StereoRig | None = None) -> StereoFrame:
    """``f`` with other pixels (or rig), bypassing nothing: StereoFrame does not validate."""
    return StereoFrame(f.t, left, right, f.rig if rig is None else rig, f.index)


def _bad_rig(rig: StereoRig, value: float) -> StereoRig:
    """A rig whose reference pose holds ``value`` (NaN/inf), as an unvalidated source (a bad
    encoder read) would deliver it; StereoRig itself refuses one, so it is set directly."""
    bad = object.__new__(StereoRig)
    T = rig.T_world_ref.copy()
    T[0, 3] = value
    for k, v in (
        ("left", rig.left),
        ("right", rig.right),
        ("T_ref_left", rig.T_ref_left),
        ("T_ref_right", rig.T_ref_right),
        ("T_world_ref", T),
    ):
        object.__setattr__(bad, k, v)
    return bad


def _project(cam: CameraIntrinsics, T_world_cam: F64, pts_w: F64) -> tuple[F64, F64]:
    """Pixel positions of world points and their depths in the camera (OpenCV frame)."""
    p_c = transform_points(inv_T(T_world_cam), pts_w)
    return cam.project(p_c), p_c[:, 2]


@dataclass
class FaultySource:
    """A :class:`StereoSource` whose frames are spoilt while ``fault`` is active (source cases).

    ``truth()`` gives the target's current ``W T_M`` (for placing an occluder in front of the
    marker only). Levels: frame_drop, nan_image, nan_pose: probability per frame;
    latency_spike: frames of extra delay; image_noise: σ in DN; hue_shift: degrees; lighting:
    the brightness gain; occlusion_*, disconnect: unused (the window is the severity; the
    occluder is :data:`OCCLUDER_SCALE` times the ball's projected radius).
    """

    inner: StereoSource
    fault: Fault
    truth: Callable[[], F64]
    marker: Marker3D = DEFAULT_MARKER
    has_images: bool = field(init=False)
    spoilt: int = field(default=0, init=False)
    """Frames this wrapper changed."""

    def __post_init__(self) -> None:
        self.has_images = self.inner.has_images
        self._rng = np.random.default_rng(self.fault.seed)
        self._history: deque[StereoFrame] = deque(maxlen=64)

    def capture(self) -> StereoFrame:
        f = self.inner.capture()
        self._history.append(f)
        fl = self.fault
        if fl.case not in SOURCE_CASES or not fl.active(f.t):
            return f
        out = self._spoil(f, fl)
        if out is not f:
            self.spoilt += 1
        return out

    def _spoil(self, f: StereoFrame, fl: Fault) -> StereoFrame:
        c, lv, rng = fl.case, fl.level, self._rng
        if c == "frame_drop":
            return _frame(f, _empty(), _empty()) if rng.random() < lv else f
        if c == "disconnect":
            return _frame(f, _empty(), _empty())
        if c == "latency_spike":
            k = round(lv)
            return self._history[-1 - k] if len(self._history) > k else self._history[0]
        if c == "nan_pose":
            if rng.random() >= lv:
                return f
            return _frame(f, f.left, f.right, _bad_rig(f.rig, np.nan if rng.random() < 0.5 else np.inf))
        if not f.left.size:
            return f
        if c == "nan_image":
            if rng.random() >= lv:
                return f
            imgs = []
            for img in (f.left, f.right):
                g = img.astype(np.float32)
                h, w = g.shape[:2]
                g[h // 4 : h // 2, w // 4 : w // 2] = np.nan
                g[h // 2 :, : w // 8] = np.inf
                imgs.append(g)
            return _frame(f, imgs[0], imgs[1])
        if c == "image_noise":
            a, b = (
                np.clip(img + rng.normal(0.0, lv, img.shape), 0, 255).astype(np.uint8)
                for img in (f.left, f.right)
            )
            return _frame(f, a, b)
        if c == "lighting":
            a, b = (
                np.clip(img.astype(np.float32) * lv, 0, 255).astype(np.uint8) for img in (f.left, f.right)
            )
            return _frame(f, a, b)
        if c == "hue_shift":
            return _frame(f, _hue_shift(f.left, lv), _hue_shift(f.right, lv))
        if c in ("occlusion_one", "occlusion_full"):
            return _frame(f, *self._occlude(f, c == "occlusion_full", OCCLUDER_SCALE))
        raise AssertionError(c)  # pragma: no cover

    def _occlude(self, f: StereoFrame, full: bool, scale: float) -> tuple[U8, U8]:
        """Grey disc(s) over the red ball (one) or over every ball (full), in both images,
        ``scale`` times the ball's projected radius (an object between rig and marker)."""
        T_M = self.truth()
        balls = self.marker.balls if full else self.marker.balls[:1]
        pts = transform_points(T_M, np.array([b.center for b in balls]))
        rig = f.rig
        out = []
        for img, cam, T_rc in ((f.left, rig.left, rig.T_ref_left), (f.right, rig.right, rig.T_ref_right)):
            g = img.copy()
            uv, z = _project(cam, rig.T_world_ref @ T_rc, pts)
            for (u, v), d, b in zip(uv, z, balls, strict=True):
                if d <= 0 or not np.isfinite([u, v]).all():
                    continue
                r = int(np.ceil(scale * cam.fx * b.radius / d))
                cv2.circle(g, (round(u), round(v)), r, (128, 128, 128), -1)
            out.append(g)
        return out[0], out[1]

    def close(self) -> None:
        self.inner.close()


def _hue_shift(img: U8, deg: float) -> U8:
    """Rotate every pixel's hue by ``deg`` degrees (a colour cast, a different lamp)."""
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)  # OpenCV hue: 0..179 (2 degrees a step)
    h = (hsv[..., 0].astype(np.int32) + round(deg / 2)) % 180
    hsv[..., 0] = h.astype(np.uint8)
    return np.asarray(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB), dtype=np.uint8)


class FaultyScene:
    """A simulated scene (``SimScene``: ``world`` and ``motion``) whose target is moved off
    its trajectory while the fault is active. ``beyond_range``: stepped ``level`` m along the
    marker's own x axis (sideways in the images), beyond the RM-GA's search range;
    ``singular``: carried ``level`` m further from the arm's base (world −x, the direction
    the hand must reach), ramping out over the first half of the window and back over the
    second, so the arm stretches toward full extension. The truth it returns is where the
    target really is."""

    def __init__(self, inner: Any, fault: Fault) -> None:
        self.inner = inner
        self.fault = fault
        self.last: F64 = inner.motion.pose(0.0)

    def update(self, t: float) -> F64:
        T = self.inner.motion.pose(t)
        fl = self.fault
        if fl.case in SCENE_CASES and fl.active(t):
            T = T.copy()
            if fl.case == "beyond_range":
                T[:3, 3] += fl.level * T[:3, 0]
            else:
                s = (t - fl.t0) / (fl.t1 - fl.t0)
                T[0, 3] -= fl.level * (1.0 - abs(2.0 * s - 1.0))
        self.inner.world.set_target(T)
        self.last = T
        return T


@dataclass
class LimitCounts:
    """What :class:`MonitoredRobot` saw reach the robot."""

    speed: int = 0
    """Commanded joint speeds beyond ``qd_max``."""
    position: int = 0
    """Measured joint angles beyond ``[q_min, q_max]``, or commanded ones (position systems)."""
    torque: int = 0
    """Applied torques beyond ``tau_max``."""
    nonfinite: int = 0
    """Non-finite entries in commands or applied torques that reached the robot."""
    commands: int = 0
    corrupted_states: int = 0
    """Joint readings this wrapper spoilt (nan_joint_state)."""
    sigma_min: float = float("inf")
    """Smallest singular value of the end-effector Jacobian seen (every 10th tick)."""

    @property
    def violations(self) -> int:
        return self.speed + self.position + self.torque


class MonitoredRobot:
    """A :class:`Robot` that checks every command it forwards (after the safety layer) and
    every measured state against the limits (:class:`LimitCounts`), and, for
    ``nan_joint_state``, returns joint readings with NaN (probability ``level`` per tick,
    one joint of the arm) while the fault is active."""

    def __init__(
        self, inner: Robot, fault: Fault | None, end_effector: str, arm: str = "arm", tol: float = 1e-9
    ) -> None:
        self.inner = inner
        self.layout: JointLayout = inner.layout
        self.limits: JointLimits = inner.limits
        self.fault = fault
        self.counts = LimitCounts()
        self.end_effector = end_effector
        self.arm = arm
        self.tol = tol
        self._rng = np.random.default_rng(0 if fault is None else fault.seed + 7)
        self._ticks = 0
        self._arm_idx = np.arange(inner.layout.n)[inner.layout.slice(arm)]

    @property
    def t(self) -> float:
        return self.inner.t

    @property
    def dt(self) -> float:
        return self.inner.dt

    def state(self) -> JointState:
        st = self.inner.state()
        fl = self.fault
        if (
            fl is not None
            and fl.case == "nan_joint_state"
            and fl.active(st.t)
            and self._rng.random() < fl.level
        ):
            q = st.q.copy()
            q[self._rng.choice(self._arm_idx)] = np.nan
            self.counts.corrupted_states += 1
            return JointState(st.t, q, st.qd)
        return st

    def pose(self, frame: str) -> F64:
        return self.inner.pose(frame)

    def jacobian(self, frame: str, group: str) -> F64:
        return self.inner.jacobian(frame, group)

    def camera_pose(self, side: str) -> F64:
        return self.inner.camera_pose(side)

    def send(self, command: JointCommand) -> F64:
        c, lim, tol = self.counts, self.limits, self.tol
        c.commands += 1
        qd = np.asarray(command.qd, dtype=np.float64)
        c.nonfinite += int((~np.isfinite(qd)).sum())
        c.speed += int((np.abs(qd) > lim.qd_max + tol).sum())
        if command.q is not None:
            q = np.asarray(command.q, dtype=np.float64)
            c.nonfinite += int((~np.isfinite(q)).sum())
            c.position += int(((q < lim.q_min - tol) | (q > lim.q_max + tol)).sum())
        tau = self.inner.send(command)
        fin = np.isfinite(tau)
        c.torque += int((np.abs(tau[fin]) > lim.tau_max[fin] + tol).sum())
        return tau

    def step(self) -> None:
        self.inner.step()
        st = self.inner.state()
        lim, c = self.limits, self.counts
        c.position += int(((st.q < lim.q_min) | (st.q > lim.q_max)).sum())
        c.nonfinite += int((~np.isfinite(st.q)).sum())
        self._ticks += 1
        if self._ticks % 10 == 0:
            J = self.inner.jacobian(self.end_effector, self.arm)
            c.sigma_min = min(c.sigma_min, float(np.linalg.svd(J, compute_uv=False)[-1]))

    def close(self) -> None:
        self.inner.close()
