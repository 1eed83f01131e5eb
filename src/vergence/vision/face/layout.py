"""A face search model with the face's inner structure (seed 003 eq. 18, Fig. 11), for faces
the model was not fitted to: recorded video of an unknown person.

Seed 003 builds its searching model from *surface* areas S_in and *stripe* areas S_out and
scores a pose by the brightness of the surface against the stripes (eq. 18). The patient
scene's model (:class:`~vergence.vision.face.model.FaceShape`) takes S_in as the whole skin
ellipse and S_out as a ring around it plus the eyes. On real footage that outline is a poor
cue: hair, a forehead, a bright collar or a wall beside the head are as bright as the skin,
so the ellipse fits "face plus forehead and hair at a larger size" nearly as well as the face
and its size and centre drift (``benchmarks/face_landscape.py``). This model keeps eq. 18 and
its kernel (:func:`~vergence.vision.face.model.face_kernel`) and changes only *where* the
surface and the stripes are: the bright and dark areas every frontal face has, laid out in
units of the face's width W (the width of a frontal face box, cheek to cheek at the eyes,
the convention of OpenCV's frontal-face cascade), origin at the box centre (between the eyes
and the mouth, on the nose), x to the viewer's right, y down:

* surface S_in (skin, bright): the bridge of the nose between the eyes, the nose, the
  cheeks under the eyes, the chin under the mouth;
* stripes S_out (dark): the eye stripe (both eyes and the brows above them), the mouth
  stripe, and the two side stripes beyond the cheeks (hair, ears' shadow or background).

The proportions are textbook ones (eyes a third of the way down a face box and 0.4 W apart,
the mouth 0.4 W below the eyes), not fitted to any one face. Each area's points share the
area's weight (:data:`AREAS`), so a large area does not outvote a small one. Per image
F_c = weighted mean p(S_in) − weighted mean p(S_out), scaled by the shares seen, F = max(0,
(F_L + F_R)/2): eq. 18 with means, as in :mod:`vergence.vision.face.model`
(``score = "contrast"``); by default (``score = "ncc"``) that contrast is taken against the
spread of the brightness within the areas (a correlation, gain- and offset-free), the surface
gated by skin colour, each point reading a blur-pyramid level matched to its spacing.

What was measured (``benchmarks/face_landscape.py``, ``benchmarks/face_recorded.py``,
``benchmarks/face_video.py --model layout``; docs/patient.md): it does **not** do better than
the seed model. On the recorded ``carphone`` video its best pose is a "hair alias" (the
eyes' stripe on the hair, the mouth's on the eyes) 41-44 % of the face width above the face;
on the astronaut video its fitness has a minimum at the true size (her blond hair is bright
where the side stripes expect dark). It is kept, opt-in (``video_model("layout")``), as the
measured negative result of a hand-laid brightness layout. The same kernel with areas and
weights learned from data (:class:`LearnedFaceLayout`, ``video_model("learned")``) does
much better on the recorded video: with the random search 100 % of the cascade's frames
within 10 % of its face width for 5 of 10 GA seeds, 31-84 % for the others (mean 80 %;
target 90 %); with the deterministic scan of :mod:`vergence.vision.face.scan` 97-99 % for
every seed; it still fails where its best peak is not the face (the astronaut video, the
recorded video dimmed or noisier: docs/patient.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit
from numpy.typing import NDArray

from vergence.vision.face.model import (
    SIDES,
    contrast_problem,
    depth_shift_proposals,
    face_kernel,
    face_seen_problem,
    luma,
)
from vergence.vision.face.normalise import FrameNormaliser
from vergence.vision.frame import StereoFrame
from vergence.vision.ga.kernels import CameraArrays, apply_rt, bilinear, pose_rt, to_camera, to_pixel
from vergence.vision.ga.model import Evidence, Refined

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]

#: The areas of the layout: name, side ("in" = surface S_in, "out" = stripe S_out), rectangle
#: (x0, x1, y0, y1) in units of the face width W (box centre origin, y down), weight.
AREAS: tuple[tuple[str, str, tuple[float, float, float, float], float], ...] = (
    ("forehead", "in", (-0.22, 0.22, -0.44, -0.32), 0.8),
    ("nose bridge", "in", (-0.06, 0.06, -0.16, -0.02), 1.0),
    ("nose", "in", (-0.07, 0.07, 0.0, 0.14), 0.5),
    ("left cheek", "in", (-0.34, -0.12, 0.02, 0.18), 1.0),
    ("right cheek", "in", (0.12, 0.34, 0.02, 0.18), 1.0),
    ("upper lip", "in", (-0.10, 0.10, 0.18, 0.22), 0.4),
    ("left of the mouth", "in", (-0.31, -0.20, 0.26, 0.34), 0.6),
    ("right of the mouth", "in", (0.20, 0.31, 0.26, 0.34), 0.6),
    ("left temple", "in", (-0.43, -0.36, -0.15, -0.05), 0.4),
    ("right temple", "in", (0.36, 0.43, -0.15, -0.05), 0.4),
    ("chin", "in", (-0.12, 0.12, 0.40, 0.47), 0.5),
    ("left eye", "out", (-0.32, -0.15, -0.16, -0.08), 1.0),
    ("right eye", "out", (0.15, 0.32, -0.16, -0.08), 1.0),
    ("left brow", "out", (-0.34, -0.14, -0.26, -0.21), 0.4),
    ("right brow", "out", (0.14, 0.34, -0.26, -0.21), 0.4),
    ("mouth", "out", (-0.14, 0.14, 0.27, 0.33), 1.0),
    ("left side", "out", (-0.66, -0.56, -0.15, 0.25), 0.6),
    ("right side", "out", (0.56, 0.66, -0.15, 0.25), 0.6),
)


def _grid(rect: tuple[float, float, float, float], step: float) -> F64:
    x0, x1, y0, y1 = rect
    nx = max(2, round((x1 - x0) / step) + 1)
    ny = max(2, round((y1 - y0) / step) + 1)
    X, Y = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny))
    return np.column_stack([X.ravel(), Y.ravel()])


@dataclass(frozen=True)
class FaceLayout:
    """The layout's geometry: the face width ``width`` (m; 0.15 m is an adult's face box),
    the areas (:data:`AREAS`) and the sampling step (in units of W)."""

    width: float = 0.15
    areas: tuple[tuple[str, str, tuple[float, float, float, float], float], ...] = AREAS
    step: float = 0.04

    @property
    def cell(self) -> float:
        """Spacing of the points (m)."""
        return self.width * self.step

    def points(self, side: str) -> tuple[F64, F64]:
        """(n, 3) points (m, in Σ_M, z = 0: a frontal face is flat enough at this scale) and
        (n,) weights summing to 1 of S_in (``side = "in"``) or S_out (``"out"``)."""
        pts: list[F64] = []
        ws: list[F64] = []
        for _, s, rect, w in self.areas:
            if s != side:
                continue
            g = _grid(rect, self.step)
            pts.append(g)
            ws.append(np.full(len(g), w / len(g)))
        xy = np.vstack(pts) * self.width
        wa = np.concatenate(ws)
        return np.column_stack([xy, np.zeros(len(xy))]), wa / wa.sum()


@dataclass(frozen=True)
class MeanFaceLayout:
    """The surface and the stripes taken from the mean of 100 faces (scikit-image's LFW
    subset, 25 x 25 crops of 100 different people, mirrored and averaged): a point of the
    crop grid is surface (S_in) where the mean face is brighter than its own mean, stripe
    (S_out) where darker, weighted by how much. ``box`` = (centre x, centre y, width) of the
    face box in crop units (crop width 1, origin at the crop centre); the default takes the
    crop as the box. Measured (``benchmarks/face_landscape.py --model meanface``): the mean
    face is too smooth to tell a face from a bright shirt between dark lapels; on the
    carphone video its best pose is on the neck.
    """

    width: float = 0.15
    box: tuple[float, float, float] = (0.0, 0.0, 1.0)
    stride: int = 1
    """Use every ``stride``-th row and column of the 25 x 25 grid."""
    aspect: float = 1.0
    """Width over height of a crop cell on the face (the crops were resized to squares)."""

    @property
    def cell(self) -> float:
        """Spacing of the points (m)."""
        return self.width * self.stride / 25.0 / self.box[2]

    def template(self) -> F64:
        """The 25 x 25 brightness pattern whose sign makes S_in / S_out."""
        from skimage import data

        m = data.lfw_subset()[:100].astype(np.float64).mean(0)
        return np.asarray(0.5 * (m + m[:, ::-1]))

    def signed_points(self) -> tuple[F64, F64, F64]:
        """(n, 3) points (m, Σ_M, z = 0), (n,) weights summing to 1, (n,) signs."""
        m = self.template()[:: self.stride, :: self.stride]
        n = 25
        c = (np.arange(n)[:: self.stride] - (n - 1) / 2) / n
        X, Y = np.meshgrid(c, c)
        dev = (m - m.mean()).ravel()
        bx, by, bw = self.box
        xy = (np.column_stack([X.ravel() * self.aspect, Y.ravel()]) - (bx, by)) / bw * self.width
        keep = np.abs(dev) > 1e-6
        w = np.abs(dev[keep])
        return np.column_stack([xy[keep], np.zeros(int(keep.sum()))]), w / w.sum(), np.sign(dev[keep])

    def points(self, side: str) -> tuple[F64, F64]:
        pts, w, sg = self.signed_points()
        k = sg > 0 if side == "in" else sg < 0
        return pts[k], w[k] / w[k].sum()


def _z_rows(a: F64) -> F64:
    a = a.reshape(len(a), -1)
    return np.asarray((a - a.mean(1, keepdims=True)) / (a.std(1, keepdims=True) + 1e-6))


def _off_centre(faces: F64, rng: np.random.Generator, per_face: int = 6) -> F64:
    """Crops of each face shifted (0.25-0.5 of the crop) or scaled (0.6-0.75, 1.35-1.7 times)
    off its crop (the surround mirrored in): faces that are not centred, the near misses the
    GA must not settle on (a face 0.4 W too high matches dark hair with the eyes' stripe)."""
    import cv2

    out = []
    for f in faces:
        big = cv2.resize(f, (50, 50), interpolation=cv2.INTER_LINEAR)
        pad = cv2.copyMakeBorder(big, 50, 50, 50, 50, cv2.BORDER_REFLECT)
        for _ in range(per_face):
            s = float(rng.choice([0.6, 0.75, 1.0, 1.0, 1.35, 1.7]))
            dx, dy = rng.uniform(-0.5, 0.5, 2)
            if s == 1.0 and max(abs(dx), abs(dy)) < 0.25:
                dy = float(np.sign(dy + 1e-9) * rng.uniform(0.25, 0.5))
            c = 75 + np.array([dx, dy]) * 50
            half = 25 * s
            k = 50 / (2 * half)
            M = np.array([[k, 0, -(c[0] - half) * k], [0, k, -(c[1] - half) * k]])
            crop = cv2.warpAffine(pad, M, (50, 50))
            out.append(cv2.resize(crop, (25, 25), interpolation=cv2.INTER_AREA))
    return np.array(out)


#: The face box (OpenCV frontal-face convention) in the learned template's crop units:
#: (centre x, centre y, width), crop width 1, origin at the crop centre. (0, 0, 1) = the crop.
LEARNED_BOX: tuple[float, float, float] = (0.0, 0.0, 1.54)


#: The astronaut photo's face box (OpenCV's frontal-face cascade on the photo): centre x, y,
#: width, px. The learned template's hard negatives are cut around it.
ASTRONAUT_BOX = (224.0, 114.0, 95.0)


def _photo_crops(aspect: float, rng: np.random.Generator) -> tuple[F64, F64]:
    """(faces, non-faces) 25 x 25 crops from the astronaut photo (luma): her face at the
    template's crop (with small jitter), and hard negatives: the crop shifted 0.25-0.6 of
    its size or scaled 0.5-0.7 / 1.4-1.9 times around her face (hair, forehead, neck ring,
    collar: the aliases the GA settles on), and crops of the rest of the photo (flag, suit,
    shuttle, wall) at random places and sizes."""
    import cv2
    from skimage import data

    img = cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2GRAY).astype(np.float64) / 255.0
    hx, hy, hw = ASTRONAUT_BOX
    bx, by, bw = LEARNED_BOX
    side = hw / bw
    cx, cy = hx - bx * side, hy - by * side

    def crop(x: float, y: float, h: float) -> F64:
        w = aspect * h
        sx, sy = 25.0 / w, 25.0 / h  # the box (x ± w/2, y ± h/2) onto the 25 x 25 crop
        M = np.array([[sx, 0.0, -(x - w / 2) * sx], [0.0, sy, -(y - h / 2) * sy]])
        out = cv2.warpAffine(img, M, (25, 25), flags=cv2.INTER_AREA, borderMode=cv2.BORDER_REFLECT)
        return np.asarray(out, dtype=np.float64)

    pos = [crop(cx + dx * side, cy + dy * side, side * k)
           for dx, dy, k in rng.uniform([-0.04, -0.04, 0.95], [0.04, 0.04, 1.05], (20, 3))]
    neg = []
    for _ in range(120):
        k = float(rng.choice([0.5, 0.6, 0.7, 1.0, 1.0, 1.0, 1.4, 1.6, 1.9]))
        r, a = rng.uniform(0.25, 0.6), rng.uniform(0, 2 * np.pi)
        if k != 1.0:
            r *= rng.uniform(0, 1)
        neg.append(crop(cx + r * np.cos(a) * side, cy + r * np.sin(a) * side, side * k))
    H, W = img.shape
    while len(neg) < 320:
        h = rng.uniform(30, 160)
        x, y = rng.uniform(h / 2, W - h / 2), rng.uniform(h / 2, H - h / 2)
        if abs(x - cx) < side and abs(y - cy) < side:
            continue
        neg.append(crop(x, y, h))
    return np.array(pos), np.array(neg)


