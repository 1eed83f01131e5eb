"""The face's brightness search model (seed 003 eq. 18, Fig. 11): the second implementation of
:class:`vergence.vision.ga.model.SearchModel`, on the same GA and kernel family as the
marker's hue model.

The searching model is a set of 3-D points on the face in its frame Σ_M (x to the right of
the image of a viewer facing it, y down, z into the head): the *surface* S_in — points on
the skin (an ellipse of the face's half-width and half-height, on the head's ellipsoidal
cap) — and the *stripe* S_out — two rings around it, where hair and background are. Each
point is projected into both images (eq. 1-5, ``I r_i = f(φ, M r_i)``) and the brightness
``p`` (luma, 0..1) read there with bilinear interpolation. Per image ``c``::

    F_c(φ) = mean_{r ∈ S_in,c(φ)} p(r) − mean_{r ∈ S_out,c(φ)} p(r)
    F(φ)   = max(0, (F_L(φ) + F_R(φ)) / 2)                                   (eq. 18)

Seed 003 writes eq. 18 with sums; the means make F independent of the number of points and
of how many of them fall inside the image (points whose bilinear stencil leaves the image
count for neither side). A face brighter than its surroundings (skin against hair and a
darker background: the paper's "facial ratings and the surrounding luminance value change")
gives F ≈ 0.2-0.5; elsewhere F ≈ 0.

The stripe leaves out the 90° arc under the chin: the neck below it is skin as well, which
would count against a correct pose.

Pose: rows ``(x, y, z, qw, qx, qy, qz)`` of Σ_M in Σ_ref; the tracker reports the estimate as
``φ = [t, roll, pitch, yaw]`` (eq. 5) through :func:`rpy_of`. What the model can tell: the
position t in both images (stereo gives depth; the face's size in the image too), the roll
(the ellipse is taller than wide) weakly, yaw and pitch hardly — a brightness ellipse looks
almost the same turned 20° either way. The face tracker therefore searches t and yaw by
default (the face turned towards or away from a head that has itself turned) and holds roll
and pitch at 0.

Evidence (validity): in *each* image the contrast F_c must reach ``min_contrast``, at least
``min_in_view`` of the surface points must lie inside the image, and the surface must be
brighter than ``min_surface`` (something lit is there): a face seen by one camera only, or
a pose half off the face, is not a pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit
from numpy.typing import NDArray

from vergence.vision.frame import StereoFrame
from vergence.vision.ga.kernels import CameraArrays, apply_rt, bilinear, pose_rt, to_camera, to_pixel
from vergence.vision.ga.model import Evidence, Refined

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]
SIDES = ("left", "right")


def rpy_of(quat: F64) -> F64:
    """(roll, pitch, yaw) of a (w, x, y, z) quaternion of Σ_M in Σ_ref, in the face's own
    terms: roll about the viewing axis z, pitch about x (nodding), yaw about y (shaking the
    head); ``R = R_y(yaw) R_x(pitch) R_z(roll)``."""
    w, x, y, z = (float(v) for v in quat)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    pitch = math.asin(max(-1.0, min(1.0, -R[1, 2])))
    yaw = math.atan2(R[0, 2], R[2, 2])
    roll = math.atan2(R[1, 0], R[1, 1])
    return np.array([roll, pitch, yaw])


@dataclass(frozen=True)
class FaceShape:
    """The face model's geometry in Σ_M (metres): skin ellipse half-axes, the cap's bulge
    (``surface_z``: depth of the head's surface at x, y; None = flat), the stripe's rings."""

    half_width: float = 0.058
    half_height: float = 0.078
    rings: tuple[float, ...] = (0.0, 0.3, 0.55, 0.8)
    ring_points: tuple[int, ...] = (1, 8, 12, 16)
    stripe: tuple[float, ...] = (1.25, 1.45)
    stripe_points: int = 24
    chin_gap_deg: float = 90.0
    surface_z: Callable[[F64, F64], F64] | None = None

    def _z(self, x: F64, y: F64) -> F64:
        if self.surface_z is None:
            return np.zeros_like(x)
        return np.asarray(self.surface_z(x, y), dtype=np.float64)

    def surface(self) -> F64:
        """S_in: (n, 3) points on the skin."""
        pts: list[F64] = []
        for r, n in zip(self.rings, self.ring_points, strict=True):
            a = 2 * np.pi * (np.arange(n) + 0.5 * (len(pts) % 2)) / n
            pts.append(np.column_stack([r * self.half_width * np.cos(a), r * self.half_height * np.sin(a)]))
        xy = np.vstack(pts)
        return np.column_stack([xy, self._z(xy[:, 0], xy[:, 1])])

    def stripe_points_m(self) -> F64:
        """S_out: (m, 3) points of the stripe around the face (no points under the chin)."""
        gap = np.radians(self.chin_gap_deg) / 2
        out: list[F64] = []
        for s in self.stripe:
            a = np.linspace(0, 2 * np.pi, self.stripe_points, endpoint=False)
            a = a[np.abs(np.angle(np.exp(1j * (a - np.pi / 2)))) > gap]  # +y is down: the chin
            out.append(np.column_stack([s * self.half_width * np.cos(a), s * self.half_height * np.sin(a)]))
        xy = np.vstack(out)
        return np.column_stack([xy, self._z(xy[:, 0], xy[:, 1])])


@dataclass(frozen=True)
class FaceContext:
    """One frame for the face kernel: luma planes (2, H, W) float32 0..1 (left, right), the
    cameras, and the model's points."""

    luma: F32
    cams: CameraArrays
    inner: F64
    outer: F64


def luma(img: NDArray[np.uint8]) -> F32:
    """Brightness p of an RGB image, 0..1 (ITU-R 601 luma, OpenCV's RGB→gray)."""
    g = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)
    return np.asarray(g, dtype=np.float32) * np.float32(1.0 / 255.0)


