"""The marker's hue search model: the first implementation of
:class:`vergence.vision.ga.model.SearchModel` (seed 000 Sect. 2, eq. 1-2).

* ``prepare``: hue score planes of both images (:mod:`.color`) and the rig's cameras
  (:class:`~vergence.vision.hue.fitness.FitnessContext`);
* ``evaluate``: the 180-point fitness of eq. 2 (:func:`~vergence.vision.hue.fitness.fitness_numba`);
  ``fast_evolve``: the same kernel inside the GA's compiled frame
  (:func:`~vergence.vision.hue.fitness.evolve_frame`);
* ``refine``: least squares on the balls' sub-pixel outlines in both images (:mod:`.refine`);
* ``evidence``: per image and per ball, (1) the share of the inner circles on the ball's
  colour (``inner``) and of the inner points inside the image (``in_view``), and (2) how
  well the ball's predicted outline fits the edges found around it (:func:`.refine.outline_fit`:
  at least a third of the rays find an edge, median distance ≤ ``max_outline_px``). A pose is
  valid only if in *both* images *every* ball is seen and all outlines but at most
  ``max_bad_outlines`` (one) fit: one matched ball of three (F ≈ 0.33), one camera that sees
  nothing (F ≈ 0.5 at best), or a pose ≥ ~8 mm off whose circles still overlap the balls
  (F ≈ 0.6-0.8, ``inner`` 0.7-0.9, while every outline is 2-4 px away) is not a pose.
  Measured on rendered frames (``benchmarks/rmga_acceptance.py``, part G: clean, dim,
  lens, clutter, world-frame rig): at the true pose ``inner`` ≥ 0.98 and the second-worst of
  the six outline medians ≤ 0.3 px; 20 mm deeper, ``inner`` 0.70-0.75 (still "seen") but the
  second-worst outline ≥ 2.7 px; 6 mm sideways ≥ 4 px. The rings are not used for validity:
  a same-coloured object touching a ball puts its ring on colour (up to 0.8) at the true
  pose, while its outline's robust median is not fooled by that.
  In a position search (orientation held, not searched) a pose that fails *only* the outline
  test is judged again after a 6-DoF polish on the outlines that may turn the marker by up to
  ``max_turn_deg`` (10°) but move it by no more than ``max_turn_shift_m`` (2 mm): a lagging
  hand turns the real marker a few degrees away from the held orientation, and then the
  outlines miss although the position is right (seed 002's lateral motion at ω = 1 rad/s:
  192 of 240 frames valid without the polish, 238 with it; docs/results.md). The estimate
  keeps the held orientation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from vergence.spatial import quat_mul, quat_to_R, skew
from vergence.vision.frame import StereoFrame
from vergence.vision.ga.engine import FastEvolve, GAArrays
from vergence.vision.ga.model import Evidence, Refined
from vergence.vision.hue.color import HueScorer
from vergence.vision.hue.fitness import (
    FitnessContext,
    ScoreBuffer,
    evidence,
    evolve_frame,
    fitness_numba,
)
from vergence.vision.hue.refine import RefineSettings, outline_fit, refine
from vergence.vision.hue.sampling import MarkerSampling

F64 = NDArray[np.float64]
SIDES = ("left", "right")


@dataclass(frozen=True)
class MarkerHueModel:
    """Hue model of a coloured-ball marker (settings only; per-frame data in the context)."""

    sampling: MarkerSampling = field(default_factory=MarkerSampling)
    scorer: HueScorer | None = None
    """Hue scorer; None = :class:`HueScorer` for the sampling's marker."""
    refinement: RefineSettings = field(default_factory=RefineSettings)
    min_inner: float = 0.5
    min_in_view: float = 0.75
    orientation_known: bool = False
    """The marker's orientation is given, not searched (3-DoF position search, as in the
    seeds' studies): then a ball outside an image is no evidence against a pose in which at
    least :attr:`min_balls_in_both` balls are seen in both images (two triangulated balls pin
    the position; a fixed head's outer ball leaves its images whenever the target comes
    close). With orientation searched every ball must be in view, since a turn about the
    other two balls' axis is only pinned by the third."""
    min_balls_in_both: int = 2
    max_outline_px: float = 1.0
    """Largest median distance (px) of a ball's outline from the edges found around it."""
    min_edges: float = 1.0 / 3.0
    """Smallest share of a ball's rays that must find an edge."""
    max_bad_outlines: int = 1
    """Outlines (ball, image) that may fail the outline test in a valid pose: one ball in
    front of an object of its own colour shows no outline on that side, yet the five other
    outlines pin the pose; a pose 20 mm off moves every outline (a turn about two balls'
    axis moves the third ball in both images), failing at least two."""
    pair_turns: int = 24
    """Turns about each ball pair's axis that :meth:`propose` offers (every 15°)."""
    max_refine_rms_px: float = 1.5
    """A refinement whose inlier residual RMS is larger than this is not used."""
    max_turn_deg: float = 10.0
    """Position search (:attr:`orientation_known`): the orientation held is the desired
    relation's, from which a lagging hand turns the real marker by a few degrees; then the
    outlines miss although the position is right. A pose that fails *only* the outline test
    is therefore judged again after a 6-DoF polish on the outlines (:meth:`turned`): it is
    valid if that polished pose, turned by at most this angle and moved by at most
    :attr:`max_turn_shift_m`, passes every test (the estimate keeps the held orientation and
    position; the evidence's ``detail`` is the polished pose's). 0 turns this off."""
    max_turn_shift_m: float = 0.002
    """Largest move of the position in that polish: a pose whose *position* is off (20 mm
    deep, 6 mm sideways) needs far more to fit its outlines and stays refused."""

    def __post_init__(self) -> None:
        if self.scorer is None:
            object.__setattr__(self, "scorer", HueScorer.for_marker(self.sampling.marker))
        if not (self.max_turn_deg >= 0 and self.max_turn_shift_m >= 0):
            raise ValueError("max_turn_deg and max_turn_shift_m must be >= 0, got "
                             f"{self.max_turn_deg}, {self.max_turn_shift_m}")
        for name in ("min_inner", "min_in_view", "min_edges"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")

    @property
    def name(self) -> str:
        return "marker-hue"

    def _scorer(self) -> HueScorer:
        assert self.scorer is not None
        return self.scorer

    def prepare(self, frame: StereoFrame) -> FitnessContext:
        return FitnessContext.from_frame(frame, self.sampling, self._scorer())

    def prepare_reusing(self, frame: StereoFrame, buffer: ScoreBuffer) -> FitnessContext:
        """:meth:`prepare` into a tracker's own buffer (:class:`ScoreBuffer`: same scores,
        fewer bytes written); the context of the buffer's last frame is overwritten."""
        return FitnessContext.from_frame(frame, self.sampling, self._scorer(), reuse=buffer)

    def evaluate(self, ctx: FitnessContext, poses: F64, out: F64) -> None:
        fitness_numba(poses, ctx, out=out)

    def fast_evolve(self, ctx: FitnessContext) -> FastEvolve:
        """The compiled frame (:mod:`vergence.vision.ga.model`, item 6): all of a frame's
        generations, breeding and this model's kernel, in one numba call."""

        def run(ga: GAArrays, generations: int) -> None:
            evolve_frame(ctx, ga, generations)

        return run

    def evidence(self, ctx: FitnessContext, pose: F64) -> Evidence:
        P = np.asarray(pose, dtype=np.float64).reshape(7)
        if not np.isfinite(P).all() or not np.linalg.norm(P[3:7]) > 1e-12:
            return Evidence(False, "pose not finite (or a zero quaternion)")
        ev, outline_only = self._evidence(ctx, P)
        if ev.valid or not outline_only or not self.orientation_known or self.max_turn_deg <= 0:
            return ev
        turned = self.turned(ctx, pose)
        if turned is None:
            return ev
        ev2, _ = self._evidence(ctx, turned)  # its detail: the polished pose's
        return ev2 if ev2.valid else ev

    def turned(self, ctx: FitnessContext, pose: F64) -> F64 | None:
        """``pose`` polished in position *and* orientation on the balls' outlines
        (:func:`.refine.refine` with six unknowns: a position step and the vector part of a
        turn applied to the pose's quaternion), or None when the polish fails, turns the
        marker by more than :attr:`max_turn_deg` or moves it by more than
        :attr:`max_turn_shift_m`."""
        P = np.asarray(pose, dtype=np.float64).reshape(7)
        n = float(np.linalg.norm(P[3:7]))
        if not np.isfinite(P).all() or not n > 1e-12:
            return None
        q0 = P[3:7] / n

        def to_poses(v: F64) -> F64:
            e = v[:, 3:6]
            w = np.sqrt(np.clip(1.0 - np.sum(e * e, axis=1), 0.0, 1.0))
            q = quat_mul(np.vstack([w, e.T]), q0[:, None]).T
            return np.ascontiguousarray(np.column_stack([P[:3] + v[:, :3], q]))

        r = refine(ctx, np.zeros(6), to_poses, self.refinement)
        if r is None or not r.rms_px <= self.max_refine_rms_px:
            return None
        turn = 2.0 * np.degrees(np.arcsin(min(1.0, float(np.linalg.norm(r.values[3:6])))))
        shift = float(np.linalg.norm(r.values[:3]))
        if not (turn <= self.max_turn_deg and shift <= self.max_turn_shift_m):
            return None  # also when NaN
        return np.asarray(r.pose, dtype=np.float64)

    def _evidence(self, ctx: FitnessContext, pose: F64) -> tuple[Evidence, bool]:
        """The evidence at ``pose`` as it is, and whether it failed on outlines alone."""
        ev = evidence(pose, ctx)[0]  # (2, n_balls, 4)
        count, med, _ = outline_fit(ctx, pose, self.refinement)
        need = self.min_edges * self.refinement.rays
        balls = self.sampling.marker.balls
        problems = []
        outlines = []
        out_of_view = []
        for c, side in enumerate(SIDES):
            if all(ev[c, k, 0] < self.min_inner for k in range(len(balls))):
                problems.append(f"no ball seen in the {side} image")
                continue
            for k, b in enumerate(balls):
                inner, view = ev[c, k, 0], ev[c, k, 2]
                if view < self.min_in_view:
                    out_of_view.append(f"{b.name} ball out of the {side} image")
                elif inner < self.min_inner:
                    problems.append(f"{b.name} ball not seen in the {side} image "
                                    f"(inner {inner:.2f})")
                elif count[c, k] < need:
                    outlines.append(f"{b.name} ball's outline not found in the {side} image "
                                    f"({count[c, k]} of {self.refinement.rays} edges)")
                elif med[c, k] > self.max_outline_px:
                    outlines.append(f"{b.name} ball's outline off by {med[c, k]:.1f} px in the "
                                    f"{side} image")
        others = len(problems)
        if len(outlines) > self.max_bad_outlines:
            problems.extend(outlines)
        if out_of_view:
            seen_in_both = sum(
                all(ev[c, k, 2] >= self.min_in_view and ev[c, k, 0] >= self.min_inner
                    for c in range(len(SIDES))) for k in range(len(balls)))
            if not (self.orientation_known and seen_in_both >= self.min_balls_in_both):
                problems = out_of_view + problems
        detail = np.concatenate([ev, count[..., None], med[..., None]], axis=-1)
        outline_only = others == 0 and len(problems) == len(outlines) > self.max_bad_outlines
        return Evidence(not problems, "; ".join(problems), detail), outline_only

    def propose(self, ctx: FitnessContext, pose: F64) -> F64:
        """The pose turned about the axis through each pair of balls, every
        ``360 / pair_turns`` degrees: (n_pairs * (pair_turns - 1), 7) poses. A 6-DoF GA that
        has two balls right and the third beside its ball (the marker turned about the
        other two's axis) sits on a wide optimum (F ≈ 0.7) that one of these leaves."""
        P = np.asarray(pose, dtype=np.float64).reshape(7)
        q = P[3:7] / np.linalg.norm(P[3:7])
        c = (quat_to_R(q) @ self.sampling.marker.centers().T).T + P[:3]
        ang = 2.0 * np.pi * np.arange(1, self.pair_turns) / self.pair_turns
        sa, ca = np.sin(ang)[:, None, None], (1.0 - np.cos(ang))[:, None, None]
        out = []
        n = len(c)
        for i in range(n):
            for j in range(i + 1, n):
                axis = (c[j] - c[i]) / np.linalg.norm(c[j] - c[i])
                K = skew(axis)
                Ra = np.eye(3) + sa * K + ca * (K @ K)  # (m, 3, 3) Rodrigues
                pos = c[i] + Ra @ (P[:3] - c[i])
                # the same turn as a quaternion, (cos θ/2, sin θ/2 · axis) ⊗ q, for all θ
                qa = np.column_stack([np.cos(ang / 2), np.sin(ang / 2)[:, None] * axis])
                qt = quat_mul(qa.T, q).T
                qt[qt[:, 0] < 0] *= -1.0
                out.append(np.column_stack([pos, qt]))
        return np.vstack(out)

    def refine(
        self, ctx: FitnessContext, values: F64, to_poses: Callable[[F64], F64]
    ) -> Refined | None:
        r = refine(ctx, values, to_poses, self.refinement)
        if r is None or not r.rms_px <= self.max_refine_rms_px:
            return None
        p0 = to_poses(np.asarray(values, dtype=np.float64)[None])[0]
        if np.linalg.norm(r.pose[:3] - p0[:3]) > self.refinement.max_step_m:
            return None
        return Refined(r.values, r.pose, r.rms_px)