@lru_cache(maxsize=4)
def learned_template(
    ridge: float = 30.0, seed: int = 0, aspect: float = 1.0, photo: bool = True
) -> F64:
    """A 25 x 25 face template learned from data (Fisher's linear discriminant, ridge
    ``ridge``): faces = scikit-image's LFW subset (100 people, 25 x 25 crops) and their
    mirror images; non-faces = the subset's 100 background crops, mirrored, and six off-centre
    crops of each face (:func:`_off_centre`); with ``photo``, also the astronaut photo's face
    and its hard negatives (:func:`_photo_crops`, mirrored). Each patch is normalised to zero
    mean and unit spread, so the template's positive weights (surface: forehead, cheeks, nose)
    and negative ones (stripes: brows and eyes, mouth, the sides) say where a face is brighter
    or darker than its own mean; mirror-symmetric."""
    from skimage import data

    X = data.lfw_subset().astype(np.float64)
    faces, other = X[:100], X[100:]
    rng = np.random.default_rng(seed)
    pos = [faces, faces[:, :, ::-1]]
    neg = [other, other[:, :, ::-1], _off_centre(faces, rng)]
    if photo:
        pf, pn = _photo_crops(aspect, rng)
        pos += [pf, pf[:, :, ::-1]]
        neg += [pn, pn[:, :, ::-1]]
    P = _z_rows(np.concatenate(pos))
    Q = _z_rows(np.concatenate(neg))
    S = np.cov(P.T) + np.cov(Q.T) + ridge * np.eye(P.shape[1])
    w = np.linalg.solve(S, P.mean(0) - Q.mean(0)).reshape(25, 25)
    return np.asarray(0.5 * (w + w[:, ::-1]))