@njit(cache=True, fastmath=True)
def _mean_at(
    luma: F32,
    cams_rot: F64,
    cams_t: F64,
    k: F64,
    d: F64,
    hd: NDArray[np.bool_],
    c: int,
    rt: tuple[float, ...],
    pts: F64,
) -> tuple[float, int]:  # pragma: no cover
    s = 0.0
    n = 0
    img = luma[c]
    for j in range(pts.shape[0]):
        x, y, z = apply_rt(rt, pts[j, 0], pts[j, 1], pts[j, 2])
        xc, yc, zc = to_camera(cams_rot, cams_t, c, x, y, z)
        if zc <= 1e-3:
            continue
        u, v = to_pixel(k, d, hd, c, xc / zc, yc / zc)
        inside, val = bilinear(img, u, v)
        if inside:
            s += val
            n += 1
    return s, n


@njit(cache=True, fastmath=True)
def face_kernel(
    poses: F64,
    luma: F32,
    rot: F64,
    t: F64,
    k: F64,
    d: F64,
    hd: NDArray[np.bool_],
    inner: F64,
    outer: F64,
    out: F64,
    detail: F64,
) -> None:  # pragma: no cover
    """Eq. 18 for every pose; ``detail`` (N, 2, 4): per image mean_in, mean_out, share of
    S_in inside the image, share of S_out inside."""
    n_in = inner.shape[0]
    n_out = outer.shape[0]
    for i in range(poses.shape[0]):
        rt = pose_rt(poses, i)
        f = 0.0
        for c in range(2):
            s_in, c_in = _mean_at(luma, rot, t, k, d, hd, c, rt, inner)
            s_out, c_out = _mean_at(luma, rot, t, k, d, hd, c, rt, outer)
            m_in = s_in / c_in if c_in > 0 else 0.0
            m_out = s_out / c_out if c_out > 0 else 0.0
            if c_in > 0 and c_out > 0:
                f += m_in - m_out
            detail[i, c, 0] = m_in
            detail[i, c, 1] = m_out
            detail[i, c, 2] = c_in / n_in
            detail[i, c, 3] = c_out / n_out
        out[i] = max(0.0, 0.5 * f)


@dataclass(frozen=True)
class FaceBrightnessModel:
    """Surface/stripe brightness model of a face (settings only; per-frame data in the
    context). See the module docstring."""

    shape: FaceShape = FaceShape()
    min_contrast: float = 0.08
    """Smallest F_c (mean_in − mean_out) in each image for a valid pose."""
    min_in_view: float = 0.75
    min_surface: float = 0.2

    @property
    def name(self) -> str:
        return "face-brightness"

    def prepare(self, frame: StereoFrame) -> FaceContext:
        frame.validate()
        planes = np.ascontiguousarray(np.stack([luma(frame.left), luma(frame.right)]))
        return FaceContext(
            planes,
            CameraArrays.from_rig(frame.rig),
            np.ascontiguousarray(self.shape.surface()),
            np.ascontiguousarray(self.shape.stripe_points_m()),
        )

    def _run(self, ctx: FaceContext, poses: F64, out: F64) -> F64:
        P = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, poses.shape[-1]))
        detail = np.empty((P.shape[0], 2, 4))
        c = ctx.cams
        face_kernel(P, ctx.luma, c.rot, c.t, c.k, c.dist, c.has_dist, ctx.inner, ctx.outer, out, detail)
        return detail

    def evaluate(self, ctx: FaceContext, poses: F64, out: F64) -> None:
        self._run(ctx, poses, out)

    def evidence(self, ctx: FaceContext, pose: F64) -> Evidence:
        f = np.empty(1)
        det = self._run(ctx, np.asarray(pose, dtype=np.float64).reshape(1, 7), f)[0]
        problems = []
        for c, side in enumerate(SIDES):
            m_in, m_out, view = det[c, 0], det[c, 1], det[c, 2]
            if view < self.min_in_view:
                problems.append(f"face out of the {side} image ({100 * view:.0f} % in view)")
            elif m_in < self.min_surface:
                problems.append(
                    f"nothing lit where the face should be in the {side} image (brightness {m_in:.2f})"
                )
            elif m_in - m_out < self.min_contrast:
                problems.append(
                    f"no face in the {side} image (contrast {m_in - m_out:.2f} < {self.min_contrast})"
                )
        return Evidence(not problems, "; ".join(problems), det)

    def propose(self, ctx: FaceContext, pose: F64) -> F64:
        return np.empty((0, 7))

    def refine(self, ctx: FaceContext, values: F64, to_poses: Callable[[F64], F64]) -> Refined | None:
        """No refinement: the brightness contrast has no sub-pixel edge objective here."""
        return None
