"""Real-time multi-step GA (RM-GA) pose tracker (seed 000 Sect. 2.1 and Fig. 4, seed 001 Fig. 3).

Per video frame (33 ms) the population — carried over from the previous frame, never
restarted — evolves a few generations on the new image pair, and the best individual is
output:

1. *Evaluation*: fitness F(ψ) of every individual (seed 000 eq. 2), one kernel call for the
   whole population (:func:`vergence.vision.fitness.fitness_numba`).
2. *Sort* from high to low fitness.
3. *Obsolete* the weak: only the best ``survive`` fraction may be parents.
4. *Crossover and mutation*: children of two random survivors by two-point crossover of the
   bit strings, then independent bit flips with probability ``mutation_rate``.
5. *Elitism*: the ``elite`` best are copied unchanged (seed 001: "the elitist model"), so
   the output can only get worse when the image changes, never by the GA's own doing.
6. *Immigrants*: ``immigrants`` fresh random individuals per generation (a vergence
   addition) so the GA finds the marker again after it was out of view or the population
   collapsed on a local optimum.

The first generation is random over the search window, so the tracker locks on by itself.
With ``time_budget_s=None`` every frame gets exactly ``generations_per_frame`` generations
(deterministic, for studies and tests); otherwise generations run until the wall-clock budget
is spent (real-time mode, e.g. 0.030 s of the 33 ms frame), always at least one.
An estimate with F < :data:`~vergence.vision.tracker.FITNESS_THRESHOLD` is marked invalid
(seed 000 Sect. 4: feedback is cut below 0.1).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from vergence.spatial import eps_to_quat, quat_canonical
from vergence.vision.color import HueScorer
from vergence.vision.fitness import FitnessContext, fitness_numba
from vergence.vision.frame import StereoFrame
from vergence.vision.genome import DESIRED_RELATION, DOF_NAMES, GenomeSpec, _default_ranges
from vergence.vision.models import SearchModel
from vergence.vision.tracker import FITNESS_THRESHOLD, PoseEstimate

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]


@dataclass(frozen=True)
class RMGAConfig:
    """Settings of :class:`RMGATracker`. Ranges/fixed values in Σ_ref (m, quaternion ε)."""

    population: int = 60
    generations_per_frame: int = 10
    time_budget_s: float | None = None
    ranges: tuple[tuple[float, float], ...] = field(default_factory=_default_ranges)
    unknown: tuple[str, ...] = DOF_NAMES
    fixed: tuple[float, ...] = DESIRED_RELATION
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
    model: SearchModel = field(default_factory=SearchModel)
    scorer: HueScorer | None = None
    """Hue scorer; None = :class:`HueScorer` for the model's marker."""

    def __post_init__(self) -> None:
        errors = []
        if self.population < 4:
            errors.append(f"population must be >= 4, got {self.population}")
        if self.generations_per_frame < 1:
            errors.append(f"generations_per_frame must be >= 1, got {self.generations_per_frame}")
        if self.time_budget_s is not None and not self.time_budget_s > 0:
            errors.append(f"time_budget_s must be > 0 or None, got {self.time_budget_s}")
        if not 0.0 <= self.mutation_rate <= 0.5:
            errors.append(f"mutation_rate must be in [0, 0.5], got {self.mutation_rate}")
        if not 0 <= self.elite < self.population:
            errors.append(f"elite must be in [0, population), got {self.elite}")
        if not 0 <= self.immigrants <= self.population - self.elite - 1:
            errors.append("immigrants must leave room for at least one child per generation")
        if not 0.0 < self.survive <= 1.0:
            errors.append(f"survive must be in (0, 1], got {self.survive}")
        if errors:
            raise ValueError("invalid RMGAConfig: " + "; ".join(errors))
        self.genome  # validates unknown / ranges / fixed / bits  # noqa: B018

    @property
    def genome(self) -> GenomeSpec:
        return GenomeSpec(self.unknown, self.ranges, self.fixed, self.bits, self.gray)