@dataclass(frozen=True)
class LearnedFaceLayout(MeanFaceLayout):
    """:class:`MeanFaceLayout`'s grid with the learned template's weights
    (:func:`learned_template`): surface where the weight is positive, stripe where negative,
    each point weighted by its weight's size."""

    aspect: float = 0.7
    """The LFW crops are squares of a face that is taller than wide: on a real face the
    template's cells are 0.7 times as wide as tall. (With square cells the tracker turned
    the flat template by about 50° about the vertical, cos 50° ≈ 0.64, to narrow it, on both
    the astronaut and the carphone video; 0.7 was then chosen on the carphone video.)"""
    ridge: float = 30.0
    photo: bool = True
    """Add the astronaut photo's face and its hard negatives to the training data."""

    def template(self) -> F64:
        return learned_template(self.ridge, aspect=self.aspect, photo=self.photo)


@dataclass(frozen=True)
class LayoutContext:
    """One frame for the layout: brightness planes (2, H, W) float32 0..1, the cameras, S_in
    and S_out with their weights."""

    luma: F32
    cams: CameraArrays
    inner: F64
    inner_w: F64
    outer: F64
    outer_w: F64
    pts: F64
    """S_in and S_out stacked (the correlation's points), with ``w`` (each side's summing to
    0.5) and ``sign`` (+1 S_in, −1 S_out)."""
    w: F64
    sign: F64
    ncam: int
    """2, or 1 where both images are the same image seen by the same camera (a monocular
    video, :func:`~vergence.vision.face.video.mono_rig`): evaluated once."""
    gate: F32
    """Per image the skin weight of each pixel, 0..1 (:func:`warm_skin`; ones when off)."""


