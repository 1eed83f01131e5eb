"""The humanoid's vision (seed 004 Sect. 2.3 and 3): the gripper's LEDs tracked by the EKF, and
the blocks' colour spots measured in the head base frame B.

* Start-up: each LED is lit alone for one frame, in turn, so every measured feature belongs to a
  known model point; after one round (n_g frames) the filter starts from the measured position
  of one point and zero angles (Sect. 2.3), with an iterated update on the round's measurements.
  If that does not fit (residual RMS over :attr:`GripperTracker.init_tol`) the same
  measurements are tried from other start angles; fewer than 3 LEDs seen: another round.
* Tracking: every LED lit; the predicted model points are projected into both images (eq. 5-6)
  and each LED is looked for only in a window of interest around its projection; a blob is
  associated with the nearest projected LED (each blob once), a model point whose LED faces
  away from the cameras or is not matched is occluded (R inflated, :mod:`vergence.vision.ekf`).
  A blob much smaller than a whole LED at that depth (partly hidden: its centroid is biased)
  is rejected. Fewer than 3 matched LEDs for :attr:`GripperTracker.lost_frames` frames: start-up
  again.
* Spots: the largest blob of each block colour in each image, paired on the same rows, by
  eq. 8 and eq. 9.
* Stereo self-calibration (``camera_scale``, our extension): the EKF also estimates the two
  stereo scales (:mod:`vergence.vision.ekf`), learnt from frames with 4 or more LEDs on a
  nearly still gripper (:meth:`GripperTracker._fit_scale`); the LED windows are placed where
  the camera model will see the LEDs, and every spot is corrected by the scales.

What it reads: the two images; the rig of the frame (the *model* of the head: baseline, focal
length, and the pan/tilt encoders through eq. 9, built by the system's source, not the true
cameras); the grasp width from the gripper encoder. Never the truth.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from vergence.spatial import R_to_quat
from vergence.vision.ekf import EKFNoise, GripperEKF, euler_from_R, euler_R
from vergence.vision.frame import StereoFrame
from vergence.vision.points import (
    LED_FILTER,
    SPOT_FILTERS,
    Blob,
    PointMeasurement,
    StereoModel,
    find_blobs,
    largest,
    measure_point,
    project,
    to_hsv,
)
from vergence.vision.tracker import PoseEstimate

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class GripperModel:
    """The n_g model points ``g_i^G`` (Fig. 3) as a function of the grip encoder ``s``:
    ``points_open + s * slide``; ``normals``: each LED's outward direction in G."""

    points_open: F64
    slide: F64
    normals: F64
    led_radius: float = 0.004

    @property
    def n(self) -> int:
        return len(self.points_open)

    def points(self, s: float) -> F64:
        return self.points_open + s * self.slide


class LedBank(Protocol):
    """The gripper's individually switched LEDs."""

    def set(self, on: Sequence[bool]) -> None: ...


@dataclass(frozen=True)
class SpotSeen:
    """A block spot measured in B this frame, with its pixels."""

    p_B: F64  # noqa: N815 (the seed's frame superscript)
    uv_left: tuple[float, float]
    uv_right: tuple[float, float]
    area: int = 0
    """The smaller of the two blobs (px)."""
    raw_B: F64 | None = None  # noqa: N815 (the seed's frame superscript)
    """With stereo self-calibration: the point as the camera model measured it (``p_B`` is it
    corrected by this frame's scales), so a stored sighting can be corrected again later."""
    R_BC: F64 | None = None
    """The head's camera orientation in B of that frame (eq. 9)."""


@dataclass(frozen=True)
class GripperEstimate(PoseEstimate):
    """A :class:`PoseEstimate` of the gripper pose in B (``T_ref_target`` = ``H_G^B``) plus what
    the controller needs from the same frame."""

    spots: dict[str, SpotSeen] = field(default_factory=dict)
    leds_matched: int = 0
    phase: str = "startup"
    """"startup" (LEDs flashing), "track" (the filter runs)."""
    rho: F64 = field(default_factory=lambda: np.full(6, np.nan))
    """The filter's ρ = [X, Y, Z, φ, θ, ψ] (eq. 10)."""
    stereo_scale: F64 = field(default_factory=lambda: np.ones(2))
    """The filter's stereo scales ``[c_l, c_d]`` (measured over true; ones without
    self-calibration): the spots and the pose here are already corrected by them."""


