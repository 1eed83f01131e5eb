"""Sub-pixel refinement of a marker pose on the balls' silhouettes in both images.

The GA's fitness (seed 000 eq. 2) is flat at the top: every pose within about ±0.5 mm of the
truth puts all sampling circles on the right colours and scores the same, so no amount of
search gets below ~1 mm. This module refines the GA's best pose on an objective that is not
flat: the distance of the balls' outlines, as seen in the score images, from the outlines the
pose predicts, in a least-squares fit over both images.

1. **Edges.** For each ball and image, ``rays`` rays leave the projected ball centre at equal
   angles. Along each, the ball's score image is read (bilinear, through the lens model) from
   ``span[0]`` to ``span[1]`` times the projected radius, every ``step_px`` pixels. The edge
   is where the profile crosses half-way between its inside level (mean of the samples inside
   0.8 r) and its outside level (minimum beyond 1.2 r), with linear interpolation between
   samples: a sub-pixel point on the ball's outline, expressed as a unit viewing ray ``d`` of
   that camera (undistorted: the samples are laid out in normalised coordinates). Rays
   without contrast (inside − outside < ``min_contrast``), or that start outside the ball
   (an occluder), give no edge.
2. **Exact outline.** A sphere of radius ``R`` with centre ``C`` (camera frame) is seen as a
   cone of half-angle ``β = asin(R / |C|)`` around ``C``; a ray ``d`` lies on its outline when
   the angle ``α = ∠(d, C)`` equals ``β``. The residual of an edge is ``f (α − β)`` (≈ pixels).
   This holds off-axis, where the outline is an ellipse and its centre is not the projected
   ball centre, and through any lens (the rays are undistorted).
3. **Fit.** Levenberg-Marquardt over the GA's unknowns (continuous values in gene space, so
   any subset of x, y, z, ε1..ε3 works) plus, with ``edge_bias``, one outline-size term per
   image (a uniform shift of all outlines in that image, in pixels: rim shading or blur
   that makes every ball look smaller by the same amount would otherwise pull the depth,
   since the size of the outline is a depth cue). Huber weights (``huber_px``) keep edges on
   an occluder or a touching same-coloured object from dragging the fit. The Jacobian is by
   finite differences from one batched residual call. After ``iterations`` steps the edges
   are extracted again at the new pose (``passes``) so the rays are radial to the outline,
   and edges further than ``reject_px`` from it are dropped.

The result is the refined pose, the RMS of the inlier residuals, and the edge counts per
image and ball; the tracker decides whether to use it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from vergence.vision.ga.kernels import apply_rt, bilinear, pose_rt, to_camera, to_pixel
from vergence.vision.hue.fitness import FitnessContext

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


@dataclass(frozen=True)
class RefineSettings:
    """Settings of :func:`refine` (see the module docstring)."""

    rays: int = 24
    span: tuple[float, float] = (0.55, 1.5)
    step_px: float = 0.5
    min_contrast: float = 0.25
    iterations: int = 3
    passes: int = 2
    huber_px: float = 0.6
    reject_px: float = 2.0
    """From the second pass on, edges further than this from the outline are dropped."""
    edge_bias: bool = True
    max_step_m: float = 0.05
    """A refinement that moves the pose further than this from the GA's pose is rejected."""

    def __post_init__(self) -> None:
        if self.rays < 4:
            raise ValueError(f"rays must be >= 4, got {self.rays}")
        if not 0.0 < self.span[0] < 1.0 < self.span[1]:
            raise ValueError(f"span must be (a, b) with 0 < a < 1 < b, got {self.span}")
        if not self.step_px > 0 or self.iterations < 1 or self.passes < 1:
            raise ValueError("step_px must be > 0, iterations and passes >= 1")
        if not self.huber_px > 0:
            raise ValueError(f"huber_px must be > 0, got {self.huber_px}")


