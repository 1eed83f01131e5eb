"""Fitness of a whole population of poses (seed 000 eq. 2, seed 001 eq. 8).

For a pose ψ of the searching model in Σ_ref, in each image c ∈ {L, R} and for every
ball k with score image ``p_k`` (:mod:`vergence.vision.color`):

``F_c(ψ) = Σ_k [ Σ_{r ∈ S_in,k,c(ψ)} p_k(r) − Σ_{r ∈ S_out,k,c(ψ)} p_k(r) ] / N_in``

``F(ψ) = max(0, (F_L(ψ) + F_R(ψ)) / 2)``

``N_in`` is the number of inner points per image (108 for the seeds' 180-point model), so
a model that overlaps the marker perfectly — every inner point on its own ball's colour
(p = 1), every ring point off it (p = 0) — scores exactly 1, as in seed 001 ("F = 1").
This is eq. 2's ``/2N`` with N counted over the inner points: eq. 2 read literally (N all
points) cannot reach 1. Values below 0 (rings on colour, circles off it) carry no
information the GA needs and are clipped to 0, the value of an empty view, so "no marker"
and "wrong place" look the same to the threshold (FITNESS_THRESHOLD = 0.1).

Sampling: ``p_k`` is read with bilinear interpolation at the sub-pixel point. A point whose
2x2 interpolation stencil leaves the image counts 0 (neither for nor against): the marker
partly out of view lowers the fitness, it does not push the model away. A ball behind a
camera (z ≤ 1 mm) counts 0 for that image.

Poses are rows ``(x, y, z, ε1, ε2, ε3)`` (the genes; η = sqrt(1 − |ε|²), |ε| clipped to 1
like :func:`vergence.spatial.eps_to_quat`) or ``(x, y, z, w, qx, qy, qz)``. Distortion of
the cameras is ignored (pinhole); undistort images first for a real lens.

:func:`fitness_numba` is the fast kernel (one core, ≈ 10⁵–10⁶ poses/s);
:func:`fitness_numpy` is a plain NumPy reference computing the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from vergence.vision.camera import StereoRig
from vergence.vision.color import HueScorer
from vergence.vision.frame import StereoFrame
from vergence.vision.models import SearchModel

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]


@dataclass(frozen=True)
class FitnessContext:
    """Everything the kernel needs for one stereo frame, as contiguous arrays.

    ``scores``: (2, n_balls, H, W) float32, image 0 = left, 1 = right.
    ``cam_rot`` (2, 3, 3), ``cam_t`` (2, 3): Σ_ref → camera transforms.
    ``cam_k`` (2, 4): fx, fy, cx, cy.
    """

    scores: F32
    cam_rot: F64
    cam_t: F64
    cam_k: F64
    centres: F64
    radii: F64
    factors: F64
    n_inner: int
    cos_a: F64
    sin_a: F64

    @property
    def norm(self) -> float:
        """``2 · N_in``: the sum of both images' inner points."""
        return float(2 * self.centres.shape[0] * self.n_inner * self.cos_a.shape[0])

    @classmethod
    def from_scores(
        cls, left: F32, right: F32, rig: StereoRig, model: SearchModel | None = None
    ) -> FitnessContext:
        """Build from per-image score stacks ``(n_balls, H, W)`` and the rig."""
        model = model or SearchModel()
        if left.shape != right.shape or left.ndim != 3 or left.shape[0] != model.n_balls:
            raise ValueError(
                f"score stacks must both be (n_balls={model.n_balls}, H, W), "
                f"got {left.shape} and {right.shape}"
            )
        scores = np.ascontiguousarray(np.stack([left, right]), dtype=np.float32)
        return cls.from_stack(scores, rig, model)

    @classmethod
    def from_stack(
        cls, scores: F32, rig: StereoRig, model: SearchModel | None = None
    ) -> FitnessContext:
        """Build from a C-contiguous float32 ``(2, n_balls, H, W)`` stack (left, right); no copy."""
        model = model or SearchModel()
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
        Tl, Tr = rig.T_left_ref, rig.T_right_ref
        c, s = model.angles()
        return cls(
            scores=scores,
            cam_rot=np.ascontiguousarray(np.stack([Tl[:3, :3], Tr[:3, :3]])),
            cam_t=np.ascontiguousarray(np.stack([Tl[:3, 3], Tr[:3, 3]])),
            cam_k=np.array(
                [
                    [rig.left.fx, rig.left.fy, rig.left.cx, rig.left.cy],
                    [rig.right.fx, rig.right.fy, rig.right.cx, rig.right.cy],
                ]
            ),
            centres=np.ascontiguousarray(model.marker.centers()),
            radii=np.ascontiguousarray(model.marker.radii()),
            factors=np.ascontiguousarray(model.factors),
            n_inner=model.n_inner,
            cos_a=np.ascontiguousarray(c),
            sin_a=np.ascontiguousarray(s),
        )

    @classmethod
    def from_frame(
        cls,
        frame: StereoFrame,
        model: SearchModel | None = None,
        scorer: HueScorer | None = None,
    ) -> FitnessContext:
        """Validate the frame, compute the hue scores of both images and build the context."""
        frame.validate()
        model = model or SearchModel()
        scorer = scorer or HueScorer.for_marker(model.marker)
        cam = frame.rig.left
        buf = np.empty((2, model.n_balls, cam.height, cam.width), dtype=np.float32)
        scorer.scores(frame.left, out=buf[0])
        scorer.scores(frame.right, out=buf[1])
        return cls.from_stack(buf, frame.rig, model)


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


