"""The GA's random numbers inside compiled code: xoshiro256** with its state in an array.

The GA breeds inside numba kernels, once per generation or once per frame. Passing a NumPy
``Generator`` into a numba function costs ≈ 10 µs per call (measured: ~11 µs against 0.7 µs
for 15 array arguments), a fifth of a whole 60-individual generation, so the breeding kernels
draw from their own generator whose whole state is a ``(4,) uint64`` array that lives with the
population: xoshiro256** (Blackman and Vigna, "Scrambled linear pseudorandom number
generators", 2018), period 2²⁵⁶ − 1. It is seeded from a NumPy ``Generator``, so one seed
still fixes the whole run.

* :func:`next_u64` — the next 64 random bits (the state array advances in place);
* :func:`uniform` — a double in [0, 1) from the top 53 bits;
* :func:`below` — an integer in [0, n) for n < 2³² by multiply-shift on the top 32 bits
  (bias ≤ n / 2³², below 2·10⁻⁸ for the GA's n ≤ 1000);
* :func:`geometric` — failures before the first success of Bernoulli(p) trials,
  ``⌊ln U / ln(1 − p)⌋`` with U in (0, 1]: the gap to the next mutated bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

U64 = NDArray[np.uint64]


def seed_state(rng: np.random.Generator) -> U64:
    """A fresh (4,) state drawn from ``rng`` (never all zero)."""
    s = rng.integers(0, np.iinfo(np.uint64).max, size=4, dtype=np.uint64, endpoint=True)
    if not s.any():
        s[0] = np.uint64(0x9E3779B97F4A7C15)
    return s


@njit(cache=True, nogil=True, inline="always")
def _rotl(x: np.uint64, k: int) -> np.uint64:  # pragma: no cover - compiled
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@njit(cache=True, nogil=True)
def next_u64(s: U64) -> np.uint64:  # pragma: no cover - compiled
    """Next 64 bits of xoshiro256** (state ``s`` advances)."""
    result = _rotl(s[1] * np.uint64(5), 7) * np.uint64(9)
    t = s[1] << np.uint64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return result


@njit(cache=True, nogil=True)
def uniform(s: U64) -> float:  # pragma: no cover - compiled
    """Uniform double in [0, 1)."""
    return float(next_u64(s) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, nogil=True)
def below(s: U64, n: int) -> int:  # pragma: no cover - compiled
    """Uniform integer in [0, n), 1 ≤ n < 2³²."""
    return int(((next_u64(s) >> np.uint64(32)) * np.uint64(n)) >> np.uint64(32))


@njit(cache=True, nogil=True)
def geometric(s: U64, log1m_p: float, cap: int) -> int:  # pragma: no cover - compiled
    """Failures before the first success of Bernoulli(p) trials, ``log1m_p = ln(1 − p)``
    (< 0), capped at ``cap`` (a gap past the end of what is mutated)."""
    u = (float(next_u64(s) >> np.uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)  # (0, 1]
    g = math.log(u) / log1m_p
    return cap if g >= cap else int(g)
