"""The RM-GA gene: 6 x 12 bits for (x, y, z, ε1, ε2, ε3) (seed 000 Sect. 2.1, seed 001 Sect. 2.2).

"Top 36 bits with every 12 bits of this gene express the position coordinate of a solid
model, and remainder 36 bits with every 12 bits expresses the orientation" (seed 000); the
ε are the vector part of a unit quaternion (η = sqrt(1 − |ε|²)). Seed 001 searches
−150 ≤ t_x ≤ 150 mm, a 300 mm window in y and z and −0.3 ≤ ε ≤ 0.3 (|ε| = sin(θ/2), so
±0.3 is ±35° about a single axis). vergence centres the default window on the desired
relation (0, −0.100, 0.545) m in Σ_ref (seed 000 eq. 18):

    x −0.15..0.15, y −0.25..0.05, z 0.345..0.845 m, ε1..ε3 −0.3..0.3

Any subset of the six can be unknown (the others are fixed values): seed 000 searches x and
z only. Each unknown takes ``bits`` bits (12: 4096 levels, 0.07 mm over 300 mm). A gene
is plain binary by default like the seeds; ``gray=True`` uses reflected Gray code, where
neighbouring values differ in one bit so a single mutation can always step by one level.

Orientation centre. The ε genes give the orientation *relative to* ``orientation`` (a unit
quaternion ``q_c`` in Σ_ref): ``q = q_c ⊗ q(ε)``. With ``q_c`` = identity (the default, and
the seeds' setting) ε is the absolute orientation in Σ_ref. A window that follows the
target (:mod:`vergence.vision.ga.window`) moves ``q_c`` to the last estimate, so ±0.3 in ε
is always ±35° around where the marker was, whatever its absolute orientation.

Three representations: *bits* (N, length) uint8; *parameters* (N, 6) = (x, y, z, ε1, ε2, ε3)
with the fixed values filled in (what the genes mean); *poses* (N, 7) = (x, y, z, qw, qx, qy,
qz) in Σ_ref (what a search model evaluates). :meth:`GenomeSpec.poses_fast` goes from bits to
poses in one compiled pass. Inside the GA an individual's bits are *packed*, most significant
first, into ``words`` uint64 words (72 bits: 2 words), so crossover is two masked word
operations instead of 72 byte copies (:meth:`GenomeSpec.pack`, :meth:`GenomeSpec.unpack`,
:func:`decode_words`, the GA's hot path).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from vergence.spatial import quat_canonical
from vergence.vision.ga.kernels import eps_quat

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]

DOF_NAMES: tuple[str, ...] = ("x", "y", "z", "e1", "e2", "e3")

#: The desired relation Ed ψ_M (seed 000 eq. 18) in metres / quaternion ε.
DESIRED_RELATION: tuple[float, ...] = (0.0, -0.100, 0.545, 0.0, 0.0, 0.0)

DEFAULT_RANGES: Mapping[str, tuple[float, float]] = {
    "x": (-0.15, 0.15),
    "y": (-0.25, 0.05),
    "z": (0.345, 0.845),
    "e1": (-0.3, 0.3),
    "e2": (-0.3, 0.3),
    "e3": (-0.3, 0.3),
}

IDENTITY_Q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


def _default_ranges() -> tuple[tuple[float, float], ...]:
    return tuple(DEFAULT_RANGES[n] for n in DOF_NAMES)


@dataclass(frozen=True)
class GenomeSpec:
    """Which of the six pose parameters are genes, their ranges, and the fixed values.

    ``ranges``: (lo, hi) for x, y, z, ε1, ε2, ε3 in that order (m, quaternion units).
    ``unknown``: names from :data:`DOF_NAMES` the GA searches. ``fixed``: the value of every
    parameter that is not searched (all six given; the unknown ones are ignored).
    ``orientation``: the centre ``q_c`` the ε are relative to (see the module docstring).
    """

    unknown: tuple[str, ...] = DOF_NAMES
    ranges: tuple[tuple[float, float], ...] = field(default_factory=_default_ranges)
    fixed: tuple[float, ...] = DESIRED_RELATION
    bits: int = 12
    gray: bool = False
    orientation: tuple[float, ...] = IDENTITY_Q

    def __post_init__(self) -> None:
        bad = [n for n in self.unknown if n not in DOF_NAMES]
        if bad or not self.unknown or len(set(self.unknown)) != len(self.unknown):
            raise ValueError(
                f"unknown must be a non-empty subset of {DOF_NAMES} without repeats, "
                f"got {self.unknown}"
            )
        if len(self.ranges) != 6 or any(not (lo < hi) for lo, hi in self.ranges):
            raise ValueError(f"ranges must be 6 (lo, hi) pairs with lo < hi, got {self.ranges}")
        if len(self.fixed) != 6:
            raise ValueError(f"fixed must give all 6 pose parameters, got {len(self.fixed)}")
        if not 1 <= self.bits <= 30:
            raise ValueError(f"bits per gene must be 1..30, got {self.bits}")
        q = np.asarray(self.orientation, dtype=np.float64)
        if q.shape != (4,) or not np.isfinite(q).all() or np.linalg.norm(q) < 1e-9:
            raise ValueError(f"orientation must be a quaternion (w, x, y, z), got {self.orientation}")
        object.__setattr__(self, "orientation", tuple(float(v) for v in quat_canonical(q)))
        # keep the search order canonical (x, y, z, e1, e2, e3) whatever order was given
        object.__setattr__(self, "unknown", tuple(n for n in DOF_NAMES if n in self.unknown))

    @classmethod
    def make(
        cls,
        unknown: Sequence[str] = DOF_NAMES,
        ranges: Mapping[str, tuple[float, float]] | None = None,
        fixed: Sequence[float] = DESIRED_RELATION,
        bits: int = 12,
        gray: bool = False,
        orientation: Sequence[float] = IDENTITY_Q,
    ) -> GenomeSpec:
        """Build with ranges given by name (missing names keep the defaults)."""
        r = dict(DEFAULT_RANGES)
        r.update(ranges or {})
        return cls(
            tuple(unknown),
            tuple(r[n] for n in DOF_NAMES),
            tuple(float(v) for v in fixed),
            bits,
            gray,
            tuple(float(v) for v in orientation),
        )

    @cached_property
    def index(self) -> NDArray[np.intp]:
        """Column of each unknown in the 6-vector of parameters."""
        return np.array([DOF_NAMES.index(n) for n in self.unknown], dtype=np.intp)

    @property
    def n_genes(self) -> int:
        return len(self.unknown)

    @property
    def length(self) -> int:
        """Bits in one individual."""
        return self.n_genes * self.bits

    @property
    def words(self) -> int:
        """uint64 words of one packed individual."""
        return (self.length + 63) // 64

    def pack(self, bits: ArrayLike) -> NDArray[np.uint64]:
        """(N, length) bits → (N, words) uint64, bit ``b`` at position ``63 − b % 64`` of
        word ``b // 64`` (unused low bits of the last word are 0)."""
        B = np.asarray(bits, dtype=np.uint8).reshape(-1, self.length)
        pad = np.zeros((B.shape[0], 64 * self.words), dtype=np.uint8)
        pad[:, : self.length] = B
        by = np.packbits(pad, axis=1)  # big-endian bytes: bit 0 is the MSB of byte 0
        return np.ascontiguousarray(by.view(">u8").astype(np.uint64))

    def unpack(self, words: NDArray[np.uint64]) -> U8:
        """Inverse of :meth:`pack`: (N, words) uint64 → (N, length) bits."""
        W = np.ascontiguousarray(words, dtype=np.uint64).reshape(-1, self.words)
        by = W.astype(">u8").view(np.uint8)
        out: U8 = np.unpackbits(by, axis=1)[:, : self.length]
        return np.ascontiguousarray(out)

    @cached_property
    def lo(self) -> F64:
        return np.array([self.ranges[i][0] for i in self.index])

    @cached_property
    def hi(self) -> F64:
        return np.array([self.ranges[i][1] for i in self.index])

    @cached_property
    def step(self) -> F64:
        """Size of one quantisation level per unknown."""
        step: F64 = (self.hi - self.lo) / (2**self.bits - 1)
        return step

    @cached_property
    def _fixed(self) -> F64:
        return np.asarray(self.fixed, dtype=np.float64)

    @cached_property
    def _qc(self) -> F64:
        return np.asarray(self.orientation, dtype=np.float64)

    # -- integer <-> bits ---------------------------------------------------------------
    def _weights(self) -> NDArray[np.int64]:
        return (1 << np.arange(self.bits - 1, -1, -1)).astype(np.int64)

    def levels_to_bits(self, levels: ArrayLike) -> U8:
        """(N, n_genes) integers 0..2^bits−1 → (N, length) bits (MSB first)."""
        L = np.asarray(levels, dtype=np.int64)
        if self.gray:
            L = L ^ (L >> 1)
        b = (L[..., None] >> np.arange(self.bits - 1, -1, -1)) & 1
        return b.reshape(L.shape[0], self.length).astype(np.uint8)

    def bits_to_levels(self, bits: ArrayLike) -> NDArray[np.int64]:
        B = np.asarray(bits, dtype=np.int64).reshape(-1, self.n_genes, self.bits)
        if self.gray:
            B = np.bitwise_xor.accumulate(B, axis=2)
        return B @ self._weights()

    # -- values <-> bits ----------------------------------------------------------------
    def encode(self, values: ArrayLike) -> U8:
        """(N, n_genes) values of the unknowns → (N, length) bits (clipped to the ranges)."""
        V = np.atleast_2d(np.asarray(values, dtype=np.float64))
        if V.shape[1] != self.n_genes:
            raise ValueError(
                f"expected {self.n_genes} values per row ({self.unknown}), got {V.shape}"
            )
        lv = np.rint((np.clip(V, self.lo, self.hi) - self.lo) / self.step).astype(np.int64)
        return self.levels_to_bits(lv)

    def decode(self, bits: ArrayLike) -> F64:
        """(N, length) bits → (N, n_genes) values of the unknowns."""
        return self.lo + self.bits_to_levels(bits) * self.step

    def params(self, values: ArrayLike) -> F64:
        """(N, n_genes) values of the unknowns → (N, 6) parameters, fixed values filled in."""
        V = np.atleast_2d(np.asarray(values, dtype=np.float64))
        P = np.empty((V.shape[0], 6))
        P[:] = self._fixed  # (np.tile: ~5 µs more a call; the refinement calls it ~15 times a frame)
        P[:, self.index] = V
        return P

    def to_params(self, bits: ArrayLike) -> F64:
        """(N, length) bits → (N, 6) parameters (x, y, z, ε1, ε2, ε3) with the fixed values."""
        return self.params(self.decode(bits))

    def poses(self, params: ArrayLike) -> F64:
        """(N, 6) parameters → (N, 7) poses (x, y, z, qw, qx, qy, qz) in Σ_ref."""
        P = np.atleast_2d(np.asarray(params, dtype=np.float64))
        out = np.empty((P.shape[0], 7))
        _params_to_poses(np.ascontiguousarray(P), self._qc, out)
        return out

    def values_to_poses(self, values: ArrayLike) -> F64:
        """(N, n_genes) continuous values of the unknowns → (N, 7) poses (no quantisation:
        what a refinement in gene space evaluates)."""
        return self.poses(self.params(values))

    def to_poses(self, bits: ArrayLike) -> F64:
        """(N, length) bits → (N, 7) poses in Σ_ref."""
        return self.poses(self.to_params(bits))

    def poses_fast(self, bits: U8, out: F64 | None = None) -> F64:
        """Same as :meth:`to_poses`, compiled (packs the bits, then :func:`decode_words`)."""
        if out is None:
            out = np.empty((np.shape(bits)[0], 7))
        decode_words(self.pack(bits), self.bits, self.gray, self.index, self.lo, self.step,
                     self._fixed, self._qc, out)
        return out

    def pose_params(self, poses: ArrayLike) -> F64:
        """(N, 7) poses → (N, 6) parameters relative to this genome's orientation centre
        (ε = vector part of q_c⁻¹ ⊗ q with η ≥ 0)."""
        P = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        q = P[:, 3:7] / np.linalg.norm(P[:, 3:7], axis=1, keepdims=True)
        a, b, c, d = self._qc[0], -self._qc[1], -self._qc[2], -self._qc[3]
        w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        rel = np.column_stack([
            a * w - b * x - c * y - d * z,
            a * x + b * w + c * z - d * y,
            a * y - b * z + c * w + d * x,
            a * z + b * y - c * x + d * w,
        ])
        rel[rel[:, 0] < 0] *= -1.0
        out: F64 = np.column_stack([P[:, :3], rel[:, 1:]])
        return out

    def from_poses(self, poses: ArrayLike) -> U8:
        """(N, 7) poses → bits of their unknown parameters (clipped to the ranges)."""
        return self.encode(self.pose_params(poses)[:, self.index])

    def on_edge(self, values: ArrayLike, frac: float = 0.01) -> list[str]:
        """Names of the unknowns whose value lies within ``frac`` of the span of a range end."""
        v = np.asarray(values, dtype=np.float64).reshape(self.n_genes)
        m = frac * (self.hi - self.lo)
        hit = (v <= self.lo + m) | (v >= self.hi - m)
        return [n for n, h in zip(self.unknown, hit, strict=True) if h]

    def random(self, rng: np.random.Generator, n: int) -> U8:
        """n uniformly random individuals (uniform over the search window)."""
        return rng.integers(0, 2, size=(n, self.length), dtype=np.uint8)