@dataclass(frozen=True)
class Refinement:
    """Outcome of :func:`refine`: values of the unknowns, pose, fit quality."""

    values: F64
    pose: F64
    """(7,) refined pose (x, y, z, qw, qx, qy, qz) in Σ_ref."""
    rms_px: float
    """RMS residual of the inlier edges (pixels)."""
    edges: I64
    """(2, n_balls) edges found per image and ball at the final pose."""
    bias_px: F64
    """(2,) outline-size terms per image (pixels, positive: outlines seen smaller)."""
    converged: bool


@njit(cache=True, nogil=True, fastmath=True)
def _edges_kernel(
    pose: F64, scores: NDArray[np.float32], rot: F64, tt: F64, k: F64, d: F64,
    hd: NDArray[np.bool_], centres: F64, radii: F64, rays: int, s0: float, s1: float,
    step_px: float, min_contrast: float, out: F64, meta: I64,
) -> int:  # pragma: no cover - compiled
    """Edge rays at ``pose``: ``out[n] = (dx, dy, dz)`` unit ray in camera ``meta[n, 0]``
    on ball ``meta[n, 1]``. Returns the number of edges."""
    rt = pose_rt(pose, 0)
    n = 0
    prof = np.empty(512)
    for b in range(centres.shape[0]):
        X, Y, Z = apply_rt(rt, centres[b, 0], centres[b, 1], centres[b, 2])
        for c in range(2):
            xc, yc, zc = to_camera(rot, tt, c, X, Y, Z)
            if zc <= 1e-3:
                continue
            xn = xc / zc
            yn = yc / zc
            rn = radii[b] / zc
            rpx = 0.5 * (k[c, 0] + k[c, 1]) * rn
            m = int((s1 - s0) * rpx / step_px) + 1
            if m < 4:
                continue
            if m > 512:
                m = 512
            ds = (s1 - s0) / (m - 1)
            img = scores[c, b]
            for j in range(rays):
                a = 2.0 * math.pi * (j + 0.5) / rays
                ca = math.cos(a)
                sa = math.sin(a)
                bad = False
                for i in range(m):
                    s = s0 + i * ds
                    u, v = to_pixel(k, d, hd, c, xn + s * rn * ca, yn + s * rn * sa)
                    inside, val = bilinear(img, u, v)
                    if not inside:
                        bad = True
                        break
                    prof[i] = val
                if bad:
                    continue
                pin = 0.0
                nin = 0
                pout = 1e9
                for i in range(m):
                    s = s0 + i * ds
                    if s <= 0.8:
                        pin += prof[i]
                        nin += 1
                    elif s >= 1.2 and prof[i] < pout:
                        pout = prof[i]
                if nin == 0 or pout > 1e8:
                    continue
                pin /= nin
                if pin - pout < min_contrast or prof[0] < 0.5 * (pin + pout):
                    continue
                level = 0.5 * (pin + pout)
                for i in range(1, m - 2):
                    if prof[i] < level and prof[i + 1] < level and prof[i + 2] < level:
                        frac = (prof[i - 1] - level) / (prof[i - 1] - prof[i])
                        s = s0 + (i - 1 + frac) * ds
                        ex = xn + s * rn * ca
                        ey = yn + s * rn * sa
                        nr = 1.0 / math.sqrt(ex * ex + ey * ey + 1.0)
                        if n < out.shape[0]:
                            out[n, 0] = ex * nr
                            out[n, 1] = ey * nr
                            out[n, 2] = nr
                            meta[n, 0] = c
                            meta[n, 1] = b
                            n += 1
                        break
    return n