def _stereo_model(frame: StereoFrame) -> tuple[StereoModel, F64]:
    rig = frame.rig
    m = StereoModel(b=rig.baseline, f=rig.left.fx, cx=rig.left.cx, cy=rig.left.cy)
    return m, rig.T_ref_left[:3, :3]


def measure_spots(
    hsv_l: NDArray[np.uint8], hsv_r: NDArray[np.uint8], model: StereoModel, R_BC: F64, min_area: int = 6
) -> dict[str, SpotSeen]:
    """Each block colour's spot in B (largest blob per image, same rows), eq. 8-9."""
    out: dict[str, SpotSeen] = {}
    for name, filt in SPOT_FILTERS.items():
        bl = largest(find_blobs(hsv_l, filt, min_area=min_area))
        br = largest(find_blobs(hsv_r, filt, min_area=min_area))
        if bl is None or br is None:
            continue
        pm = measure_point(model, R_BC, bl, br)
        if pm is not None:
            out[name] = SpotSeen(pm.p_B, pm.uv_left, pm.uv_right, min(bl.area, br.area))
    return out


SCALE_MIN_LEDS = 4
SCALE_MAX_SPEED = 0.05
"""Gripper speed (m/s) up to which a frame teaches the stereo scales."""
SCALE_MAX_RATE = 0.5
"""Euler-angle rate (rad/s) up to which a frame teaches the stereo scales."""


