"""Fitness of a whole population of poses (seed 000 eq. 2, seed 001 eq. 8), and the per-ball
evidence the tracker's validity is judged on.

For a pose ψ of the searching model in Σ_ref, in each image c ∈ {L, R} and for every
ball k with score image ``p_k`` (:mod:`vergence.vision.hue.color`):

``F_c(ψ) = Σ_k [ Σ_{r ∈ S_in,k,c(ψ)} p_k(r) − Σ_{r ∈ S_out,k,c(ψ)} p_k(r) ] / N_in``

``F(ψ) = max(0, (F_L(ψ) + F_R(ψ)) / 2)``

``N_in`` is the number of inner points per image (108 for the seeds' 180-point model), so
a model that overlaps the marker perfectly — every inner point on its own ball's colour
(p = 1), every ring point off it (p = 0) — scores exactly 1, as in seed 001 ("F = 1").
This is eq. 2's ``/2N`` with N counted over the inner points: eq. 2 read literally (N all
points) cannot reach 1. Values below 0 (rings on colour, circles off it) carry no
information the GA needs and are clipped to 0, the value of an empty view.

Sampling: ``p_k`` is read with bilinear interpolation at the sub-pixel point
(:func:`vergence.vision.ga.kernels.bilinear`). A point whose 2x2 interpolation stencil leaves
the image counts 0 (neither for nor against): the marker partly out of view lowers the
fitness, it does not push the model away. A ball behind a camera (z ≤ 1 mm) counts 0 for that
image. Lens distortion: each ball's circles go through the camera's lens model linearised at
the ball's projected centre (:func:`vergence.vision.ga.kernels.distort_affine`: exact at the
centre, ≤ 0.3 px off at the image corners for a strong lens), which costs +11 % on the kernel
where undistorting both images with ``cv2.remap`` would cost 1.6 ms a frame (measurements in
:mod:`vergence.vision.ga.kernels`).

Evidence (:func:`evidence`): for one pose, per image and ball, the mean score of the inner
points (the share of S_in on the ball's colour, 0..1), the mean score of the ring points,
and the fraction of inner points inside the image. One global F cannot tell "all three balls
matched half-way" from "one ball matched, two not"; these numbers can.

Poses are rows ``(x, y, z, ε1, ε2, ε3)`` (η = sqrt(1 − |ε|²), |ε| clipped to 1 like
:func:`vergence.spatial.eps_to_quat`) or ``(x, y, z, w, qx, qy, qz)``.

:func:`fitness_numba` is the fast kernel (one core, ≈ 10⁵–10⁶ poses/s);
:func:`fitness_numpy` is a plain NumPy reference computing the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from vergence.vision.camera import StereoRig
from vergence.vision.frame import StereoFrame
from vergence.vision.ga.engine import GAArrays, begin_generation, end_generation
from vergence.vision.ga.kernels import (
    CameraArrays,
    apply_rt,
    bilinear,
    distort_affine,
    pair_at,
    pose_rt,
    to_camera,
)
from vergence.vision.hue.color import HueScorer
from vergence.vision.hue.sampling import MarkerSampling

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]


@dataclass(frozen=True)
class FitnessContext:
    """Everything the kernels need for one stereo frame, as contiguous arrays.

    ``scores``: (2, n_balls, H, W) float32, image 0 = left, 1 = right; ``flat``: the buffer
    it is a view of, followed by ``W + 2`` zeros (the fitness kernel reads a sample that is
    out of view there, so it needs no branch per sample). ``cams``: both cameras
    (:class:`~vergence.vision.ga.kernels.CameraArrays`). The rest is the sampling geometry
    of :class:`~vergence.vision.hue.sampling.MarkerSampling`.
    """

    scores: F32
    cams: CameraArrays
    centres: F64
    radii: F64
    factors: F64
    n_inner: int
    cos_a: F64
    sin_a: F64
    rig: StereoRig
    offsets: F64 = field(default_factory=lambda: np.empty((2, 0)))
    """(2, n_circles · points_per_circle) unit sampling offsets ``factor · (cos, sin)`` of one
    ball, inner circles first: the fitness kernel's flat sample list (filled in by
    ``__post_init__``)."""

    flat: F32 = field(default_factory=lambda: np.empty(0, dtype=np.float32))
    """``scores`` flattened and padded with zeros (filled in by ``__post_init__`` when the
    scores are not already a view of such a buffer)."""

    def __post_init__(self) -> None:
        n = self.scores.size
        pad = self.scores.shape[-1] + 2
        f = self.flat
        same = (f.shape == (n + pad,) and self.scores.flags.c_contiguous
                and f.ctypes.data == self.scores.ctypes.data)
        if not (same and not f[n:].any()):
            f = padded_buffer(self.scores.shape)
            sv = f[:n].reshape(self.scores.shape)
            sv[...] = self.scores
            object.__setattr__(self, "flat", f)
            object.__setattr__(self, "scores", sv)
        fc = (self.factors[:, None] * self.cos_a[None, :]).ravel()
        fs = (self.factors[:, None] * self.sin_a[None, :]).ravel()
        object.__setattr__(self, "offsets", np.ascontiguousarray(np.stack([fc, fs])))

    @property
    def n_inner_samples(self) -> int:
        """Sampling points on the inner circles of one ball in one image."""
        return self.n_inner * self.cos_a.shape[0]

    @property
    def norm(self) -> float:
        """``2 · N_in``: the sum of both images' inner points."""
        return float(2 * self.centres.shape[0] * self.n_inner * self.cos_a.shape[0])

    @classmethod
    def from_scores(
        cls, left: F32, right: F32, rig: StereoRig, model: MarkerSampling | None = None
    ) -> FitnessContext:
        """Build from per-image score stacks ``(n_balls, H, W)`` and the rig."""
        model = model or MarkerSampling()
        if left.shape != right.shape or left.ndim != 3 or left.shape[0] != model.n_balls:
            raise ValueError(
                f"score stacks must both be (n_balls={model.n_balls}, H, W), "
                f"got {left.shape} and {right.shape}"
            )
        scores = np.ascontiguousarray(np.stack([left, right]), dtype=np.float32)
        return cls.from_stack(scores, rig, model)

    @classmethod
    def from_stack(
        cls, scores: F32, rig: StereoRig, model: MarkerSampling | None = None
    ) -> FitnessContext:
        """Build from a C-contiguous float32 ``(2, n_balls, H, W)`` stack (left, right); no
        copy when it is a view of a :func:`padded_buffer`, else one copy."""
        model = model or MarkerSampling()
        if (
            scores.ndim != 4
            or scores.shape[:2] != (2, model.n_balls)
            or scores.dtype != np.float32
            or not scores.flags.c_contiguous
        ):
            raise ValueError(
                f"scores must be a C-contiguous float32 (2, {model.n_balls}, H, W) stack, "
                f"got {scores.shape} {scores.dtype}"
            )
        c, s = model.angles()
        base = scores.base if scores.base is not None else scores
        flat = base if isinstance(base, np.ndarray) and base.ndim == 1 else np.empty(0, np.float32)
        return cls(
            scores=scores,
            flat=flat,
            cams=CameraArrays.from_rig(rig),
            centres=np.ascontiguousarray(model.marker.centers()),
            radii=np.ascontiguousarray(model.marker.radii()),
            factors=np.ascontiguousarray(model.factors),
            n_inner=model.n_inner,
            cos_a=np.ascontiguousarray(c),
            sin_a=np.ascontiguousarray(s),
            rig=rig,
        )

    @classmethod
    def from_frame(
        cls,
        frame: StereoFrame,
        model: MarkerSampling | None = None,
        scorer: HueScorer | None = None,
        reuse: ScoreBuffer | None = None,
    ) -> FitnessContext:
        """Validate the frame, compute the hue scores of both images and build the context;
        with ``reuse``, in that buffer (the context before it is then overwritten)."""
        frame.validate()
        model = model or MarkerSampling()
        scorer = scorer or HueScorer.for_marker(model.marker)
        cam = frame.rig.left
        shape = (2, model.n_balls, cam.height, cam.width)
        if reuse is None:
            buf = padded_buffer(shape)[: int(np.prod(shape))].reshape(shape)
            written: tuple[NDArray[np.uint8] | None, ...] = (None, None)
        else:
            buf, rows = reuse.stack(shape)
            written = (rows[0], rows[1])
        scorer.scores(frame.left, out=buf[0], written=written[0])
        scorer.scores(frame.right, out=buf[1], written=written[1])
        return cls.from_stack(buf, frame.rig, model)


