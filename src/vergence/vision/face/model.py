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

``propose`` offers the GA's best at other depths along its line of sight (see there).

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
    (``surface_z``: depth of the head's surface at x, y; None = flat), the stripe's rings, and
    optional dark ``features`` (discs ``(x, y, radius)``: the eyes) that belong to S_out."""

    half_width: float = 0.058
    half_height: float = 0.078
    rings: tuple[float, ...] = (0.0, 0.3, 0.55, 0.8)
    ring_points: tuple[int, ...] = (1, 8, 12, 16)
    stripe: tuple[float, ...] = (1.25, 1.45)
    stripe_points: int = 24
    chin_gap_deg: float = 90.0
    surface_z: Callable[[F64, F64], F64] | None = None
    features: tuple[tuple[float, float, float], ...] = ()
    feature_weight: float = 0.5
    """Share of S_out's mean that the features carry (the stripe carries the rest)."""

    def _z(self, x: F64, y: F64) -> F64:
        if self.surface_z is None:
            return np.zeros_like(x)
        return np.asarray(self.surface_z(x, y), dtype=np.float64)

    def surface(self) -> F64:
        """S_in: (n, 3) points on the skin (none on or next to a feature)."""
        pts: list[F64] = []
        for r, n in zip(self.rings, self.ring_points, strict=True):
            a = 2 * np.pi * (np.arange(n) + 0.5 * (len(pts) % 2)) / n
            pts.append(np.column_stack([r * self.half_width * np.cos(a), r * self.half_height * np.sin(a)]))
        xy = np.vstack(pts)
        for fx, fy, fr in self.features:
            xy = xy[np.hypot(xy[:, 0] - fx, xy[:, 1] - fy) > 1.6 * fr]
        return np.column_stack([xy, self._z(xy[:, 0], xy[:, 1])])

    def stripe_points_m(self) -> F64:
        """The stripe around the face (no points under the chin): (m, 3)."""
        gap = np.radians(self.chin_gap_deg) / 2
        out: list[F64] = []
        for s in self.stripe:
            a = np.linspace(0, 2 * np.pi, self.stripe_points, endpoint=False)
            a = a[np.abs(np.angle(np.exp(1j * (a - np.pi / 2)))) > gap]  # +y is down: the chin
            out.append(np.column_stack([s * self.half_width * np.cos(a), s * self.half_height * np.sin(a)]))
        xy = np.vstack(out)
        return np.column_stack([xy, self._z(xy[:, 0], xy[:, 1])])

    def feature_points(self) -> F64:
        """Points of the dark features (each disc's centre and six at 0.6 of its radius)."""
        if not self.features:
            return np.empty((0, 3))
        a = 2 * np.pi * np.arange(6) / 6
        xy = np.vstack(
            [
                np.vstack([[fx, fy], np.column_stack([fx + 0.6 * fr * np.cos(a), fy + 0.6 * fr * np.sin(a)])])
                for fx, fy, fr in self.features
            ]
        )
        return np.column_stack([xy, self._z(xy[:, 0], xy[:, 1])])

    def dark(self) -> tuple[F64, F64]:
        """S_out: the stripe and the features, (m, 3) points and (m,) weights summing to 1."""
        st, ft = self.stripe_points_m(), self.feature_points()
        if not len(ft):
            return st, np.full(len(st), 1.0 / len(st))
        w = np.concatenate(
            [
                np.full(len(st), (1.0 - self.feature_weight) / len(st)),
                np.full(len(ft), self.feature_weight / len(ft)),
            ]
        )
        return np.vstack([st, ft]), w


@dataclass(frozen=True)
class FaceContext:
    """One frame for the face kernel: luma planes (2, H, W) float32 0..1 (left, right), the
    cameras, and the model's points (S_in; S_out with its weights)."""

    luma: F32
    cams: CameraArrays
    inner: F64
    outer: F64
    outer_w: F64
    luma_out: F32 | None = None
    """The plane S_out reads (None: ``luma``, the same as S_in)."""


def _band(x: F32, lo0: float, lo1: float, hi1: float, hi0: float) -> F32:
    """1 on [lo1, hi1], falling linearly to 0 at lo0 and hi0."""
    up = (x - lo0) / (lo1 - lo0)
    down = (hi0 - x) / (hi0 - hi1)
    return np.clip(np.minimum(up, down), 0.0, 1.0).astype(np.float32)


#: Skin chroma band in YCrCb (8-bit): Cr 144-172 and Cb 90-116 count fully, fading to 0 by
#: Cr 137/180 and Cb 82/124. Chosen on the astronaut photo (skin Cr ≈ 149, Cb ≈ 110; blond
#: hair 140/107; the studio wall 135/122; the flag and the white shuttle Cb ≥ 120; the orange
#: suit Cr ≈ 191) and close to the classic skin ranges (Chai & Ngan 1999: Cr 133-173,
#: Cb 77-127).
SKIN_CR = (137.0, 144.0, 172.0, 180.0)
SKIN_CB = (82.0, 90.0, 116.0, 124.0)


def skin_luma(img: NDArray[np.uint8]) -> F32:
    """Brightness of skin-coloured pixels, 0..1: luma times a skin-chroma weight (1 in the
    skin band of :data:`SKIN_CR`/:data:`SKIN_CB`, 0 well outside); pixels of other colours
    read dark. A brightness-only plane lets a white stripe between dark ones (a flag), a
    white object against a dark one, pass for a face."""
    ycc = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2YCrCb).astype(np.float32)
    w = _band(ycc[..., 1], *SKIN_CR) * _band(ycc[..., 2], *SKIN_CB)
    return np.asarray(ycc[..., 0] * w * np.float32(1.0 / 255.0), dtype=np.float32)