class GripperTracker:
    """LED start-up, EKF tracking and spot measurement: a
    :class:`~vergence.vision.tracker.PoseTracker` whose estimates are :class:`GripperEstimate`."""

    name = "gripper_ekf"

    def __init__(
        self,
        model: GripperModel,
        leds: LedBank,
        grip: Callable[[], float],
        noise: EKFNoise | None = None,
        window: int = 14,
        gate: float = 9.0,
        init_tol: float = 0.010,
        lost_frames: int = 6,
        min_fill: float = 0.75,
        camera_scale: bool = False,
    ) -> None:
        self.model = model
        self.leds = leds
        self.grip = grip
        self.noise = noise or EKFNoise()
        self.window = window
        self.gate = gate
        self.init_tol = init_tol
        self.lost_frames = lost_frames
        self.min_fill = min_fill
        self.init_rms = float("nan")
        self.camera_scale = camera_scale
        self.ekf = GripperEKF(self.noise, camera_scale=camera_scale)
        self.reset()

    # --- life cycle --------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        self.ekf = GripperEKF(self.noise, camera_scale=self.camera_scale)
        self.phase = "startup"
        self._flash = 0
        self._flash_meas: dict[int, PointMeasurement] = {}
        self._lost = 0
        self.startups = 0
        self._light_only(0)

    def _light_only(self, i: int) -> None:
        self.leds.set([k == i for k in range(self.model.n)])

    def _light_all(self) -> None:
        self.leds.set([True] * self.model.n)

    # --- one frame -----------------------------------------------------------------------
    def update(self, frame: StereoFrame) -> GripperEstimate:
        sm, R_BC = _stereo_model(frame)
        self.ekf.R_BC = R_BC
        hsv_l, hsv_r = to_hsv(frame.left), to_hsv(frame.right)
        spots = measure_spots(hsv_l, hsv_r, sm, R_BC)
        if self.camera_scale:  # the spots made metric by the scales the LEDs calibrate
            spots = {
                n: replace(sp, p_B=self.ekf.correct(sp.p_B), raw_B=sp.p_B, R_BC=R_BC)
                for n, sp in spots.items()
            }
        if self.phase == "startup":
            return self._startup(frame, sm, R_BC, hsv_l, hsv_r, spots)
        return self._track(frame, sm, R_BC, hsv_l, hsv_r, spots)

    def _invalid(self, t: float, reason: str, spots: dict[str, SpotSeen]) -> GripperEstimate:
        return GripperEstimate(
            t,
            np.full(3, np.nan),
            np.array([1.0, 0, 0, 0]),
            0.0,
            False,
            reason,
            spots=spots,
            phase=self.phase,
            stereo_scale=self.ekf.scales(),
        )

    def _startup(
        self,
        frame: StereoFrame,
        sm: StereoModel,
        R_BC: F64,
        hsv_l: NDArray[np.uint8],
        hsv_r: NDArray[np.uint8],
        spots: dict[str, SpotSeen],
    ) -> GripperEstimate:
        i = self._flash
        bl = find_blobs(hsv_l, LED_FILTER)
        br = find_blobs(hsv_r, LED_FILTER)
        if len(bl) == 1 and len(br) == 1:  # one lit LED: unambiguous
            pm = measure_point(sm, R_BC, bl[0], br[0], self.noise.pixel)
            if pm is not None and min(bl[0].area, br[0].area) >= self._min_area(
                sm, float(np.linalg.norm(pm.p_B))
            ):
                self._flash_meas[i] = pm
        self._flash += 1
        n = self.model.n
        if self._flash < n:
            self._light_only(self._flash)
            return self._invalid(frame.t, f"start-up: LED {i + 1} of {n} flashed", spots)
        meas, self._flash_meas, self._flash = self._flash_meas, {}, 0
        if len(meas) >= 3 and self._initialise(frame.t, meas):
            self.phase = "track"
            self._lost = 0
            self._light_all()
            return self._estimate(frame.t, len(meas), spots, "")
        self.startups += 1
        self._light_only(0)
        fit = f", fit {self.init_rms * 1e3:.1f} mm" if len(meas) >= 3 else ""
        return self._invalid(frame.t, f"start-up: {len(meas)} of {n} LEDs seen{fit}, flashing again", spots)

    def _initialise(self, t: float, meas: dict[int, PointMeasurement]) -> bool:
        """Translation at the first measured point, angles 0 (the seed), iterated update; other
        start angles only if that does not fit."""
        g = self.model.points(self.grip())
        z = np.zeros((self.model.n, 3))
        covs: list[F64 | None] = [None] * self.model.n
        for i, pm in meas.items():
            z[i] = pm.p_B
            covs[i] = pm.cov_B
        first = self.ekf.correct(meas[min(meas)].p_B)
        c0, Pc0 = self.ekf.x[12:].copy(), self.ekf.P[12:, 12:].copy()  # the scales before
        starts = [np.zeros(3)] + [
            np.array([a, b, c])
            for a in (0.0, np.pi / 2, np.pi, -np.pi / 2)
            for b in (0.0, np.pi / 4, -np.pi / 4)
            for c in (0.0, np.pi / 2, np.pi, -np.pi / 2)
        ]
        best: tuple[float, F64, F64] | None = None
        for ang in starts:
            self.ekf.x[12:], self.ekf.P[12:, 12:] = c0, Pc0
            self.ekf.initialize(t, first)
            self.ekf.x[3:6] = ang
            res = self.ekf.update(g, z, covs, iterations=15)
            rms = float(np.sqrt(np.nanmean(np.sum(res**2, axis=1))))
            if best is None or rms < best[0]:
                best = (rms, self.ekf.x.copy(), self.ekf.P.copy())
            if rms < self.init_tol:
                break
        assert best is not None
        rms, x, P = best
        self.init_rms = rms
        self.ekf.x, self.ekf.P = x, P
        self.ekf.x[6:12] = 0.0
        self.ekf.t = t
        return rms < self.init_tol

    def _track(
        self,
        frame: StereoFrame,
        sm: StereoModel,
        R_BC: F64,
        hsv_l: NDArray[np.uint8],
        hsv_r: NDArray[np.uint8],
        spots: dict[str, SpotSeen],
    ) -> GripperEstimate:
        ekf, mdl = self.ekf, self.model
        ekf.predict(frame.t)
        g = mdl.points(self.grip())
        p_B, _ = ekf.measure(ekf.x[:6], g)
        R = euler_R(*ekf.x[3:6])
        n_B = mdl.normals @ R.T
        view = -p_B / np.linalg.norm(p_B, axis=1, keepdims=True)  # towards the cameras' midpoint
        facing = np.sum(n_B * view, axis=1) > -0.35  # LEDs stand proud of their faces
        p_C = ekf.predicted(g) @ R_BC  # R_BC^T p, where the camera model will measure them
        uv_l, uv_r = project(sm, p_C)
        min_area = np.array([self._min_area(sm, float(z)) for z in p_C[:, 2]])
        left = self._associate(hsv_l, uv_l, facing, min_area)
        right = self._associate(hsv_r, uv_r, facing, min_area)
        z = np.zeros((mdl.n, 3))
        covs: list[F64 | None] = [None] * mdl.n
        for i in range(mdl.n):
            bl, br = left.get(i), right.get(i)
            if bl is None or br is None:
                continue
            pm = measure_point(sm, R_BC, bl, br, self.noise.pixel)
            if pm is None:
                continue
            z[i], covs[i] = pm.p_B, pm.cov_B
        k = sum(c is not None for c in covs)
        if k >= 3:
            x0, P0 = ekf.x.copy(), ekf.P.copy()
            fit = self._fit_scale(k)
            res = ekf.update(g, z, covs, fit_scale=fit)
            err = np.linalg.norm(res, axis=1)
            if k > 3 and np.nanmax(err) > 0.015:  # a wrong match: drop the worst point, redo
                covs[int(np.nanargmax(err))] = None
                k -= 1
                ekf.x, ekf.P = x0, P0
                ekf.update(g, z, covs, fit_scale=self._fit_scale(k))
            self._lost = 0
            return self._estimate(frame.t, k, spots, "")
        self._lost += 1
        if self._lost >= self.lost_frames:
            self.phase = "startup"
            self.startups += 1
            self._flash, self._flash_meas = 0, {}
            self._light_only(0)
            return self._invalid(frame.t, f"gripper lost ({k} LEDs matched): start-up again", spots)
        return self._invalid(frame.t, f"only {k} LEDs matched", spots)

    def _fit_scale(self, k: int) -> bool:
        """Learn the stereo scales from this frame? Only from 4 or more LEDs (3 leave one spare
        equation for the two scales) on a gripper nearly still (a fast turn with a lagging
        constant-velocity prediction or a wrong match is otherwise partly taken for a squash)."""
        x = self.ekf.x
        return (
            k >= SCALE_MIN_LEDS
            and float(np.linalg.norm(x[6:9])) < SCALE_MAX_SPEED
            and float(np.linalg.norm(x[9:12])) < SCALE_MAX_RATE
        )

    def _min_area(self, sm: StereoModel, depth: float) -> float:
        """Smallest blob taken for a whole LED at ``depth``: :attr:`min_fill` of its disc."""
        r = sm.f * self.model.led_radius / max(depth, 1e-3)
        return self.min_fill * np.pi * r * r

    def _associate(
        self, hsv: NDArray[np.uint8], uv: F64, facing: NDArray[np.bool_], min_area: F64
    ) -> dict[int, Blob]:
        """Blobs in each facing LED's window, matched to the nearest projected LED, each blob
        used once (ascending distance)."""
        cands: list[tuple[float, int, Blob]] = []
        for i in np.flatnonzero(facing):
            u, v = uv[i]
            # after frames with too few matches the windows and the gate widen (the pose may
            # have run ahead of the constant-velocity prediction), up to 3x
            grow = 1.0 + min(self._lost, 2)
            for b in find_blobs(hsv, LED_FILTER, float(u), float(v), int(self.window * grow)):
                dd = float(np.hypot(b.u - u, b.v - v))
                if dd <= self.gate * grow and b.area >= min_area[i]:
                    cands.append((dd, int(i), b))
        cands.sort(key=lambda c: c[0])
        out: dict[int, Blob] = {}
        used: set[tuple[float, float]] = set()
        for _dd, j, b in cands:
            key = (round(b.u, 3), round(b.v, 3))
            if j in out or key in used:
                continue
            out[j] = b
            used.add(key)
        return out

    def _estimate(self, t: float, k: int, spots: dict[str, SpotSeen], reason: str) -> GripperEstimate:
        x = self.ekf.x
        R = euler_R(*x[3:6])

        return GripperEstimate(
            t,
            x[:3].copy(),
            R_to_quat(R),
            k / self.model.n,
            True,
            reason,
            spots=spots,
            leds_matched=k,
            phase=self.phase,
            rho=x[:6].copy(),
            stereo_scale=self.ekf.scales(),
        )


__all__ = ["GripperEstimate", "GripperModel", "GripperTracker", "LedBank", "SpotSeen", "euler_from_R"]