@njit(cache=True, nogil=True, fastmath=True)
def _residual_kernel(
    poses: F64, rays: F64, meta: I64, n: int, rot: F64, tt: F64, k: F64,
    centres: F64, radii: F64, out: F64,
) -> None:  # pragma: no cover - compiled
    """``out[p, e]`` = f (∠(ray_e, C) − asin(R / |C|)) for pose row p and edge e."""
    nb = centres.shape[0]
    cc = np.empty((nb, 2, 3))
    for p in range(poses.shape[0]):
        rt = pose_rt(poses, p)
        for b in range(nb):
            X, Y, Z = apply_rt(rt, centres[b, 0], centres[b, 1], centres[b, 2])
            for c in range(2):
                xc, yc, zc = to_camera(rot, tt, c, X, Y, Z)
                cc[b, c, 0] = xc
                cc[b, c, 1] = yc
                cc[b, c, 2] = zc
        for e in range(n):
            c = meta[e, 0]
            b = meta[e, 1]
            cx = cc[b, c, 0]
            cy = cc[b, c, 1]
            cz = cc[b, c, 2]
            dx = rays[e, 0]
            dy = rays[e, 1]
            dz = rays[e, 2]
            crx = dy * cz - dz * cy
            cry = dz * cx - dx * cz
            crz = dx * cy - dy * cx
            dot = dx * cx + dy * cy + dz * cz
            alpha = math.atan2(math.sqrt(crx * crx + cry * cry + crz * crz), dot)
            dist = math.sqrt(cx * cx + cy * cy + cz * cz)
            ratio = radii[b] / dist
            beta = math.asin(ratio if ratio < 1.0 else 1.0)
            out[p, e] = 0.5 * (k[c, 0] + k[c, 1]) * (alpha - beta)


def find_edges(ctx: FitnessContext, pose: F64, s: RefineSettings) -> tuple[F64, I64]:
    """Edge rays ``(n, 3)`` and their ``(n, 2)`` (image, ball) at a (7,) pose."""
    nb = ctx.centres.shape[0]
    cap = 2 * nb * s.rays
    rays = np.empty((cap, 3))
    meta = np.empty((cap, 2), dtype=np.int64)
    cm = ctx.cams
    n = _edges_kernel(
        np.ascontiguousarray(pose, dtype=np.float64).reshape(1, -1), ctx.scores, cm.rot, cm.t,
        cm.k, cm.dist, cm.has_dist, ctx.centres, ctx.radii, s.rays, s.span[0], s.span[1],
        s.step_px, s.min_contrast, rays, meta,
    )
    return rays[:n], meta[:n]


def residuals(ctx: FitnessContext, poses: F64, rays: F64, meta: I64) -> F64:
    """(m, n) outline residuals (≈ pixels) of ``n`` edges for ``m`` poses (m, 7)."""
    P = np.ascontiguousarray(poses, dtype=np.float64)
    out = np.empty((P.shape[0], rays.shape[0]))
    cm = ctx.cams
    _residual_kernel(P, rays, meta, rays.shape[0], cm.rot, cm.t, cm.k, ctx.centres, ctx.radii,
                     out)
    return out


def outline_fit(ctx: FitnessContext, pose: F64, s: RefineSettings) -> tuple[I64, F64, F64]:
    """How well a (7,) pose's outlines fit the images. Per image and ball: the number of
    edges found, and the median distance (pixels; inf without edges) of the ball's edges from
    its predicted outline after removing the image's common outline-size offset (the median
    signed residual over all balls of that image, also returned per image: shading or blur
    that makes every ball look smaller by the same amount is not a pose error)."""
    rays, meta = find_edges(ctx, pose, s)
    nb = ctx.centres.shape[0]
    count = np.zeros((2, nb), dtype=np.int64)
    med = np.full((2, nb), np.inf)
    bias = np.zeros(2)
    if rays.shape[0]:
        r = residuals(ctx, np.asarray(pose, dtype=np.float64)[None], rays, meta)[0]
        _group_stats(r, meta, s.edge_bias, count, med, bias)
    return count, med, bias


@njit(cache=True, nogil=True)
def _group_stats(
    r: F64, meta: I64, use_bias: bool, count: I64, med: F64, bias: F64
) -> None:  # pragma: no cover - compiled
    for c in range(2):
        sel = meta[:, 0] == c
        if not sel.any():
            continue
        rc = r[sel]
        bias[c] = np.median(rc) if use_bias else 0.0
        mc = meta[sel, 1]
        for b in range(count.shape[1]):
            rb = rc[mc == b]
            count[c, b] = rb.shape[0]
            if rb.shape[0]:
                med[c, b] = np.median(np.abs(rb - bias[c]))