def luma(img: NDArray[np.uint8]) -> F32:
    """Brightness p of an RGB image, 0..1 (ITU-R 601 luma, OpenCV's RGB→gray)."""
    g = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)
    return np.asarray(g, dtype=np.float32) * np.float32(1.0 / 255.0)


@njit(cache=True, nogil=True, fastmath=True)
def _sum_at(
    luma: F32,
    rot: F64,
    t: F64,
    k: F64,
    d: F64,
    hd: NDArray[np.bool_],
    c: int,
    rt: tuple[float, ...],
    pts: F64,
    w: F64,
) -> tuple[float, float]:  # pragma: no cover
    """(Σ w p over the points seen in image c, Σ w over them)."""
    s = 0.0
    seen = 0.0
    img = luma[c]
    for j in range(pts.shape[0]):
        x, y, z = apply_rt(rt, pts[j, 0], pts[j, 1], pts[j, 2])
        xc, yc, zc = to_camera(rot, t, c, x, y, z)
        if zc <= 1e-3:
            continue
        u, v = to_pixel(k, d, hd, c, xc / zc, yc / zc)
        inside, val = bilinear(img, u, v)
        if inside:
            s += w[j] * val
            seen += w[j]
    return s, seen


@njit(cache=True, nogil=True, fastmath=True)
def face_kernel(
    poses: F64,
    luma: F32,
    luma_out: F32,
    rot: F64,
    t: F64,
    k: F64,
    d: F64,
    hd: NDArray[np.bool_],
    inner: F64,
    w_in: F64,
    outer: F64,
    w_out: F64,
    out: F64,
    detail: F64,
) -> None:  # pragma: no cover
    """Eq. 18 for every pose: per image the weighted means of S_in and S_out over the points
    seen (S_in's weights 1/n each, S_out's summing to 1), their difference scaled by the
    shares of each seen — a face half out of view scores about half, and a pose cannot gain
    by pushing the stripe out of the image; ``detail`` (N, 2, 4): per image the two means
    and the two seen shares."""
    for i in range(poses.shape[0]):
        rt = pose_rt(poses, i)
        f = 0.0
        for c in range(2):
            s_in, v_in = _sum_at(luma, rot, t, k, d, hd, c, rt, inner, w_in)
            s_out, v_out = _sum_at(luma_out, rot, t, k, d, hd, c, rt, outer, w_out)
            m_in = s_in / v_in if v_in > 0 else 0.0
            m_out = s_out / v_out if v_out > 0 else 0.0
            f += (m_in - m_out) * v_in * v_out
            detail[i, c, 0] = m_in
            detail[i, c, 1] = m_out
            detail[i, c, 2] = v_in
            detail[i, c, 3] = v_out
        out[i] = max(0.0, 0.5 * f)


def face_seen_problem(det: F64, side: str, min_in_view: float, min_surface: float) -> str | None:
    """Why image ``side`` cannot show the face at a pose whose per-image detail ``det`` is
    (surface mean, stripe mean, share in view, ...): out of view or nothing lit there; None:
    the model's own score decides."""
    m_in, view = det[0], det[2]
    if view < min_in_view:
        return f"face out of the {side} image ({100 * view:.0f} % in view)"
    if m_in < min_surface:
        return f"nothing lit where the face should be in the {side} image (brightness {m_in:.2f})"
    return None


def contrast_problem(det: F64, side: str, min_contrast: float) -> str | None:
    """Eq. 18's surface − stripe brightness below ``min_contrast`` in image ``side``."""
    c = det[0] - det[1]
    return f"no face in the {side} image (contrast {c:.2f} < {min_contrast})" if c < min_contrast else None


def depth_shift_proposals(pose: F64, scales: F64, shifts: F64) -> F64:
    """``pose`` (7) moved along its line of sight to each of ``scales`` times its depth, each
    shifted by every (dx, dy) of ``shifts`` x ``shifts`` (m at the pose's depth, scaled with
    it), with its orientation and upright (roll let go): (2 · len(scales) · len(shifts)², 7)."""
    K, DX, DY, Q = np.meshgrid(scales, shifts, shifts, [0, 1], indexing="ij")
    K, DX, DY, Q = K.ravel(), DX.ravel(), DY.ravel(), Q.ravel()
    out = np.tile(pose, (K.size, 1))
    out[:, :3] = pose[:3] * K[:, None]
    out[:, 0] += DX * K
    out[:, 1] += DY * K
    out[Q == 1, 3:] = (1.0, 0.0, 0.0, 0.0)  # the same, upright (the roll let go)
    return out


