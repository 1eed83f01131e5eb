"""The face tracker: the RM-GA (:class:`~vergence.vision.rmga.RMGATracker`) on the face's
brightness model (:class:`~vergence.vision.face.model.FaceBrightnessModel`), the same
:class:`~vergence.vision.tracker.PoseTracker` with the same evidence-based validity
(the model's evidence and never on the search window's edge) and the same reasons.

Defaults (``face_config``): the GA searches the face's position t and its yaw (ε2 about the
vertical axis of Σ_ref), roll and pitch held at 0; the window (x ±0.25 m, y ±0.20 m, z
0.55-1.30 m, ε ±0.5 ≈ ±60°) starts around a face 0.9 m ahead and follows the face; no
refinement (the model has none); the model's proposals (the best at other depths) are tried
every frame. ``min_refine_fitness`` (what counts as
"matched" for the window and restarts) is set to the face's contrast scale, 0.1.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vergence.config import RunConfig
from vergence.errors import ConfigError
from vergence.vision.face.model import FaceBrightnessModel, FaceShape
from vergence.vision.face.scan import ScanSettings
from vergence.vision.frame import StereoFrame
from vergence.vision.ga.genome import DOF_NAMES
from vergence.vision.rmga import RMGAConfig, RMGATracker
from vergence.vision.tracker import PoseEstimate

F64 = NDArray[np.float64]
FACE_UNKNOWN: tuple[str, ...] = ("x", "y", "z", "e2")
FACE_RANGES: dict[str, tuple[float, float]] = {
    "x": (-0.25, 0.25),
    "y": (-0.20, 0.20),
    "z": (0.55, 1.30),
    "e1": (-0.5, 0.5),
    "e2": (-0.5, 0.5),
    "e3": (-0.5, 0.5),
}
FACE_FIXED: tuple[float, ...] = (0.0, 0.0, 0.9, 0.0, 0.0, 0.0)


def face_config(model: FaceBrightnessModel | None = None, **kw: Any) -> RMGAConfig:
    """RM-GA settings for the face (see the module docstring); ``kw`` overrides any."""
    base: dict[str, Any] = {
        "model": model or FaceBrightnessModel(),
        "unknown": FACE_UNKNOWN,
        "ranges": tuple(FACE_RANGES[n] for n in DOF_NAMES),
        "fixed": FACE_FIXED,
        "refine": False,
        "propose": True,
        "min_refine_fitness": 0.1,
        "population": 60,
        "generations_per_frame": 10,
    }
    base.update(kw)
    return RMGAConfig(**base)


class FaceTracker(RMGATracker):
    """RM-GA face tracker (``name = "face"``): the RM-GA with the face model, whose proposals
    (the best at other depths, :meth:`FaceBrightnessModel.propose`) are tried whatever part
    of the orientation is searched (the marker's, turns about its balls, need all three ε)."""

    name = "face"
    lock_frames: int = 3
    """Frames after a (re)start of the population that get ``lock_boost`` times the generations:
    a face in a wide window is a small target for a random population, and a first lock on
    half the face (one cheek and the hair, 80 mm off) is valid by the evidence and sticks."""
    lock_boost: int = 4
    starts: int = 4
    """Independent random populations tried on the first frame after a (re)start; the fittest
    result is kept. A single one ends on a wrong but valid lock (half the face, or the face at
    the wrong depth: F 0.24-0.30 against 0.37) from about 2 in 10 random starts on the patient
    scene's first frame; the true face is the highest peak, so the best of four rarely misses."""

    def _boosted(self, ctx: Any) -> int:
        n = super().evolve(ctx)
        if self._since_start < self.lock_frames:
            for _ in range(self.lock_boost - 1):
                n += super().evolve(ctx)
        return n

    research_every: int = 0
    """Every this many frames (0: never), a fresh search of the whole configured window
    (:meth:`_research`) besides the tracking one; its result replaces the tracked pose when
    it is fitter by ``research_margin``. A wrong first lock (half the face, the face shifted
    by a feature) is valid by the evidence and the window follows it; a global look now and
    then finds the face again, as a detector run every few frames would."""
    research_margin: float = 0.05
    research_starts: int = 2

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._frames = 0
        self._global: FaceTracker | None = None
        self.researched = 0
        """Times the global search replaced the tracked pose."""
        self.scans = 0
        """Scans run (``scan``)."""
        self._wins = 0
        self.last_scan: list[tuple[float, F64]] = []
        """The last scan's polished peaks (fitness, pose), fittest first."""

    def _research(self, ctx: Any) -> int:
        """The whole-window search on this frame (its own GA, its own seed stream); injects
        its best into the tracking GA (the window moved there) when fitter by the margin."""
        if self._global is None:
            cfg = replace(self.config, follow=False,
                          seed=self.config.seed + 7919)
            self._global = FaceTracker(cfg)
            self._global.starts = self.research_starts
            self._global.research_every = 0
        g = self._global
        g.ga.restart()
        g._since_start = 0
        n = g.evolve(ctx)
        if g.ga.best_fitness > self.ga.best_fitness + self.research_margin:
            pose = g.best_pose()
            new = self.window.update(True, pose)
            self.ga.set_genome(new)
            self.ga.inject(new.pose_params(pose[None])[0, new.index], g.ga.best_fitness)
            self.researched += 1
        return n

    scan: ScanSettings | None = None
    """With settings (the video tracker's default for the learned layout): the first lock,
    the look over the whole image every ``research_every`` frames and the search on each
    frame after an invalid one are the deterministic scan of :mod:`vergence.vision.face.scan`
    (same frame, same result, whatever the seed) instead of random populations; the scan's
    fittest pose takes over from the tracked one when fitter by ``research_margin`` (on the
    first lock, always). Set ``scan_depth`` (m) and a small tracking window with it: the GA
    then follows the face locally and the scan alone decides between distant peaks."""
    scan_depth: tuple[float, float] = (0.3, 1.0)
    """Depths (m) the scan looks at (its face widths)."""

    def update(self, frame: StereoFrame) -> PoseEstimate:
        self._cam = frame.rig.left
        return super().update(frame)

    def _roll_max(self) -> float:
        """The roll half-range (rad) of the configured window (0 when roll is not searched)."""
        g = self.window.base
        if "e3" not in g.unknown:
            return 0.0
        lo, hi = g.ranges[DOF_NAMES.index("e3")]
        return 2.0 * math.asin(min(1.0, max(abs(lo), abs(hi))))

    confirm: int = 3
    """Scans in a row a challenger in the tracked face's place (its centre within half the
    tracked face's width of it: the same head at another size, or a part of it) must win
    before it takes over a valid track. A face does not double or halve its size between
    frames; the head around a face and the lower half of a face are peaks of nearly the
    face's fitness (``vision.face.scan``), so one scan's preference for them is noise, a
    persistent one is not. A challenger elsewhere, or any while the face is lost, takes
    over at once."""

    def _concentric(self, pose: F64) -> bool:
        """Whether ``pose`` is centred within half the tracked face's width of it."""
        if self._last_valid is None or self._streak:
            return False
        a, b = self._last_valid, pose
        ua, va = a[0] / a[2], a[1] / a[2]  # directions from the camera (rig reference)
        ub, vb = b[0] / b[2], b[1] / b[2]
        half_w = 0.5 * float(getattr(self.model, "width_m", 0.0)) / a[2]
        return bool(math.hypot(ua - ub, va - vb) < half_w)

    def _take_scan(self, ctx: Any, margin: float) -> None:
        """Scan this frame; its fittest pose replaces the tracked one (the window moved
        there) when fitter than the GA's best by ``margin`` (and, in the tracked face's
        place, on ``confirm`` scans in a row)."""
        from vergence.vision.face.scan import scan

        assert self.scan is not None
        cands = scan(self.model, ctx, self._cam, z_range=self.scan_depth,
                     roll_max=self._roll_max(), settings=self.scan)
        self.scans += 1
        self.last_scan = cands
        held = self.ga.best_fitness
        if math.isfinite(margin) and self.scan.interior and self._off_prior(ctx, self.best_pose()):
            held = -math.inf  # a track on a slope out of the priors has no claim to keep
        if not cands or cands[0][0] <= held + margin:
            self._wins = 0
            return
        f, pose = cands[0]
        if math.isfinite(margin) and self._concentric(pose):
            self._wins += 1
            if self._wins < self.confirm:
                return
        self._wins = 0
        self._put(pose, f)

    def _put(self, pose: F64, f: float) -> None:
        """Move the window to ``pose`` and make it the GA's best (fitness ``f``)."""
        new = self.window.update(True, pose)
        self.ga.set_genome(new)
        self.ga.inject(new.pose_params(pose[None])[0, new.index], f)
        self.researched += 1

    def _polish_best(self, ctx: Any) -> None:
        """The GA's best polished by the scan's pattern search (same frame, same result):
        the GA in a small window ends within its quantisation and its random numbers'
        reach of the peak, 0.01-0.02 below it on some frames, enough for an alias to win a
        comparison it should not."""
        from vergence.vision.face.scan import polish

        assert self.scan is not None
        s = self.scan
        pose = self.best_pose()
        f, p = polish(self.model, ctx, pose[None], step=0.25 * s.step, ratio=s.ratio ** 0.25,
                      roll_step=0.25 * math.radians(s.roll_step_deg), levels=s.levels,
                      z_range=self.scan_depth, roll_max=self._roll_max())
        if f[0] > self.ga.best_fitness:
            g = self.ga.genome
            vals = g.pose_params(p)[0, g.index]
            if np.all((vals >= g.lo) & (vals <= g.hi)):
                self.ga.inject(vals, float(f[0]))

    def _off_prior(self, ctx: Any, pose: F64) -> str:
        """Why ``pose`` is not a peak inside the scan's priors ("" when it is): on the edge
        of the depth prior or the roll range (:func:`~vergence.vision.face.scan.on_prior_edge`),
        or, with ``scan.interior``, on a slope whose climb leaves them
        (:func:`~vergence.vision.face.scan.climbs_out`)."""
        from vergence.vision.face.scan import climbs_out, on_prior_edge

        assert self.scan is not None
        if on_prior_edge(pose, self.scan_depth, self._roll_max()):
            return "on the edge of the depth prior or the roll range"
        s = self.scan
        if s.interior and climbs_out(self.model, ctx, pose[None], z_range=self.scan_depth,
                                     ratio=math.sqrt(s.ratio), step=0.5 * s.step,
                                     roll_step=0.5 * math.radians(s.roll_step_deg),
                                     roll_max=self._roll_max())[0]:
            return "on a slope out of the depth prior or the roll range"
        return ""

    def _judge(self, ctx: Any, pose: F64, fit: float, edge: list[str]) -> tuple[bool, str]:
        """The RM-GA's validity; with the scan also never on the edge of its depth prior or
        roll range and, only with ``scan.interior``, nor on a slope that climbs out of them
        (:meth:`_off_prior`: the fitness is cut there, the peak climbed lies outside)."""
        valid, reason = super()._judge(ctx, pose, fit, edge)
        if self.scan is not None and self.config.validity == "evidence":
            why = self._off_prior(ctx, pose)
            if why:
                return False, f"{reason}; {why}" if reason else why
        return valid, reason

    def _evolve_scanned(self, ctx: Any) -> int:
        fresh = self._since_start == 0
        due = fresh or bool(self._streak) or (
            self.research_every > 0 and self._frames % self.research_every == 0)
        if fresh:
            self._wins = 0
            self._take_scan(ctx, -math.inf)
        n = self._boosted(ctx)
        self._polish_best(ctx)
        if due and not fresh:
            self._take_scan(ctx, self.research_margin)
        return n

    def evolve(self, ctx: Any) -> int:
        self._frames += 1
        if self.scan is not None:
            return self._evolve_scanned(ctx)
        if self.research_every and self._frames > 1 and self._frames % self.research_every == 0:
            return self._evolve(ctx) + self._research(ctx)
        return self._evolve(ctx)

    def _evolve(self, ctx: Any) -> int:
        if self._since_start > 0 or self.starts <= 1:
            return self._boosted(ctx)
        n = 0
        best: tuple[float, F64] | None = None
        for i in range(self.starts):
            if i:
                self.ga.restart()
            n += self._boosted(ctx)
            f, v = self.ga.best_fitness, self.ga.best_values().copy()
            if best is None or f > best[0]:
                best = (f, v)
        assert best is not None
        if best[0] > self.ga.best_fitness:
            self.ga.inject(best[1], best[0])
        return n

    propose_margin = 0.005  # the face's fitness spans less than the marker's

    def _may_propose(self) -> bool:
        return True  # the face model proposes along the line of sight, whatever is searched


def face_tracker_from_config(cfg: RunConfig, shape: FaceShape | None = None) -> FaceTracker:
    """The face tracker a run config's ``[tracker]`` asks for (``kind = "face"``):
    ``population``, ``generations_per_frame``, ``time_budget_ms``, ``validity``, ``follow``,
    ``ranges``; ``unknown`` when given (default: t and yaw)."""
    tc = cfg.tracker
    if shape is None:
        from vergence.systems.patient import face_shape

        shape = face_shape()
    given = {str(k): v for k, v in tc.ranges.items()}
    ranges = tuple(tuple(given.get(n, FACE_RANGES[n])) for n in DOF_NAMES)
    unknown = tuple(tc.unknown) if "unknown" in tc.model_fields_set else FACE_UNKNOWN
    try:
        rc = face_config(
            FaceBrightnessModel(shape),
            unknown=unknown,
            ranges=ranges,
            population=tc.population,
            generations_per_frame=tc.generations_per_frame,
            time_budget_s=None if tc.time_budget_ms is None else tc.time_budget_ms / 1000.0,
            validity=tc.validity,
            follow=tc.follow,
            seed=cfg.run.seed,
        )
    except ValueError as exc:
        raise ConfigError(f"tracker: {exc}") from None
    return FaceTracker(replace(rc))
