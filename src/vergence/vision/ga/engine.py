"""The real-time multi-step GA itself (seed 000 Sect. 2.1 and Fig. 4, seed 001 Fig. 3).

Per video frame (33 ms) the population — carried over from the previous frame, never
restarted — evolves a few generations on the new image pair, and the best individual is
output:

1. *Evaluation*: fitness of every individual, one call for the whole population (the search
   model's kernel, :mod:`vergence.vision.ga.model`).
2. *Sort* from high to low fitness (stable: ties keep their order).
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
is spent (real-time mode), always at least one.

Compiled end to end. The population (bits packed into uint64 words,
:meth:`GenomeSpec.pack <vergence.vision.ga.genome.GenomeSpec.pack>`), its fitness, the
scratch buffers, the decoding parameters of the genome and the state of the GA's own random
generator (:mod:`vergence.vision.ga.prng`) are one tuple of arrays,
:attr:`RealTimeGA.arrays`; two compiled functions work on it: :func:`begin_generation`
(breed the next generation from the last ranking, unless the population is fresh, and decode
it to poses) and :func:`end_generation` (sort by the fitness the model wrote, count).
Crossover is a masked select of whole words; mutation draws the gap to the next flipped bit
(:func:`~vergence.vision.ga.prng.geometric`) instead of one number per bit: ≈ 0.02 x 72 x 54
≈ 78 draws per generation of 60 instead of 3900, the same Bernoulli(p) flips in
distribution. A search model evaluates in between:

* any model: ``evaluate(poses, out)``, a Python callable, once per generation
  (:meth:`RealTimeGA.step`);
* a model with a compiled fast path (``fast_evolve`` in :mod:`vergence.vision.ga.model`):
  one call per frame runs all its generations, begin → the model's kernel → end, inside
  numba (:meth:`RealTimeGA.evolve` with ``fast``). Both give the same numbers.

The GA knows genomes and fitness values only; :class:`~vergence.vision.rmga.RMGATracker`
binds it to a search model and a frame. :meth:`RealTimeGA.set_genome` moves the population
into a new search window (the window that follows the target), :meth:`RealTimeGA.inject`
puts a refined pose back into it so the next frame starts from there.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from vergence.vision.ga.genome import GenomeSpec, decode_words
from vergence.vision.ga.prng import below, geometric, next_u64, seed_state

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]
Evaluate = Callable[[F64, F64], None]
GAArrays = tuple[Any, ...]
"""The GA's state as the compiled functions take it (see :meth:`RealTimeGA.arrays`)."""
FastEvolve = Callable[[GAArrays, int], None]
"""A model's compiled frame: run ``n`` generations on the arrays (``fast_evolve``)."""

# fields of the state vector (int64) in the arrays tuple
_FRESH, _GENERATIONS, _EVALUATIONS = 0, 1, 2


@dataclass(frozen=True)
class GAParams:
    """Population and operators of :class:`RealTimeGA`."""

    population: int = 60
    generations_per_frame: int = 10
    time_budget_s: float | None = None
    mutation_rate: float = 0.02
    elite: int = 2
    survive: float = 0.5
    immigrants: int = 4

    def problems(self) -> list[str]:
        """Every invalid field, in words (empty when all are fine)."""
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
        return errors