#: Skin warmth band: Cr − Cb (8-bit YCrCb) of skin is positive whatever the person and the
#: white balance of ordinary footage (the astronaut photo's skin ≈ +39, the carphone
#: video's ≈ +20 to +30), while blue, grey and white things are at or below 0 (a blue
#: striped seat ≈ −20, a window ≈ +1, a beige ceiling ≈ +14) and saturated reds and oranges
#: far above (a flag's red stripes, an orange suit, a red bow tie: ≈ +100). Weight 0 at or
#: below ``WARM[0]``, 1 from ``WARM[1]`` to ``WARM[2]``, 0 again from ``WARM[3]``.
WARM = (2.0, 16.0, 60.0, 85.0)


def warm_skin(img: NDArray[np.uint8]) -> F32:
    """Skin weight of each pixel, 0..1, from its warmth Cr − Cb (:data:`WARM`): a broad,
    person-independent gate (not the narrow band of
    :func:`~vergence.vision.face.model.skin_luma`, fitted to one photo)."""
    import cv2

    ycc = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2YCrCb).astype(np.float32)
    d = ycc[..., 1] - ycc[..., 2]
    up = (d - WARM[0]) / (WARM[1] - WARM[0])
    down = (WARM[3] - d) / (WARM[3] - WARM[2])
    return np.clip(np.minimum(up, down), 0.0, 1.0).astype(np.float32)