class RMGATracker:
    """RM-GA model-based stereo pose tracker (a :class:`~vergence.vision.tracker.PoseTracker`)."""

    name = "rmga"

    def __init__(self, config: RMGAConfig | None = None) -> None:
        self.config = config or RMGAConfig()
        self.genome = self.config.genome
        self.scorer = self.config.scorer or HueScorer.for_marker(self.config.model.marker)
        self._L = self.genome.length
        self._pos = np.arange(self._L)
        self.reset(self.config.seed)

    # -- protocol ---------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Fresh random population (seeded: same seed → same run)."""
        self.rng = np.random.default_rng(self.config.seed if seed is None else seed)
        self.population: U8 = self.genome.random(self.rng, self.config.population)
        self.fitness: F64 = np.zeros(self.config.population)
        self._poses: F64 = np.empty((self.config.population, 6))
        self._fresh = True
        self.generations = 0
        """Generations run since the last reset."""
        self.evaluations = 0
        """Fitness evaluations since the last reset."""
        self.last_generations = 0
        """Generations run on the last frame."""

    def update(self, frame: StereoFrame) -> PoseEstimate:
        """Evolve on this frame and return the best individual's pose.

        Raises :class:`~vergence.errors.ImageError` for a malformed frame (wrong shape or
        dtype); a frame without the marker (e.g. all black) gives ``valid=False``.
        """
        ctx = FitnessContext.from_frame(frame, self.config.model, self.scorer)
        self.last_generations = self.evolve(ctx)
        return self.best_estimate(frame.t)

    # -- GA ---------------------------------------------------------------------------
    def evolve(self, ctx: FitnessContext) -> int:
        """Run this frame's generations on a prepared context; returns how many ran."""
        cfg = self.config
        t0 = time.perf_counter()
        g = 0
        while True:
            self.step(ctx)
            g += 1
            if cfg.time_budget_s is None:
                if g >= cfg.generations_per_frame:
                    break
            else:
                el = time.perf_counter() - t0
                if el + el / g > cfg.time_budget_s:
                    break
        return g

    def step(self, ctx: FitnessContext) -> None:
        """One generation: (breed from the last ranking,) evaluate, sort."""
        if not self._fresh:
            self.population = self._breed()
        self._fresh = False
        poses = self.genome.to_poses_fast(self.population, out=self._poses)
        fitness_numba(poses, ctx, out=self.fitness)
        order = np.argsort(-self.fitness, kind="stable")
        self.population = self.population[order]
        self.fitness = self.fitness[order]
        self.generations += 1
        self.evaluations += self.population.shape[0]

    def _breed(self) -> U8:
        cfg = self.config
        n = self.population.shape[0]
        n_keep = max(2, cfg.elite, round(n * cfg.survive))
        out = np.empty_like(self.population)
        _breed_kernel(
            self.population, n_keep, cfg.elite, cfg.immigrants, cfg.mutation_rate, self.rng, out
        )
        return out

    # -- output -----------------------------------------------------------------------
    def best_pose(self) -> F64:
        """(6,) best pose (x, y, z, ε1, ε2, ε3) of the last evaluation."""
        p: F64 = self.genome.to_poses(self.population[:1])[0]
        return p

    def best_estimate(self, t: float) -> PoseEstimate:
        p = self.best_pose()
        f = float(self.fitness[0])
        return PoseEstimate(
            t=float(t),
            position=p[:3].copy(),
            quat=quat_canonical(eps_to_quat(p[3:])),
            fitness=f,
            valid=bool(f >= FITNESS_THRESHOLD),
        )


@njit(cache=True)
def _breed_kernel(
    pop: U8,
    n_keep: int,
    elite: int,
    immigrants: int,
    rate: float,
    rng: np.random.Generator,
    out: U8,
) -> None:  # pragma: no cover - compiled
    """Next generation from a population sorted best first (seed 000 Fig. 4).

    Rows ``[0, elite)``: elite copies; then children of two random parents among the best
    ``n_keep`` (two-point crossover: the segment ``[c1, c2)`` from the second parent), with
    bit-flip mutation; the last ``immigrants`` rows are uniformly random.
    """
    n, L = pop.shape
    for i in range(elite):
        for b in range(L):
            out[i, b] = pop[i, b]
    for i in range(elite, n - immigrants):
        a = rng.integers(0, n_keep)
        p = rng.integers(0, n_keep)
        c1 = rng.integers(0, L + 1)
        c2 = rng.integers(0, L + 1)
        if c1 > c2:
            c1, c2 = c2, c1
        for b in range(L):
            v = pop[p, b] if c1 <= b < c2 else pop[a, b]
            if rng.random() < rate:
                v ^= 1
            out[i, b] = v
    for i in range(n - immigrants, n):
        for b in range(L):
            out[i, b] = 1 if rng.random() < 0.5 else 0