class ScoreBuffer:
    """A padded score stack that one tracker keeps from frame to frame (its contexts are
    used one at a time): the planes are not allocated anew per frame, and a row that is all
    zeros in this frame and was in the last (in the closed loop most of them: grey, white and
    dark pixels score 0) is not written again (:meth:`HueScorer.scores
    <vergence.vision.hue.color.HueScorer.scores>`, ``written``). The scores are the same as a
    fresh stack's."""

    def __init__(self) -> None:
        self._flat: F32 | None = None
        self._shape: tuple[int, ...] = ()
        self._rows = np.empty((2, 0), np.uint8)

    def stack(self, shape: tuple[int, ...]) -> tuple[F32, NDArray[np.uint8]]:
        """The (2, n_balls, H, W) stack (a view of a :func:`padded_buffer`) and its (2, H)
        row marks, new (every row marked) when ``shape`` differs from the last."""
        if self._flat is None or shape != self._shape:
            self._flat = padded_buffer(shape)
            self._shape = shape
            self._rows = np.ones((shape[0], shape[-2]), np.uint8)
        return self._flat[: int(np.prod(shape))].reshape(shape), self._rows


def padded_buffer(shape: tuple[int, ...]) -> F32:
    """A flat float32 buffer for a score stack of ``shape`` (..., H, W) and ``W + 2`` zeros."""
    n = int(np.prod(shape))
    buf = np.empty(n + shape[-1] + 2, dtype=np.float32)
    buf[n:] = 0.0
    return buf