@njit(cache=True, nogil=True, fastmath=True)
def layout_ncc_kernel(
    poses: F64,
    luma: F32,
    gate: F32,
    rot: F64,
    t: F64,
    k: F64,
    d: F64,
    hd: NDArray[np.bool_],
    pts: F64,
    w: F64,
    sign: F64,
    floor: float,
    cell: float,
    z_lo: float,
    z_hi: float,
    ncam: int,
    out: F64,
    detail: F64,
) -> None:  # pragma: no cover
    """Per pose and image: the weighted correlation of the brightness read at the layout's
    points with the layout's signs (+1 surface, −1 stripe), ``cov(p, s) / sqrt(var(p)
    var(s) + floor²/4)`` over the points seen (read on the level of the blur pyramid
    ``luma`` (L, 2, H, W) whose blur σ ≈ 2^l / 2 px matches the points' spacing, ``cell``
    metres, in the image: the areas' brightness, not single pixels), times the seen shares of surface and
    stripe; F = max(0, mean of the two images). ``detail`` (N, 2, 5): per image the
    weighted means of S_in and S_out, their seen shares, the correlation."""
    n = pts.shape[0]
    for i in range(poses.shape[0]):
        rt = pose_rt(poses, i)
        f = 0.0
        for c in range(ncam):
            # the pyramid level whose blur matches the layout's point spacing here
            _, _, oz = to_camera(rot, t, c, rt[0], rt[1], rt[2])
            lev = 0
            if oz > 1e-3:
                spacing = k[c, 0] * cell / oz
                while lev + 1 < luma.shape[0] and spacing >= 2.0 ** (lev + 1):
                    lev += 1
            img = luma[lev, c]
            sw = 0.0
            swp = 0.0
            swp2 = 0.0
            sws = 0.0
            swps = 0.0
            s_in = 0.0
            v_in = 0.0
            s_out = 0.0
            v_out = 0.0
            g_in = 0.0
            gimg = gate[c]
            for j in range(n):
                x, y, z = apply_rt(rt, pts[j, 0], pts[j, 1], pts[j, 2])
                xc, yc, zc = to_camera(rot, t, c, x, y, z)
                if zc <= 1e-3:
                    continue
                u, v = to_pixel(k, d, hd, c, xc / zc, yc / zc)
                inside, p = bilinear(img, u, v)
                if not inside:
                    continue
                wj = w[j]
                sw += wj
                swp += wj * p
                swp2 += wj * p * p
                sws += wj * sign[j]
                swps += wj * p * sign[j]
                if sign[j] > 0:
                    s_in += wj * p
                    v_in += wj
                    g_in += wj * bilinear(gimg, u, v)[1]
                else:
                    s_out += wj * p
                    v_out += wj
            r = 0.0
            if v_in > 0 and v_out > 0:
                mp = swp / sw
                ms = sws / sw
                cov = swps / sw - mp * ms
                vp = max(swp2 / sw - mp * mp, 0.0)
                vs = max(1.0 - ms * ms, 0.0)
                r = cov / np.sqrt(vp * vs + 0.25 * floor * floor)
            # the shares seen (each side's weights sum to 0.5), the surface's skin share
            r *= (2.0 * v_in) * (2.0 * v_out) * (g_in / v_in if v_in > 0 else 0.0)
            if oz < z_lo or oz > z_hi:  # outside the depths a face can have here: no face
                r = 0.0
            f += r
            detail[i, c, 0] = s_in / v_in if v_in > 0 else 0.0
            detail[i, c, 1] = s_out / v_out if v_out > 0 else 0.0
            detail[i, c, 2] = 2.0 * v_in
            detail[i, c, 3] = 2.0 * v_out
            detail[i, c, 4] = r
        if ncam == 1:  # one camera seen as both (a monocular video): F_L = F_R
            for q in range(5):
                detail[i, 1, q] = detail[i, 0, q]
        out[i] = max(0.0, f / ncam)