class RealTimeGA:
    """A population of bit-string individuals over a :class:`GenomeSpec`, evolved per frame."""

    def __init__(self, params: GAParams, genome: GenomeSpec, seed: int = 0) -> None:
        bad = params.problems()
        if bad:
            raise ValueError("invalid GA parameters: " + "; ".join(bad))
        self.params = params
        self.genome = genome
        self.reset(seed)

    def reset(self, seed: int, genome: GenomeSpec | None = None) -> None:
        """Fresh random population (seeded: same seed → same run)."""
        if genome is not None:
            self.genome = genome
        n = self.params.population
        self.rng = np.random.default_rng(seed)
        self._words = self.genome.pack(self.genome.random(self.rng, n))
        self.fitness: F64 = np.zeros(n)
        self._state = np.zeros(3, dtype=np.int64)
        self._state[_FRESH] = 1
        self._prng = seed_state(self.rng)
        self._pack()

    def _pack(self) -> None:
        """(Re)build :attr:`arrays` around the current population and genome."""
        p, g = self.params, self.genome
        n, nw = self._words.shape
        rate = p.mutation_rate
        self.arrays: GAArrays = (
            self._words, self.fitness, np.empty((n, nw), dtype=np.uint64), np.empty(n),
            np.empty(n, dtype=np.int64), np.empty((n, 7)), self._state, self._prng,
            np.array([max(2, p.elite, round(n * p.survive)), p.elite, p.immigrants, g.bits,
                      int(g.gray), g.length], dtype=np.int64),
            np.array([rate, math.log1p(-rate) if rate > 0 else 0.0]),
            np.ascontiguousarray(g.index, dtype=np.intp), np.ascontiguousarray(g.lo),
            np.ascontiguousarray(g.step), np.ascontiguousarray(g._fixed),
            np.ascontiguousarray(g._qc),
        )  # fmt: skip
        """The state the compiled functions take: packed population (n, words) uint64,
        fitness (n,), breeding scratch, sort scratch, order, poses (n, 7), counters (fresh,
        generations, evaluations), generator state, integer parameters (n_keep, elite,
        immigrants, bits per gene, gray, bits per individual), (rate, ln(1 − rate)), and the
        genome's decoding arrays (index, lo, step, fixed parameters, orientation centre).
        The fitness array is :attr:`fitness` itself."""

    @property
    def population(self) -> U8:
        """(n, length) bits of the population, best first after a generation (a copy)."""
        return self.genome.unpack(self._words)

    @population.setter
    def population(self, bits: U8) -> None:
        words = self.genome.pack(bits)
        if words.shape == self._words.shape:
            self._words[:] = words
        else:
            self._words = words
            self._pack()

    @property
    def generations(self) -> int:
        """Generations run since the last reset."""
        return int(self._state[_GENERATIONS])

    @property
    def evaluations(self) -> int:
        """Fitness evaluations since the last reset."""
        return int(self._state[_EVALUATIONS])

    def evolve(
        self, evaluate: Evaluate, budget_s: float | None = None, fast: FastEvolve | None = None
    ) -> int:
        """Run this frame's generations; returns how many ran. ``budget_s`` overrides the
        configured time budget (None: the configured one). ``fast``: the model's compiled
        frame (same numbers as ``evaluate``; all generations in one call when there is no
        time budget)."""
        budget = self.params.time_budget_s if budget_s is None else budget_s
        if budget is None:
            n = self.params.generations_per_frame
            if fast is not None:
                fast(self.arrays, n)
            else:
                for _ in range(n):
                    self.step(evaluate)
            return n
        t0 = time.perf_counter()
        g = 0
        while True:
            if fast is not None:
                fast(self.arrays, 1)
            else:
                self.step(evaluate)
            g += 1
            el = time.perf_counter() - t0
            if el + el / g > budget:
                return g

    def step(self, evaluate: Evaluate) -> None:
        """One generation: (breed from the last ranking,) evaluate, sort."""
        poses, fitness = begin_generation(self.arrays)
        evaluate(poses, fitness)
        end_generation(self.arrays)

    # -- window and refinement ------------------------------------------------------------
    def set_genome(self, genome: GenomeSpec) -> None:
        """Move the population into a new search window: every individual keeps its pose
        (re-encoded, to the new quantisation); those outside the new window are replaced by
        random ones. Fitness values stay (they are of the last frame's image anyway)."""
        if genome == self.genome:
            return
        poses = self.genome.poses_fast(self.population)
        vals = genome.pose_params(poses)[:, genome.index]
        outside = ((vals < genome.lo) | (vals > genome.hi)).any(axis=1)
        bits = genome.encode(vals)
        if outside.any():
            bits[outside] = genome.random(self.rng, int(outside.sum()))
            self.fitness[outside] = 0.0
        self.genome = genome
        self._words = genome.pack(bits)
        self._pack()
        _sort(self.arrays)

    def restart(self) -> None:
        """A fresh random population in the current window (the generators go on)."""
        self.population = self.genome.random(self.rng, self.params.population)
        self.fitness[:] = 0.0

    def inject(self, values: F64, fitness: float) -> None:
        """Put an individual with these unknowns' values (and its fitness on this frame) into
        the ranking in place of the worst one; with the best fitness it is an elite next
        frame (elites are carried into the next generation unchanged and evaluated again)."""
        words = self.genome.pack(self.genome.encode(np.asarray(values, dtype=np.float64)[None]))
        self._words[1:] = self._words[:-1].copy()
        self._words[0] = words[0]
        self.fitness[1:] = self.fitness[:-1].copy()
        self.fitness[0] = fitness
        _sort(self.arrays)

    # -- output ---------------------------------------------------------------------------
    def best_values(self) -> F64:
        """Values of the unknowns of the best individual of the last evaluation."""
        v: F64 = self.genome.decode(self.genome.unpack(self._words[:1]))[0]
        return v

    @property
    def best_fitness(self) -> float:
        return float(self.fitness[0])