def as_poses(poses: ArrayLike) -> F64:
    """(N, 6) or (N, 7) float64 C-contiguous; a single pose becomes (1, k)."""
    P = np.ascontiguousarray(np.asarray(poses, dtype=np.float64))
    if P.ndim == 1:
        P = P[None, :]
    if P.ndim != 2 or P.shape[1] not in (6, 7):
        raise ValueError(
            f"poses must be (N, 6) [x,y,z,ε] or (N, 7) [x,y,z,w,qx,qy,qz], got {P.shape}"
        )
    return P


@njit(cache=True, nogil=True, fastmath=True)
def _ball_sums(
    scores: F32, rot: F64, tt: F64, k: F64, d: F64, hd: NDArray[np.bool_], c: int, b: int,
    X: float, Y: float, Z: float, radius: float, factors: F64, n_inner: int,
    cos_a: F64, sin_a: F64,
) -> tuple[float, float, int, int]:  # pragma: no cover - compiled
    """Sums of the inner / ring scores of ball ``b`` (centre X, Y, Z in Σ_ref) in image
    ``c`` and the number of inner / ring points inside the image."""
    xc, yc, zc = to_camera(rot, tt, c, X, Y, Z)
    if zc <= 1e-3:
        return 0.0, 0.0, 0, 0
    iz = 1.0 / zc
    xn = xc * iz
    yn = yc * iz
    rn = radius * iz
    j00, j01, j10, j11 = 1.0, 0.0, 0.0, 1.0
    if hd[c]:
        xn, yn, j00, j01, j10, j11 = distort_affine(d, c, xn, yn)
    u0 = k[c, 0] * xn + k[c, 2]
    v0 = k[c, 1] * yn + k[c, 3]
    img = scores[c, b]
    acc_in = 0.0
    acc_out = 0.0
    n_in = 0
    n_out = 0
    for f in range(factors.shape[0]):
        fr = factors[f] * rn
        a_uc = k[c, 0] * j00 * fr
        a_us = k[c, 0] * j01 * fr
        a_vc = k[c, 1] * j10 * fr
        a_vs = k[c, 1] * j11 * fr
        for j in range(cos_a.shape[0]):
            ca = cos_a[j]
            sa = sin_a[j]
            inside, val = bilinear(img, u0 + a_uc * ca + a_us * sa, v0 + a_vc * ca + a_vs * sa)
            if not inside:
                continue
            if f < n_inner:
                acc_in += val
                n_in += 1
            else:
                acc_out += val
                n_out += 1
    return acc_in, acc_out, n_in, n_out


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _bilinear_at(
    flat: F32, o: np.uint64, w: np.uint64, ax: float, ay: float
) -> float:  # pragma: no cover - compiled
    """Bilinear read of a flattened plane whose 2x2 stencil starts at offset ``o`` (row
    length ``w``): each row's two pixels in one load (:func:`~vergence.vision.ga.kernels._pair_at`)."""
    a00, a01 = pair_at(flat, o)
    a10, a11 = pair_at(flat, o + w)
    top = a00 + ax * (a01 - a00)
    bot = a10 + ax * (a11 - a10)
    return top + ay * (bot - top)