def _same_view(frame: StereoFrame) -> bool:
    """Both images one image seen by one camera (a monocular video's rig)."""
    r = frame.rig
    return bool(
        frame.left is frame.right
        and r.left == r.right
        and np.array_equal(r.T_ref_left, r.T_ref_right)
    )


@dataclass(frozen=True)
class FaceLayoutModel:
    """Eq. 18 on the face layout (see the module docstring); the same evidence rule as
    :class:`~vergence.vision.face.model.FaceBrightnessModel`."""

    layout: FaceLayout | MeanFaceLayout = FaceLayout()
    """The areas: hand-laid (:class:`FaceLayout`), the mean face or the learned template."""
    min_contrast: float = 0.08
    """``"contrast"`` score: the smallest mean S_in − mean S_out in each image."""
    min_correlation: float = 0.3
    """``"ncc"`` score: the smallest correlation in each image. 0.3 is above 98 % of the
    LFW subset's 100 background crops with the learned template (their median −0.11; the
    faces' 0.51, 5th percentile 0.25): ``tests/test_face_layout.py``."""
    min_in_view: float = 0.75
    min_surface: float = 0.15
    score: str = "ncc"
    """``"contrast"``: eq. 18 as written (mean S_in − mean S_out); ``"ncc"``: that contrast
    against the spread of the brightness within the areas (the correlation of brightness and
    layout, :func:`layout_ncc_kernel`)."""
    floor: float = 0.05
    """The correlation's noise floor (brightness units): areas whose contrast is well under
    it score low however regular they are (a plain wall)."""
    skin: bool = True
    """Gate the surface by skin colour (:func:`warm_skin`): the correlation is multiplied by
    the surface's mean skin weight, so a regular pattern of another colour (a striped seat, a
    window's frame) cannot pass for a face."""
    z_range: tuple[float, float] | None = None
    """Depths (m, along each camera's axis) a face can have: the scale prior of the rig and
    the scene (a phone held at arm's length: 0.3-1.0 m); outside, F = 0 (``"ncc"`` only).
    A brightness pattern matches small clutter better than a face (``face_landscape.py``:
    the best F at 0.4 times the true width), as a detector's smallest size keeps it off."""
    levels: int = 5
    """Levels of the blur pyramid the points read (σ = 0, 1, 2, 4, 8 px for 5)."""
    blur: float = 0.0
    """Gaussian blur of the brightness plane, σ in pixels (0: none): each point then reads
    the brightness of a small image area, as eq. 18's "brightness value in the image area"."""
    normalise: FrameNormaliser | None = None
    """Exposure and noise normalisation of each image before its brightness and skin gate
    are taken (:mod:`vergence.vision.face.normalise`; None: the images as they are)."""

    @property
    def name(self) -> str:
        return "face-layout"

    @property
    def width_m(self) -> float:
        """The face width the model's size means (m): the face box width."""
        return self.layout.width

    def brightness(self, img: NDArray[np.uint8]) -> F32:
        p = luma(img)
        if self.blur > 0:
            import cv2

            p = np.asarray(cv2.GaussianBlur(p, (0, 0), self.blur), dtype=np.float32)
        return p

    def skin_gate(self, img: NDArray[np.uint8]) -> F32:
        """The skin weight plane the surface is gated by (ones when ``skin`` is False)."""
        if not self.skin:
            return np.ones(img.shape[:2], np.float32)
        return warm_skin(img)

    def prepare(self, frame: StereoFrame) -> LayoutContext:
        frame.validate()
        import cv2

        left = frame.left if self.normalise is None else self.normalise(frame.left)
        right = left if frame.right is frame.left else (
            frame.right if self.normalise is None else self.normalise(frame.right))
        base = np.stack([self.brightness(left), self.brightness(right)])
        levels = [base]
        for lev in range(1, self.levels):
            sig = 0.5 * 2.0**lev
            levels.append(np.stack([cv2.GaussianBlur(b, (0, 0), sig) for b in base]))
        planes = np.ascontiguousarray(np.stack(levels), dtype=np.float32)
        inner, w_in = self.layout.points("in")
        outer, w_out = self.layout.points("out")
        return LayoutContext(
            planes,
            CameraArrays.from_rig(frame.rig),
            np.ascontiguousarray(inner),
            np.ascontiguousarray(w_in),
            np.ascontiguousarray(outer),
            np.ascontiguousarray(w_out),
            *self._signed(inner, w_in, outer, w_out),
            1 if _same_view(frame) else 2,
            np.ascontiguousarray(np.stack([self.skin_gate(left), self.skin_gate(right)])),
        )

    def _signed(self, inner: F64, w_in: F64, outer: F64, w_out: F64) -> tuple[F64, F64, F64]:
        if isinstance(self.layout, MeanFaceLayout):  # and LearnedFaceLayout
            pts, w, sg = self.layout.signed_points()
            w = w.copy()
            w[sg > 0] *= 0.5 / w[sg > 0].sum()
            w[sg < 0] *= 0.5 / w[sg < 0].sum()
            return np.ascontiguousarray(pts), np.ascontiguousarray(w), np.ascontiguousarray(sg)
        return (
            np.ascontiguousarray(np.vstack([inner, outer])),
            np.ascontiguousarray(np.concatenate([0.5 * w_in, 0.5 * w_out])),
            np.concatenate([np.ones(len(inner)), -np.ones(len(outer))]),
        )

    def _run(self, ctx: LayoutContext, poses: F64, out: F64) -> F64:
        P = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, poses.shape[-1]))
        c = ctx.cams
        if self.score == "ncc":
            zr = self.z_range or (0.0, np.inf)
            detail = np.empty((P.shape[0], 2, 5))
            layout_ncc_kernel(P, ctx.luma, ctx.gate, c.rot, c.t, c.k, c.dist, c.has_dist, ctx.pts, ctx.w,
                              ctx.sign, self.floor, self.layout.cell, zr[0], zr[1], ctx.ncam, out, detail)
            return detail
        detail = np.empty((P.shape[0], 2, 4))
        face_kernel(P, ctx.luma[0], ctx.luma[0], c.rot, c.t, c.k, c.dist, c.has_dist, ctx.inner, ctx.inner_w,
                    ctx.outer, ctx.outer_w, out, detail)
        return detail

    def evaluate(self, ctx: LayoutContext, poses: F64, out: F64) -> None:
        self._run(ctx, poses, out)

    def evidence(self, ctx: LayoutContext, pose: F64) -> Evidence:
        f = np.empty(1)
        det = self._run(ctx, np.asarray(pose, dtype=np.float64).reshape(1, 7), f)[0]
        problems = []
        for c, side in enumerate(SIDES):
            p = face_seen_problem(det[c], side, self.min_in_view, self.min_surface)
            if p is None and self.score == "ncc":
                if det[c, 4] < self.min_correlation:
                    p = f"no face in the {side} image (correlation {det[c, 4]:.2f} < {self.min_correlation})"
            elif p is None:
                p = contrast_problem(det[c], side, self.min_contrast)
            if p:
                problems.append(p)
        return Evidence(not problems, "; ".join(problems), det)

    def propose(self, ctx: LayoutContext, pose: F64) -> F64:
        """The best pose at other sizes along its line of sight (0.7-1.4 times its depth),
        shifted on a 5 x 5 grid of up to 0.16 W, with its roll and upright (see
        :meth:`FaceBrightnessModel.propose <vergence.vision.face.model.FaceBrightnessModel.propose>`)."""
        P = np.asarray(pose, dtype=np.float64).reshape(7)
        h = self.layout.width
        k = np.array([0.7, 0.8, 0.87, 0.93, 1.0, 1.07, 1.15, 1.25, 1.4])
        g = np.array([-0.16, -0.08, 0.0, 0.08, 0.16]) * h
        return depth_shift_proposals(P, k, g)

    def refine(self, ctx: LayoutContext, values: F64, to_poses: Callable[[F64], F64]) -> Refined | None:
        return None