@njit(cache=True, fastmath=True)
def _kernel(
    poses: F64,
    scores: F32,
    cam_rot: F64,
    cam_t: F64,
    cam_k: F64,
    centres: F64,
    radii: F64,
    factors: F64,
    n_inner: int,
    cos_a: F64,
    sin_a: F64,
    norm: float,
    out: F64,
) -> None:  # pragma: no cover - compiled
    n = poses.shape[0]
    ncol = poses.shape[1]
    nb = centres.shape[0]
    nf = factors.shape[0]
    na = cos_a.shape[0]
    H = scores.shape[2]
    W = scores.shape[3]
    pm = np.empty(3)
    for i in range(n):
        px = poses[i, 0]
        py = poses[i, 1]
        pz = poses[i, 2]
        if ncol == 6:
            qx = poses[i, 3]
            qy = poses[i, 4]
            qz = poses[i, 5]
            e2 = qx * qx + qy * qy + qz * qz
            if e2 > 1.0:
                s = 1.0 / np.sqrt(e2)
                qx *= s
                qy *= s
                qz *= s
                e2 = 1.0
            qw = np.sqrt(1.0 - e2)
        else:
            qw = poses[i, 3]
            qx = poses[i, 4]
            qy = poses[i, 5]
            qz = poses[i, 6]
            s = 1.0 / np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw *= s
            qx *= s
            qy *= s
            qz *= s
        # R = (η² − εᵀε) I + 2 ε εᵀ + 2 η S(ε)
        r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
        r01 = 2.0 * (qx * qy - qw * qz)
        r02 = 2.0 * (qx * qz + qw * qy)
        r10 = 2.0 * (qx * qy + qw * qz)
        r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
        r12 = 2.0 * (qy * qz - qw * qx)
        r20 = 2.0 * (qx * qz - qw * qy)
        r21 = 2.0 * (qy * qz + qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        total = 0.0
        for k in range(nb):
            cx0 = centres[k, 0]
            cy0 = centres[k, 1]
            cz0 = centres[k, 2]
            pm[0] = r00 * cx0 + r01 * cy0 + r02 * cz0 + px
            pm[1] = r10 * cx0 + r11 * cy0 + r12 * cz0 + py
            pm[2] = r20 * cx0 + r21 * cy0 + r22 * cz0 + pz
            for c in range(2):
                xc = (
                    cam_rot[c, 0, 0] * pm[0]
                    + cam_rot[c, 0, 1] * pm[1]
                    + cam_rot[c, 0, 2] * pm[2]
                    + cam_t[c, 0]
                )
                yc = (
                    cam_rot[c, 1, 0] * pm[0]
                    + cam_rot[c, 1, 1] * pm[1]
                    + cam_rot[c, 1, 2] * pm[2]
                    + cam_t[c, 1]
                )
                zc = (
                    cam_rot[c, 2, 0] * pm[0]
                    + cam_rot[c, 2, 1] * pm[1]
                    + cam_rot[c, 2, 2] * pm[2]
                    + cam_t[c, 2]
                )
                if zc <= 1e-3:
                    continue
                iz = 1.0 / zc
                u0 = cam_k[c, 0] * xc * iz + cam_k[c, 2]
                v0 = cam_k[c, 1] * yc * iz + cam_k[c, 3]
                ru = cam_k[c, 0] * radii[k] * iz
                rv = cam_k[c, 1] * radii[k] * iz
                img = scores[c, k]
                acc_in = 0.0
                acc_out = 0.0
                for f in range(nf):
                    fu = factors[f] * ru
                    fv = factors[f] * rv
                    acc = 0.0
                    for j in range(na):
                        u = u0 + fu * cos_a[j]
                        v = v0 + fv * sin_a[j]
                        x0f = np.floor(u)
                        y0f = np.floor(v)
                        if x0f < 0.0 or y0f < 0.0 or x0f > W - 2 or y0f > H - 2:
                            continue
                        x0 = int(x0f)
                        y0 = int(y0f)
                        ax = u - x0f
                        ay = v - y0f
                        top = img[y0, x0] + ax * (img[y0, x0 + 1] - img[y0, x0])
                        bot = img[y0 + 1, x0] + ax * (img[y0 + 1, x0 + 1] - img[y0 + 1, x0])
                        acc += top + ay * (bot - top)
                    if f < n_inner:
                        acc_in += acc
                    else:
                        acc_out += acc
                total += acc_in - acc_out
        F = total / norm
        out[i] = F if F > 0.0 else 0.0


def fitness_numba(poses: ArrayLike, ctx: FitnessContext, out: F64 | None = None) -> F64:
    """Fitness F(ψ) (seed 000 eq. 2) of every pose row, with the compiled kernel. (N,) float64."""
    P = as_poses(poses)
    if out is None:
        out = np.empty(P.shape[0], dtype=np.float64)
    _kernel(
        P,
        ctx.scores,
        ctx.cam_rot,
        ctx.cam_t,
        ctx.cam_k,
        ctx.centres,
        ctx.radii,
        ctx.factors,
        ctx.n_inner,
        ctx.cos_a,
        ctx.sin_a,
        ctx.norm,
        out,
    )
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
        pc = pm @ ctx.cam_rot[c].T + ctx.cam_t[c]  # (N, nb, 3)
        zc = pc[..., 2]
        ok = zc > 1e-3
        zs = np.where(ok, zc, 1.0)
        fx, fy, cx, cy = ctx.cam_k[c]
        u0 = fx * pc[..., 0] / zs + cx
        v0 = fy * pc[..., 1] / zs + cy
        ru = fx * ctx.radii / zs
        rv = fy * ctx.radii / zs
        # (N, nb, nf, na)
        u = u0[..., None, None] + (ru[..., None] * ctx.factors)[..., None] * ctx.cos_a
        v = v0[..., None, None] + (rv[..., None] * ctx.factors)[..., None] * ctx.sin_a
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