@njit(cache=True, nogil=True, fastmath=True)
def _kernel(
    poses: F64, i0: int, i1: int, scores: F32, flat: F32, rot: F64, tt: F64, k: F64, d: F64,
    hd: NDArray[np.bool_], centres: F64, radii: F64, offsets: F64, n_in: int, norm: float,
    out: F64,
) -> None:  # pragma: no cover - compiled
    """Fitness of pose rows ``[i0, i1)`` into ``out``.

    Per ball and image, the samples are one flat list (``offsets``, inner circles first),
    read in two passes: a vectorised pass computes every sample's stencil offset and weights,
    a second vectorised pass reads the four pixels (AVX gathers), interpolates and sums them
    in one loop, each with its sign (+1 inner, −1 ring). When the outer circle's 2x2
    stencils all lie inside the image (checked once, on its bounding box) the first pass has
    no branch; otherwise each sample is checked there, and one whose stencil leaves the
    image reads 0 (its offset points into the zero padding of ``flat``), as
    :func:`~vergence.vision.ga.kernels.bilinear` would give. Offsets are unsigned (no
    negative-index wraparound in the reads) and computed in floating point from
    ``np.floor`` (no float → int → float round trip).

    The sums are plain reductions, which fastmath lets LLVM split over vector lanes: the
    fitness differs from the former two-accumulator scalar loop by ≤ 4.5e-16 (summation
    order only), and the tests' seeded runs give the same populations, poses and run files
    but for the last bit of the recorded fitness. Measured in one process, one core (thread
    CPU time, min of 9, 50 generations of the GA's own population of 60, 6-DoF, locked on),
    at load 8-12: 1.26 µs per pose for the scalar loop (four loads per sample, the sum a
    chain of two dependent operations per sample), 1.02 µs with gathers, 0.96 µs with
    ``np.floor`` as well, −5 % with one 8-byte load per stencil row
    (:func:`~vergence.vision.ga.kernels.pair_at`), −12 % with one signed sum instead of an
    inner and a ring loop (36 and 24 samples: short loops whose vector remainders cost more
    than a multiply by ±1) (``docs/results.md``, speed table).
    """
    nm = offsets.shape[1]
    fc = offsets[0]
    fs = offsets[1]
    fmax = 0.0
    for m in range(nm):
        fmax = max(fmax, abs(fc[m]), abs(fs[m]))
    nb = centres.shape[0]
    hh = scores.shape[2]
    ww = scores.shape[3]
    umax = ww - 1.0
    vmax = hh - 1.0
    uw = np.uint64(ww)
    fw = float(ww)
    zeros = np.uint64(scores.size)  # where the padding of ``flat`` starts
    off = np.empty(nm, dtype=np.uint64)
    wax = np.empty(nm)
    way = np.empty(nm)
    sign = np.empty(nm)
    for m in range(nm):
        sign[m] = 1.0 if m < n_in else -1.0
    for i in range(i0, i1):
        rt = pose_rt(poses, i)
        total = 0.0
        for b in range(nb):
            X, Y, Z = apply_rt(rt, centres[b, 0], centres[b, 1], centres[b, 2])
            for c in range(2):
                xc, yc, zc = to_camera(rot, tt, c, X, Y, Z)
                if zc <= 1e-3:
                    continue
                iz = 1.0 / zc
                xn = xc * iz
                yn = yc * iz
                rn = radii[b] * iz
                # the circles through the lens, linearised over the ball (kernels.distort_affine)
                j00, j01, j10, j11 = 1.0, 0.0, 0.0, 1.0
                if hd[c]:
                    xn, yn, j00, j01, j10, j11 = distort_affine(d, c, xn, yn)
                u0 = k[c, 0] * xn + k[c, 2]
                v0 = k[c, 1] * yn + k[c, 3]
                a_uc = k[c, 0] * j00 * rn
                a_us = k[c, 0] * j01 * rn
                a_vc = k[c, 1] * j10 * rn
                a_vs = k[c, 1] * j11 * rn
                ru = (abs(a_uc) + abs(a_us)) * fmax + 1e-6
                rv = (abs(a_vc) + abs(a_vs)) * fmax + 1e-6
                base = float((c * nb + b) * hh * ww)
                if u0 - ru >= 0.0 and v0 - rv >= 0.0 and u0 + ru < umax and v0 + rv < vmax:
                    for m in range(nm):
                        u = u0 + a_uc * fc[m] + a_us * fs[m]
                        v = v0 + a_vc * fc[m] + a_vs * fs[m]
                        x0f = np.floor(u)
                        y0f = np.floor(v)
                        wax[m] = u - x0f
                        way[m] = v - y0f
                        off[m] = np.uint64(base + y0f * fw + x0f)
                else:  # part of the ball may be out of view: those samples read the zeros
                    for m in range(nm):
                        u = u0 + a_uc * fc[m] + a_us * fs[m]
                        v = v0 + a_vc * fc[m] + a_vs * fs[m]
                        x0f = np.floor(u)
                        y0f = np.floor(v)
                        if x0f >= 0.0 and y0f >= 0.0 and x0f <= ww - 2 and y0f <= hh - 2:
                            wax[m] = u - x0f
                            way[m] = v - y0f
                            off[m] = np.uint64(base + y0f * fw + x0f)
                        else:
                            wax[m] = 0.0
                            way[m] = 0.0
                            off[m] = zeros
                acc = 0.0  # inner samples count +1, ring samples −1 (sign[m])
                for m in range(nm):
                    acc += sign[m] * _bilinear_at(flat, off[m], uw, wax[m], way[m])
                total += acc
        F = total / norm
        out[i] = F if F > 0.0 else 0.0