# -- compiled generation ------------------------------------------------------------------
_ONES = np.uint64(0xFFFFFFFFFFFFFFFF)


@njit(cache=True, nogil=True)
def begin_generation(ga: GAArrays) -> tuple[F64, F64]:  # pragma: no cover - compiled
    """Breed the next generation from the last ranking (not on a fresh population) and
    decode it; returns ``(poses, fitness)``: the (n, 7) poses to evaluate and the (n,)
    array the model writes their fitness into. Then call :func:`end_generation`."""
    pop, fit, nxt, poses, state, ip = ga[0], ga[1], ga[2], ga[5], ga[6], ga[8]
    if state[_FRESH] == 0:
        _breed(pop, ip[5], ip[0], ip[1], ip[2], ga[9][0], ga[9][1], ga[7], nxt)
        for i in range(pop.shape[0]):
            for w in range(pop.shape[1]):
                pop[i, w] = nxt[i, w]
    state[_FRESH] = 0
    decode_words(pop, ip[3], ip[4] != 0, ga[10], ga[11], ga[12], ga[13], ga[14], poses)
    return poses, fit


@njit(cache=True, nogil=True)
def end_generation(ga: GAArrays) -> None:  # pragma: no cover - compiled
    """Rank the evaluated generation (best first) and count it."""
    _sort(ga)
    state = ga[6]
    state[_GENERATIONS] += 1
    state[_EVALUATIONS] += ga[0].shape[0]


@njit(cache=True, nogil=True)
def _sort(ga: GAArrays) -> None:  # pragma: no cover - compiled
    """Population and fitness sorted by decreasing fitness, stable (ties keep their order,
    NaN ranks last)."""
    pop, fit, nxt, key = ga[0], ga[1], ga[2], ga[3]
    n = fit.shape[0]
    for i in range(n):
        key[i] = -fit[i] if not math.isnan(fit[i]) else math.inf
    order = np.argsort(key, kind="mergesort")
    for i in range(n):
        key[i] = fit[order[i]]
        for w in range(pop.shape[1]):
            nxt[i, w] = pop[order[i], w]
    for i in range(n):
        fit[i] = key[i]
        for w in range(pop.shape[1]):
            pop[i, w] = nxt[i, w]


@njit(cache=True, nogil=True, inline="always")
def _span_mask(lo: int, hi: int) -> np.uint64:  # pragma: no cover - compiled
    """Bits ``[lo, hi)`` of a word, most significant first (bounds clipped to 0..64)."""
    lo = min(max(lo, 0), 64)
    hi = min(max(hi, 0), 64)
    a = _ONES >> np.uint64(lo) if lo < 64 else np.uint64(0)
    b = _ONES >> np.uint64(hi) if hi < 64 else np.uint64(0)
    return a ^ b


@njit(cache=True, nogil=True)
def _breed(
    pop: NDArray[np.uint64], L: int, n_keep: int, elite: int, immigrants: int, rate: float,
    log1m_rate: float, s: NDArray[np.uint64], out: NDArray[np.uint64],
) -> None:  # pragma: no cover - compiled
    """Next generation from a packed population (``L`` bits each) sorted best first (seed
    000 Fig. 4).

    Rows ``[0, elite)``: elite copies; then children of two random parents among the best
    ``n_keep`` (two-point crossover: the bits ``[c1, c2)`` from the second parent); bit
    flips with probability ``rate`` over all children's bits, at gaps drawn from the
    geometric distribution; the last ``immigrants`` rows are uniformly random.
    """
    n, nw = pop.shape
    for i in range(elite):
        for w in range(nw):
            out[i, w] = pop[i, w]
    n_child = n - immigrants
    for i in range(elite, n_child):
        a = below(s, n_keep)
        p = below(s, n_keep)
        c1 = below(s, L + 1)
        c2 = below(s, L + 1)
        if c1 > c2:
            c1, c2 = c2, c1
        for w in range(nw):
            m = _span_mask(c1 - 64 * w, c2 - 64 * w)
            out[i, w] = (pop[a, w] & ~m) | (pop[p, w] & m)
    if rate > 0.0:
        total = (n_child - elite) * L
        k = geometric(s, log1m_rate, total)
        while k < total:
            i = elite + k // L
            b = k % L
            out[i, b >> 6] ^= np.uint64(1) << np.uint64(63 - (b & 63))
            k += 1 + geometric(s, log1m_rate, total)
    tail = _span_mask(0, L - 64 * (nw - 1))
    for i in range(n_child, n):
        for w in range(nw):
            out[i, w] = next_u64(s)
        out[i, nw - 1] &= tail