@dataclass(frozen=True)
class FaceBrightnessModel:
    """Surface/stripe brightness model of a face (settings only; per-frame data in the
    context). See the module docstring."""

    shape: FaceShape = FaceShape()
    min_contrast: float = 0.08
    """Smallest F_c (mean_in − mean_out) in each image for a valid pose."""
    min_in_view: float = 0.75
    min_surface: float = 0.2
    plane: str = "luma"
    """The brightness p of eq. 18: ``"luma"`` (plain brightness, the paper's; default: the
    patient scene), ``"skin"`` (:func:`skin_luma` for both areas) or ``"skin_surface"``
    (S_in reads :func:`skin_luma`, S_out plain luma: the surface must be lit skin, the stripe
    and eyes dark in plain brightness; the face video, whose clutter plain brightness mistakes
    for faces)."""

    def __post_init__(self) -> None:
        if self.plane not in ("skin", "luma", "skin_surface"):
            raise ValueError(f"plane must be 'skin', 'luma' or 'skin_surface', got {self.plane!r}")

    @property
    def name(self) -> str:
        return "face-brightness"

    @property
    def width_m(self) -> float:
        """The face width the model's size means (m): the skin ellipse's width."""
        return 2 * self.shape.half_width

    def brightness(self, img: NDArray[np.uint8]) -> F32:
        """The plane S_in reads."""
        return luma(img) if self.plane == "luma" else skin_luma(img)

    def prepare(self, frame: StereoFrame) -> FaceContext:
        frame.validate()
        planes = np.ascontiguousarray(np.stack([self.brightness(frame.left), self.brightness(frame.right)]))
        out_planes = None
        if self.plane == "skin_surface":
            out_planes = np.ascontiguousarray(np.stack([luma(frame.left), luma(frame.right)]))
        dark, w = self.shape.dark()
        return FaceContext(
            planes,
            CameraArrays.from_rig(frame.rig),
            np.ascontiguousarray(self.shape.surface()),
            np.ascontiguousarray(dark),
            np.ascontiguousarray(w),
            out_planes,
        )

    def _run(self, ctx: FaceContext, poses: F64, out: F64) -> F64:
        P = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, poses.shape[-1]))
        detail = np.empty((P.shape[0], 2, 4))
        c = ctx.cams
        w_in = np.full(len(ctx.inner), 1.0 / len(ctx.inner))
        face_kernel(
            P,
            ctx.luma,
            ctx.luma if ctx.luma_out is None else ctx.luma_out,
            c.rot,
            c.t,
            c.k,
            c.dist,
            c.has_dist,
            ctx.inner,
            w_in,
            ctx.outer,
            ctx.outer_w,
            out,
            detail,
        )
        return detail

    def evaluate(self, ctx: FaceContext, poses: F64, out: F64) -> None:
        self._run(ctx, poses, out)

    def evidence(self, ctx: FaceContext, pose: F64) -> Evidence:
        f = np.empty(1)
        det = self._run(ctx, np.asarray(pose, dtype=np.float64).reshape(1, 7), f)[0]
        problems = []
        for c, side in enumerate(SIDES):
            p = (face_seen_problem(det[c], side, self.min_in_view, self.min_surface)
                 or contrast_problem(det[c], side, self.min_contrast))
            if p:
                problems.append(p)
        return Evidence(not problems, "; ".join(problems), det)

    def propose(self, ctx: FaceContext, pose: F64) -> F64:
        """The best pose at other depths along its line of sight (0.55-1.8 times: a larger or
        smaller face at the same image position), each shifted on a 7 x 7 grid of up to 0.6
        of the face's half-width sideways and up/down, with its orientation and upright
        (roll 0 in Σ_ref): (1078, 7) poses. The GA, whose genes are
        x, y, z, seldom changes the depth without moving the face in the image, so it sticks
        at a face of the wrong size (measured on the astronaut video: a 72 px face taken for
        35 or 102 px from some random starts); evaluating them costs about a millisecond."""
        P = np.asarray(pose, dtype=np.float64).reshape(7)
        h = self.shape.half_width
        k = np.array([0.55, 0.65, 0.75, 0.85, 0.93, 1.0, 1.07, 1.18, 1.3, 1.5, 1.8])
        g = np.array([-0.6, -0.4, -0.2, 0.0, 0.2, 0.4, 0.6]) * h
        return depth_shift_proposals(P, k, g)

    def refine(self, ctx: FaceContext, values: F64, to_poses: Callable[[F64], F64]) -> Refined | None:
        """No refinement: the brightness contrast has no sub-pixel edge objective here."""
        return None