@njit(cache=True, nogil=True, parallel=True)
def _kernel_parallel(
    poses: F64, chunk: int, scores: F32, flat: F32, rot: F64, tt: F64, k: F64, d: F64,
    hd: NDArray[np.bool_], centres: F64, radii: F64, offsets: F64, n_in: int, norm: float,
    out: F64,
) -> None:  # pragma: no cover - compiled
    """:func:`_kernel` over chunks of ``chunk`` poses on numba's threads."""
    n = poses.shape[0]
    for t in prange((n + chunk - 1) // chunk):
        _kernel(poses, t * chunk, min(n, (t + 1) * chunk), scores, flat, rot, tt, k, d, hd,
                centres, radii, offsets, n_in, norm, out)


@njit(cache=True, nogil=True, fastmath=True)
def _evidence_kernel(
    poses: F64, scores: F32, rot: F64, tt: F64, k: F64, d: F64, hd: NDArray[np.bool_],
    centres: F64, radii: F64, factors: F64, n_inner: int, cos_a: F64, sin_a: F64,
    out: F64,
) -> None:  # pragma: no cover - compiled
    n_pts_in = n_inner * cos_a.shape[0]
    n_pts_out = (factors.shape[0] - n_inner) * cos_a.shape[0]
    for i in range(poses.shape[0]):
        rt = pose_rt(poses, i)
        for b in range(centres.shape[0]):
            X, Y, Z = apply_rt(rt, centres[b, 0], centres[b, 1], centres[b, 2])
            for c in range(2):
                a_in, a_out, n_in, n_out = _ball_sums(
                    scores, rot, tt, k, d, hd, c, b, X, Y, Z, radii[b], factors, n_inner,
                    cos_a, sin_a,
                )
                out[i, c, b, 0] = a_in / n_in if n_in > 0 else 0.0
                out[i, c, b, 1] = a_out / n_out if n_out > 0 else 0.0
                out[i, c, b, 2] = n_in / n_pts_in
                out[i, c, b, 3] = n_out / n_pts_out


#: Batches of at least this many poses are split over numba's threads (the 301 x 301
#: full-search map); smaller ones, a GA generation, run on the calling thread: waking the
#: threads costs more than 60 evaluations.
PARALLEL_MIN = 8192


def fitness_numba(
    poses: ArrayLike, ctx: FitnessContext, out: F64 | None = None, parallel: bool | None = None
) -> F64:
    """Fitness F(ψ) (seed 000 eq. 2) of every pose row, with the compiled kernel. (N,) float64.

    ``parallel``: split over numba's threads (default: for ``N >= PARALLEL_MIN``)."""
    P = as_poses(poses)
    if out is None:
        out = np.empty(P.shape[0], dtype=np.float64)
    cm = ctx.cams
    n = P.shape[0]
    if parallel is None:
        parallel = n >= PARALLEL_MIN and numba.get_num_threads() > 1
    if parallel:
        chunk = max(64, -(-n // (8 * numba.get_num_threads())))
        _kernel_parallel(P, chunk, ctx.scores, ctx.flat, cm.rot, cm.t, cm.k, cm.dist, cm.has_dist,
                         ctx.centres, ctx.radii, ctx.offsets, ctx.n_inner_samples, ctx.norm, out)
    else:
        _kernel(P, 0, n, ctx.scores, ctx.flat, cm.rot, cm.t, cm.k, cm.dist, cm.has_dist, ctx.centres,
                ctx.radii, ctx.offsets, ctx.n_inner_samples, ctx.norm, out)
    return out


@njit(cache=True, nogil=True)
def _evolve_frame(
    ga: GAArrays, n_gen: int, scores: F32, flat: F32, rot: F64, tt: F64, k: F64, d: F64,
    hd: NDArray[np.bool_], centres: F64, radii: F64, offsets: F64, n_in: int, norm: float,
) -> None:  # pragma: no cover - compiled
    """``n_gen`` generations of the GA on this frame in one call (the model's fast path)."""
    for _ in range(n_gen):
        poses, fit = begin_generation(ga)
        _kernel(poses, 0, poses.shape[0], scores, flat, rot, tt, k, d, hd, centres, radii, offsets,
                n_in, norm, fit)
        end_generation(ga)


def evolve_frame(ctx: FitnessContext, ga: GAArrays, generations: int) -> None:
    """Run ``generations`` GA generations (:mod:`vergence.vision.ga.engine`) on this frame's
    fitness in one compiled call; the same numbers as evaluating each generation through
    :func:`fitness_numba`."""
    cm = ctx.cams
    _evolve_frame(ga, generations, ctx.scores, ctx.flat, cm.rot, cm.t, cm.k, cm.dist, cm.has_dist,
                  ctx.centres, ctx.radii, ctx.offsets, ctx.n_inner_samples, ctx.norm)


def evidence(poses: ArrayLike, ctx: FitnessContext) -> F64:
    """(N, 2, n_balls, 4) per pose, image (0 = left) and ball: mean inner score, mean ring
    score, fraction of inner points in the image, fraction of ring points in the image."""
    P = as_poses(poses)
    out = np.empty((P.shape[0], 2, ctx.centres.shape[0], 4))
    cm = ctx.cams
    _evidence_kernel(P, ctx.scores, cm.rot, cm.t, cm.k, cm.dist, cm.has_dist, ctx.centres,
                     ctx.radii, ctx.factors, ctx.n_inner, ctx.cos_a, ctx.sin_a, out)
    return out


def _quats(P: F64) -> F64:
    if P.shape[1] == 6:
        e = P[:, 3:6].copy()
        n2 = np.sum(e * e, axis=1)
        big = n2 > 1.0
        e[big] /= np.sqrt(n2[big])[:, None]
        n2 = np.minimum(n2, 1.0)
        Q: F64 = np.column_stack([np.sqrt(1.0 - n2), e])
        return Q
    q = P[:, 3:7]
    Q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return Q


def _lens_affine(d: F64, x: F64, y: F64) -> tuple[F64, F64, F64]:
    """NumPy twin of :func:`~vergence.vision.ga.kernels.distort_affine` (for the reference)."""
    k1, k2, p1, p2, k3 = d
    r2 = x * x + y * y
    rad = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    drad = k1 + r2 * (2 * k2 + 3 * r2 * k3)
    xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    cross = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y
    J = np.empty((*x.shape, 2, 2))
    J[..., 0, 0] = rad + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x
    J[..., 0, 1] = J[..., 1, 0] = cross
    J[..., 1, 1] = rad + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x
    return xd, yd, J


def fitness_numpy(poses: ArrayLike, ctx: FitnessContext) -> F64:
    """Plain-NumPy reference of :func:`fitness_numba` (same numbers up to rounding)."""
    P = as_poses(poses)
    q = _quats(P)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((P.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    pm = np.einsum("nij,kj->nki", R, ctx.centres) + P[:, None, :3]  # (N, nb, 3)
    H, W = ctx.scores.shape[2:]
    sign = np.where(np.arange(ctx.factors.shape[0]) < ctx.n_inner, 1.0, -1.0)
    total = np.zeros(P.shape[0])
    for c in range(2):
        pc = pm @ ctx.cams.rot[c].T + ctx.cams.t[c]  # (N, nb, 3)
        zc = pc[..., 2]
        ok = zc > 1e-3
        zs = np.where(ok, zc, 1.0)
        xn, yn, rn = pc[..., 0] / zs, pc[..., 1] / zs, ctx.radii / zs
        J = np.zeros((*xn.shape, 2, 2))
        J[..., 0, 0] = J[..., 1, 1] = 1.0
        if ctx.cams.has_dist[c]:
            xn, yn, J = _lens_affine(ctx.cams.dist[c], xn, yn)
        fx, fy, cx, cy = ctx.cams.k[c]
        # (N, nb, nf, na): circles of radius f·rn around the centre, through the linearised lens
        fr = (rn[..., None] * ctx.factors)[..., None]
        dx, dy = fr * ctx.cos_a, fr * ctx.sin_a
        Jb = J[:, :, None, None]
        u = fx * (xn[..., None, None] + Jb[..., 0, 0] * dx + Jb[..., 0, 1] * dy) + cx
        v = fy * (yn[..., None, None] + Jb[..., 1, 0] * dx + Jb[..., 1, 1] * dy) + cy
        x0f = np.floor(u)
        y0f = np.floor(v)
        inside = (x0f >= 0) & (y0f >= 0) & (x0f <= W - 2) & (y0f <= H - 2) & ok[..., None, None]
        x0 = np.where(inside, x0f, 0).astype(np.intp)
        y0 = np.where(inside, y0f, 0).astype(np.intp)
        ax = u - x0f
        ay = v - y0f
        kk = np.broadcast_to(np.arange(ctx.centres.shape[0])[None, :, None, None], u.shape)
        img = ctx.scores[c].astype(np.float64)
        i00 = img[kk, y0, x0]
        i01 = img[kk, y0, x0 + 1]
        i10 = img[kk, y0 + 1, x0]
        i11 = img[kk, y0 + 1, x0 + 1]
        top = i00 + ax * (i01 - i00)
        bot = i10 + ax * (i11 - i10)
        val = np.where(inside, top + ay * (bot - top), 0.0)
        total += np.einsum("nkfa,f->n", val, sign)
    F: F64 = np.maximum(total / ctx.norm, 0.0)
    return F