@njit(cache=True, nogil=True, fastmath=True)
def _rel_to_pose(qc: F64, ex: float, ey: float, ez: float, out: F64, i: int) -> None:  # pragma: no cover
    """``out[i, 3:7] = q_c ⊗ q(ε)``."""
    w, ex, ey, ez = eps_quat(ex, ey, ez)
    a, b, c, d = qc[0], qc[1], qc[2], qc[3]
    out[i, 3] = a * w - b * ex - c * ey - d * ez
    out[i, 4] = a * ex + b * w + c * ez - d * ey
    out[i, 5] = a * ey - b * ez + c * w + d * ex
    out[i, 6] = a * ez + b * ey - c * ex + d * w


@njit(cache=True, nogil=True)
def _params_to_poses(P: F64, qc: F64, out: F64) -> None:  # pragma: no cover - compiled
    for i in range(P.shape[0]):
        out[i, 0] = P[i, 0]
        out[i, 1] = P[i, 1]
        out[i, 2] = P[i, 2]
        _rel_to_pose(qc, P[i, 3], P[i, 4], P[i, 5], out, i)


@njit(cache=True, nogil=True)
def decode_words(
    words: NDArray[np.uint64],
    nbits: int,
    gray: bool,
    index: NDArray[np.intp],
    lo: F64,
    step: F64,
    fixed: F64,
    qc: F64,
    out: F64,
) -> None:  # pragma: no cover - compiled
    """Packed individuals (:meth:`GenomeSpec.pack`) → (N, 7) poses: each gene's ``nbits``
    bits (most significant first, Gray-decoded with ``gray``) → ``lo + level · step`` in the
    parameter ``index`` names, the others ``fixed``, orientation ``q_c ⊗ q(ε)``."""
    ng = index.shape[0]
    mask = (np.uint64(1) << np.uint64(nbits)) - np.uint64(1)
    p = np.empty(6)
    for i in range(words.shape[0]):
        for c in range(6):
            p[c] = fixed[c]
        for g in range(ng):
            start = g * nbits
            w0 = start >> 6
            o = start & 63
            if o + nbits <= 64:
                v = (words[i, w0] >> np.uint64(64 - o - nbits)) & mask
            else:
                n1 = 64 - o
                n2 = nbits - n1
                v = ((words[i, w0] & ((np.uint64(1) << np.uint64(n1)) - np.uint64(1)))
                     << np.uint64(n2)) | (words[i, w0 + 1] >> np.uint64(64 - n2))
            if gray:  # reflected Gray code → binary: prefix XOR from the most significant bit
                v ^= v >> np.uint64(1)
                v ^= v >> np.uint64(2)
                v ^= v >> np.uint64(4)
                v ^= v >> np.uint64(8)
                v ^= v >> np.uint64(16)
            p[index[g]] = lo[g] + float(v) * step[g]
        out[i, 0] = p[0]
        out[i, 1] = p[1]
        out[i, 2] = p[2]
        _rel_to_pose(qc, p[3], p[4], p[5], out, i)