@njit(cache=True, nogil=True, fastmath=True)
def _normal_equations(
    R: F64, h: float, img: I64, n_bias: int, bias: F64, huber: float, reject: float
) -> tuple[F64, F64, float, F64]:  # pragma: no cover - compiled
    """From residuals ``R`` (1 + n, m) at x and at x + h e_j: the weighted (Huber, 0 beyond
    ``reject``) normal equations ``A = Jᵀ W J``, ``g = Jᵀ W r``, the cost ``Σ w r²`` and r.
    The last ``n_bias`` unknowns are the per-image outline-size terms (∂r/∂bias_c = −1)."""
    n = R.shape[0] - 1
    m = R.shape[1]
    k = n + n_bias
    A = np.zeros((k, k))
    g = np.zeros(k)
    r = np.empty(m)
    J = np.empty(k)
    cost = 0.0
    for e in range(m):
        c = img[e]
        re = R[0, e] - (bias[c] if n_bias else 0.0)
        r[e] = re
        a = abs(re)
        w = 1.0 if a <= huber else huber / a
        if a > reject:
            w = 0.0
        if w == 0.0:
            continue
        cost += w * re * re
        for j in range(n):
            J[j] = (R[1 + j, e] - R[0, e]) / h
        for j in range(n_bias):
            J[n + j] = -1.0 if c == j else 0.0
        for i in range(k):
            g[i] += w * J[i] * re
            for j in range(k):
                A[i, j] += w * J[i] * J[j]
    return A, g, cost, r


def refine(
    ctx: FitnessContext,
    values: F64,
    to_poses: Callable[[F64], F64],
    settings: RefineSettings | None = None,
) -> Refinement | None:
    """Refine the unknowns ``values`` (n,) of a pose on the outlines (module docstring).

    ``to_poses`` maps (m, n) values to (m, 7) poses in Σ_ref. Returns None when too few
    edges are found (fewer than 4 per unknown) or the normal equations are singular.
    """
    s = settings or RefineSettings()
    x = np.asarray(values, dtype=np.float64).copy()
    n = x.shape[0]
    nb = ctx.centres.shape[0]
    h = 1e-6
    n_bias = 2 if s.edge_bias else 0
    bias = np.zeros(2)
    converged = False
    eye = h * np.eye(n)
    r = np.empty(0)
    meta = np.empty((0, 2), dtype=np.int64)
    for k_pass in range(s.passes):
        rays, meta = find_edges(ctx, to_poses(x[None])[0], s)
        if rays.shape[0] < 4 * n + 2:
            return None
        img = np.ascontiguousarray(meta[:, 0])
        reject = s.reject_px if k_pass > 0 else math.inf
        R = residuals(ctx, to_poses(np.vstack([x, x + eye])), rays, meta)
        A, g, cost, r = _normal_equations(R, h, img, n_bias, bias, s.huber_px, reject)
        lam = 1e-3
        for _it in range(s.iterations):
            while True:  # Levenberg-Marquardt: damp until the cost goes down
                try:
                    delta = -np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), g)
                except np.linalg.LinAlgError:
                    return None
                xn = x + delta[:n]
                bn = bias + delta[n:] if n_bias else bias
                Rn = residuals(ctx, to_poses(np.vstack([xn, xn + eye])), rays, meta)
                An, gn, cn, rn = _normal_equations(Rn, h, img, n_bias, bn, s.huber_px, reject)
                if cn <= cost or lam > 1e6:
                    break
                lam *= 10.0
            if lam > 1e6:
                break
            x, bias, A, g, cost, r = xn, bn, An, gn, cn, rn
            lam = max(lam / 10.0, 1e-6)
            if float(np.max(np.abs(delta[:n]))) < 1e-6:
                converged = True
                break
    pose = to_poses(x[None])[0]
    inl = np.abs(r) <= 3.0 * s.huber_px
    rms = float(np.sqrt(np.mean(r[inl] ** 2))) if inl.any() else math.inf
    edges = np.zeros((2, nb), dtype=np.int64)
    np.add.at(edges, (meta[:, 0], meta[:, 1]), 1)
    return Refinement(x, pose, rms, edges, bias.copy(), converged)
