"""RM-GA pose tracker: the real-time multi-step GA on a search model (seed 000 Sect. 2, Fig. 4).

Per frame, :class:`RMGATracker`:

1. prepares the search model's context for the frame (for the marker's hue model: the hue
   score planes of both images, :mod:`vergence.vision.hue.model`);
2. evolves the population carried over from the last frame for ``generations_per_frame``
   generations (or a time budget) in the current search window
   (:mod:`vergence.vision.ga.engine`);
3. when the best is a partial match (``propose``), tries the model's proposals (the marker
   turned about the axis through two of its balls) and keeps the fittest if it beats the
   GA's best — also while tracking: a marker that turns between frames can leave the GA on
   "two balls matched, the third beside its ball" (F ≈ 0.8), which the refinement then
   settles 8-14° off while the evidence still passes it (one outline off by 4-6 px); on the
   turning-marker sequence of ``benchmarks/rmga_acceptance.py`` that happened on 7 of 12
   seeds without proposals while tracking, on none with them;
4. with ``refine`` (default), refines the best on the model's non-flat objective (the balls'
   sub-pixel outlines in both images, :mod:`vergence.vision.hue.refine`) and uses the refined
   pose when its fitness is as good as the GA's;
5. judges validity (``validity``):

   * ``"evidence"`` (default): the model's evidence at the final pose (every ball seen and
     its outline where the pose puts it, in both images: :meth:`MarkerHueModel.evidence
     <vergence.vision.hue.model.MarkerHueModel.evidence>`), and never on the edge of the
     search window (the optimum may lie outside it); in a position search (no ε unknown) a
     ball outside an image is allowed while two balls are seen in both images
     (``MarkerHueModel.orientation_known``, set here);
   * ``"fitness"``: the seeds' rule, valid when F ≥ 0.1 (seed 000 Sect. 4), for the
     reproduction studies;

   an invalid estimate says why in :attr:`PoseEstimate.reason
   <vergence.vision.tracker.PoseEstimate.reason>`;
6. prepares the next frame: the search window follows a valid estimate and grows while the
   target is lost (``follow``, :mod:`vergence.vision.ga.window`); a valid refined pose is put
   back into the population (the next frame starts from it); the last valid pose is kept as
   an elite while the target is lost (it is re-locked at once if it comes back there); and
   a population stuck on a wrong optimum (invalid, fitness flat for ``restart_after``
   frames) starts afresh.

``RMGAConfig.seed_faithful()`` is the pure GA of the seeds: no proposals, no refinement, a
fixed window, the F ≥ 0.1 rule, no restarts. The reproduction studies' RM-GA vs full-search
comparison (seed 000 Tables 1-2) is about that GA.

Defaults: everything above is on for closed-loop runs (``[tracker]`` of a run config) and for
``vergence track``. The pure GA is accurate to 1-3 mm RMS only (its fitness is flat within
about ±0.5 mm of the truth); refined, 0.15-0.2 mm on clean 640x480 frames, within the
real-time budget (``vergence bench``; figures in ``benchmarks/rmga_acceptance.py``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from vergence.spatial import quat_canonical
from vergence.vision.frame import StereoFrame
from vergence.vision.ga.engine import GAParams, RealTimeGA
from vergence.vision.ga.genome import (
    DESIRED_RELATION,
    DOF_NAMES,
    IDENTITY_Q,
    GenomeSpec,
    _default_ranges,
)
from vergence.vision.ga.model import Evidence, SearchModel
from vergence.vision.ga.window import SearchWindow, WindowSettings
from vergence.vision.hue.fitness import ScoreBuffer
from vergence.vision.hue.model import MarkerHueModel
from vergence.vision.tracker import FITNESS_THRESHOLD, PoseEstimate

F64 = NDArray[np.float64]
Validity = Literal["evidence", "fitness"]


@dataclass(frozen=True)
class RMGAConfig:
    """Settings of :class:`RMGATracker`. Ranges/fixed values in Σ_ref (m, quaternion ε)."""

    population: int = 60
    generations_per_frame: int = 10
    time_budget_s: float | None = None
    """Wall-clock budget of the GA and refinement per frame (None: fixed generations)."""
    ranges: tuple[tuple[float, float], ...] = field(default_factory=_default_ranges)
    unknown: tuple[str, ...] = DOF_NAMES
    fixed: tuple[float, ...] = DESIRED_RELATION
    orientation: tuple[float, ...] = IDENTITY_Q
    """Orientation centre q_c (w, x, y, z) in Σ_ref that the ε genes and fixed ε are
    relative to (identity: ε absolute in Σ_ref, as in the seeds)."""
    bits: int = 12
    gray: bool = True
    """Gray-coded genes (default). Measured on a synthetic frame, 6 seeds x 10 frames: plain
    binary (as in the seeds) left 3 of 6 runs stuck on local optima (F 0.34-0.58) at 15
    generations/frame; Gray code locked all 6 within 6 frames (F 0.99)."""
    mutation_rate: float = 0.02
    elite: int = 2
    survive: float = 0.5
    immigrants: int = 4
    seed: int = 0
    model: SearchModel[Any] = field(default_factory=MarkerHueModel)
    refine: bool = True
    """Refine the best individual each frame on the model's sub-pixel objective."""
    validity: Validity = "evidence"
    follow: bool = True
    """Move the search window with the target (False: fixed window, as in the seeds)."""
    window_growth: float = 1.5
    window_max_scale: float = 4.0
    edge_frac: float = 0.01
    """An unknown within this fraction of its range's span from an end is 'on the edge'."""
    min_refine_fitness: float = 0.3
    """Refine only a GA best at least this fit (below it there is nothing to refine)."""
    refine_tolerance: float = 0.05
    """Use the refined pose only if its fitness is at least the GA's best minus this."""
    restart_after: int = 4
    """With evidence validity: after this many invalid frames in a row on which the GA's best
    fitness improved by less than 0.02 over the last ``restart_after - 1`` of them, start from
    a fresh random population in a window of the configured size (around where the window is):
    the population sits on a wrong optimum (e.g. one ball matched, F ≈ 0.2) that elitism
    would otherwise keep for good (or the target is out of sight, when a fresh population is
    as good as any). 0 = never."""
    propose: bool = True
    """Try the search model's proposals (:meth:`SearchModel.propose
    <vergence.vision.ga.model.SearchModel.propose>`) when the GA's best is a partial match."""
    propose_below: float = 0.9
    """A GA best with a fitness below this (and at least ``min_refine_fitness``) gets them,
    when all three ε are searched."""

    def __post_init__(self) -> None:
        errors = self.ga.problems() + self.window.problems()
        if self.validity not in ("evidence", "fitness"):
            errors.append(f"validity must be 'evidence' or 'fitness', got {self.validity!r}")
        if self.restart_after < 0:
            errors.append(f"restart_after must be >= 0, got {self.restart_after}")
        if not 0.0 <= self.edge_frac < 0.5:
            errors.append(f"edge_frac must be in [0, 0.5), got {self.edge_frac}")
        if errors:
            raise ValueError("invalid RMGAConfig: " + "; ".join(errors))
        self.genome  # validates unknown / ranges / fixed / bits / orientation  # noqa: B018

    @classmethod
    def seed_faithful(cls, **kw: Any) -> RMGAConfig:
        """The seeds' pure RM-GA: no refinement, a fixed window, valid when F ≥ 0.1."""
        base: dict[str, Any] = {"refine": False, "validity": "fitness", "follow": False,
                                "propose": False, "restart_after": 0}
        base.update(kw)
        return cls(**base)

    @property
    def genome(self) -> GenomeSpec:
        return GenomeSpec(self.unknown, self.ranges, self.fixed, self.bits, self.gray,
                          self.orientation)

    @property
    def ga(self) -> GAParams:
        return GAParams(self.population, self.generations_per_frame, self.time_budget_s,
                        self.mutation_rate, self.elite, self.survive, self.immigrants)

    @property
    def window(self) -> WindowSettings:
        return WindowSettings(self.follow, self.window_growth, self.window_max_scale)


class RMGATracker:
    """RM-GA model-based stereo pose tracker (a :class:`~vergence.vision.tracker.PoseTracker`)."""

    name = "rmga"
    off_thread = True
    """``update`` depends only on the frame and this tracker's own state (runner pipeline)."""

    def __init__(self, config: RMGAConfig | None = None) -> None:
        self.config = config or RMGAConfig()
        self.model = self.config.model
        if isinstance(self.model, MarkerHueModel) and not any(
                u.startswith("e") for u in self.config.unknown):
            # position search: the evidence may do without a ball outside an image
            self.model = replace(self.model, orientation_known=True)
        self.window = SearchWindow(self.config.genome, self.config.window)
        self.ga = RealTimeGA(self.config.ga, self.window.genome, self.config.seed)
        self._scores = ScoreBuffer()
        """The hue model's score planes, kept from frame to frame (same scores, fewer bytes
        written: :class:`~vergence.vision.hue.fitness.ScoreBuffer`)."""
        self.reset(self.config.seed)

    # -- protocol ---------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Fresh random population in the configured window (seeded: same seed → same run)."""
        self.window.reset()
        self.ga.reset(self.config.seed if seed is None else seed, self.window.genome)
        self.last_generations = 0
        """Generations run on the last frame."""
        self.last_refined = False
        """Whether the last estimate is the refined pose."""
        self.last_evidence: Evidence | None = None
        self.last_timing: dict[str, float] = {}
        """Seconds spent on the last frame: prepare, ga, refine, judge."""
        self._refine_s = 0.0
        self._streak: list[float] = []
        self._last_valid: F64 | None = None
        self._prev_best = 0.0
        self._since_start = 0
        self.restarts = 0
        """Fresh starts of the population after a wrong optimum (see ``restart_after``)."""

    @property
    def genome(self) -> GenomeSpec:
        """The current search window."""
        return self.ga.genome

    @property
    def generations(self) -> int:
        return self.ga.generations

    @property
    def evaluations(self) -> int:
        return self.ga.evaluations

    def update(self, frame: StereoFrame) -> PoseEstimate:
        """Evolve on this frame and return the best pose (refined), judged.

        Raises :class:`~vergence.errors.ImageError` for a malformed frame (wrong shape or
        dtype); a frame without the marker (e.g. all black) gives ``valid=False``.
        """
        t0 = time.perf_counter()
        reusing = getattr(self.model, "prepare_reusing", None)
        ctx = reusing(frame, self._scores) if reusing is not None else self.model.prepare(frame)
        t1 = time.perf_counter()
        self.last_generations = self.evolve(ctx)
        t2 = time.perf_counter()
        est = self._estimate(ctx, frame.t)
        self.last_timing = {"prepare": t1 - t0, "ga": t2 - t1,
                            "refine": self._refine_s, "judge": time.perf_counter() - t2 - self._refine_s}
        return est

    # -- GA ---------------------------------------------------------------------------
    def _evaluator(self, ctx: Any) -> Any:
        model = self.model

        def evaluate(poses: F64, out: F64) -> None:
            model.evaluate(ctx, poses, out)

        return evaluate

    def evolve(self, ctx: Any) -> int:
        """Run this frame's generations on a prepared context; returns how many ran (in one
        compiled call when the model has a fast path, ``fast_evolve``)."""
        budget = self.config.time_budget_s
        if budget is not None and self.config.refine:
            budget = max(1e-4, budget - self._refine_s)
        fast = getattr(self.model, "fast_evolve", None)
        return self.ga.evolve(self._evaluator(ctx), budget,
                              fast=fast(ctx) if fast is not None else None)

    def step(self, ctx: Any) -> None:
        """One generation on a prepared context."""
        self.ga.step(self._evaluator(ctx))

    # -- output -----------------------------------------------------------------------
    def best_pose(self) -> F64:
        """(7,) best pose (x, y, z, qw, qx, qy, qz) of the GA's last evaluation."""
        p: F64 = self.genome.values_to_poses(self.ga.best_values()[None])[0]
        return p

    def _estimate(self, ctx: Any, t: float) -> PoseEstimate:
        cfg = self.config
        genome = self.genome
        values = self.ga.best_values()
        pose = genome.values_to_poses(values[None])[0]
        fit = self.ga.best_fitness
        proposed = self._propose(ctx, pose, fit)
        if proposed is not None:
            pose, fit = proposed
            values = genome.pose_params(pose[None])[0, genome.index]
        self._refine_s = 0.0
        self.last_refined = False
        if cfg.refine and fit >= cfg.min_refine_fitness:
            tr = time.perf_counter()
            ref = self.model.refine(ctx, values, genome.values_to_poses)
            if ref is not None:
                f_ref = np.empty(1)
                self.model.evaluate(ctx, ref.pose[None], f_ref)
                if f_ref[0] >= fit - cfg.refine_tolerance:
                    values, pose, fit = ref.values, ref.pose, float(f_ref[0])
                    self.last_refined = True
            self._refine_s = time.perf_counter() - tr
        edge = genome.on_edge(values, cfg.edge_frac)
        valid, reason = self._judge(ctx, pose, fit, edge)
        self._next_frame(pose, fit, valid, bool(edge),
                         carry=(self.last_refined and valid) or proposed is not None)
        return PoseEstimate(
            t=float(t),
            position=pose[:3].copy(),
            quat=quat_canonical(pose[3:7]),
            fitness=float(fit),
            valid=bool(valid),
            reason=reason,
        )

    #: how much fitter than the GA's best a model proposal must be to replace it
    propose_margin = 0.02

    def _may_propose(self) -> bool:
        """Proposals only when the whole orientation is searched (the marker model proposes
        turned poses)."""
        return self.window.follows_orientation

    def _propose(self, ctx: Any, pose: F64, fit: float) -> tuple[F64, float] | None:
        """The model's fittest proposal if it beats the GA's partial match by
        ``propose_margin``."""
        cfg = self.config
        if not (cfg.propose and self._may_propose()
                and cfg.propose_below > fit >= cfg.min_refine_fitness):
            return None
        cand = np.ascontiguousarray(self.model.propose(ctx, pose))
        if not cand.shape[0]:
            return None
        fc = np.empty(cand.shape[0])
        self.model.evaluate(ctx, cand, fc)
        k = int(np.argmax(fc))
        return (cand[k], float(fc[k])) if fc[k] > fit + self.propose_margin else None

    def _judge(self, ctx: Any, pose: F64, fit: float, edge: list[str]) -> tuple[bool, str]:
        """Validity and its reason ("" when valid), by ``config.validity``."""
        if self.config.validity == "fitness":
            self.last_evidence = None
            ok = fit >= FITNESS_THRESHOLD
            return ok, "" if ok else f"fitness {fit:.3f} < {FITNESS_THRESHOLD}"
        ev = self.model.evidence(ctx, pose)
        self.last_evidence = ev
        reasons = []
        if edge:
            reasons.append(f"on the search window's edge ({', '.join(edge)})")
        if not ev.valid:
            reasons.append(ev.reason)
        return not reasons, "; ".join(reasons)

    def _next_frame(self, pose: F64, fit: float, valid: bool, edge: bool, carry: bool) -> None:
        """Prepare the next frame: move the window, carry the refined/proposed pose into the
        population, restart a population stuck on a wrong optimum, remember the last valid
        pose while the target is lost."""
        cfg = self.config
        matched = fit >= cfg.min_refine_fitness
        improving = fit > self._prev_best + 0.02 or self._since_start < 3
        self._prev_best = fit
        self._since_start += 1
        new = self.window.update(valid, pose, at_edge=edge and matched,
                                 searching=matched or improving)
        self.ga.set_genome(new)
        if carry:
            self.ga.inject(new.pose_params(pose[None])[0, new.index], fit)
        if valid:
            self._last_valid = pose.copy()
            self._streak = []
            return
        if cfg.validity != "evidence":
            return
        self._streak.append(fit)
        n = cfg.restart_after
        if n and len(self._streak) >= n and max(self._streak[-n + 1:]) - self._streak[-n] < 0.02:
            # a fresh start in a window of the configured size around where it is now: a
            # population stuck on a distractor has grown the window to max_scale meanwhile,
            # where a random population seldom finds the marker (4 of 30 seeds did not lock
            # within 12 frames on the distractor scene of tests/test_rmga_closed_loop.py,
            # none with this)
            self.ga.set_genome(self.window.rescale(1.0))
            self.ga.restart()
            self._streak = []
            self._since_start = 0
            self.restarts += 1
        if self._last_valid is not None:
            new = self.ga.genome
            # memory: the last valid pose stays an elite while the target is lost, so a
            # target that comes back where it was is re-locked at once, however wide the
            # window has grown meanwhile
            self.ga.inject(new.pose_params(self._last_valid[None])[0, new.index], 1.0)
