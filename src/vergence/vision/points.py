"""Coloured point features and parallel-camera stereo of seed 004 (Sect. 2.2 and 3).

* Colour filters (:class:`ColourFilter`): a point feature is a blob of saturated colour in a
  hue band (the seed's "predefined filters implemented as lookup tables"; here a vectorised HSV
  test). Features are located by binary blob extraction and a sub-pixel centroid.
* Windows of interest (:func:`find_blob`): only a window around a predicted image position is
  processed (the seed projects the estimated feature location with eq. 5-6).
* Reconstruction (:func:`triangulate`, eq. 5-8): image coordinates are taken relative to the
  principal point (x right, y down); with baseline b and focal length f of the *model* (what the
  controller believes, not the true cameras) ``p^C`` follows from the two x and the mean y.
* Camera to base (:func:`H_CB`, eq. 9): the pan/tilt head's rotation ``Ry(α) Rx(β)``; both axes
  pass through the cameras' midpoint, so the transform is a pure rotation.
* Projection (:func:`project`, eq. 5-6): the inverse, used for the windows and for association.

Everything here works on the model's numbers only; the simulation's true cameras may differ
(mis-calibration studies).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]


@dataclass(frozen=True)
class StereoModel:
    """The controller's model of the head: baseline ``b`` (m), focal length ``f`` (px),
    principal point (cx, cy) (px)."""

    b: float
    f: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if not (self.b > 0 and self.f > 0):
            raise ValueError(f"stereo model needs b > 0 and f > 0, got b={self.b}, f={self.f}")


@dataclass(frozen=True)
class ColourFilter:
    """Pixels whose hue lies in ``[h_lo, h_hi]`` (OpenCV hue 0..180, wrapping if h_lo > h_hi),
    with saturation ≥ ``s_min`` and value ≥ ``v_min`` (0..255)."""

    name: str
    h_lo: int
    h_hi: int
    s_min: int = 150
    v_min: int = 110

    def mask(self, hsv: U8) -> NDArray[np.bool_]:
        h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
        hue = (
            (h >= self.h_lo) & (h <= self.h_hi)
            if self.h_lo <= self.h_hi
            else ((h >= self.h_lo) | (h <= self.h_hi))
        )
        return hue & (s >= self.s_min) & (v >= self.v_min)


#: the gripper's red LEDs and the blocks' spots (the scene's colours, assets/humanoid.xml)
LED_FILTER = ColourFilter("led", 172, 6, s_min=120, v_min=150)
SPOT_FILTERS = {
    "blue": ColourFilter("blue", 105, 125),
    "green": ColourFilter("green", 55, 80),
    "yellow": ColourFilter("yellow", 22, 34),
}


@dataclass(frozen=True)
class Blob:
    """A connected blob: centroid (u, v) in pixels (sub-pixel) and area (px)."""

    u: float
    v: float
    area: int


def to_hsv(img: U8) -> U8:
    """RGB (H, W, 3) uint8 → HSV (OpenCV ranges)."""
    return np.asarray(cv2.cvtColor(img, cv2.COLOR_RGB2HSV), dtype=np.uint8)


def blobs_in(mask: NDArray[np.bool_], u0: int = 0, v0: int = 0, min_area: int = 3) -> list[Blob]:
    """Connected blobs of a binary mask (8-connected) with centroids in full-image pixels
    (``u0, v0``: the window's corner)."""
    m = mask.astype(np.uint8)
    n, _lab, stats, cents = cv2.connectedComponentsWithStats(m, connectivity=8)
    out = []
    for i in range(1, n):
        a = int(stats[i, cv2.CC_STAT_AREA])
        if a >= min_area:
            out.append(Blob(float(cents[i, 0]) + u0, float(cents[i, 1]) + v0, a))
    return out


def window(shape: tuple[int, ...], u: float, v: float, half: int) -> tuple[int, int, int, int] | None:
    """The window of interest ``[v0:v1, u0:u1]`` of half-size ``half`` around (u, v), cut to
    the image; None if it lies outside."""
    h, w = shape[0], shape[1]
    if not (np.isfinite(u) and np.isfinite(v)):
        return None
    u0, u1 = max(int(u) - half, 0), min(int(u) + half + 1, w)
    v0, v1 = max(int(v) - half, 0), min(int(v) + half + 1, h)
    if u1 - u0 < 3 or v1 - v0 < 3:
        return None
    return u0, u1, v0, v1


def find_blobs(
    hsv: U8,
    filt: ColourFilter,
    u: float | None = None,
    v: float | None = None,
    half: int = 0,
    min_area: int = 3,
) -> list[Blob]:
    """Blobs of colour ``filt`` in the window of interest around (u, v) (whole image when
    ``u`` is None)."""
    if u is None or v is None:
        return blobs_in(filt.mask(hsv), min_area=min_area)
    win = window(hsv.shape, u, v, half)
    if win is None:
        return []
    u0, u1, v0, v1 = win
    return blobs_in(filt.mask(hsv[v0:v1, u0:u1]), u0, v0, min_area)


def nearest(blobs: list[Blob], u: float, v: float, gate: float) -> Blob | None:
    """The blob nearest (u, v) within ``gate`` px (None if none)."""
    best, bd = None, gate
    for b in blobs:
        dd = float(np.hypot(b.u - u, b.v - v))
        if dd <= bd:
            best, bd = b, dd
    return best


def largest(blobs: list[Blob]) -> Blob | None:
    return max(blobs, key=lambda b: b.area) if blobs else None


# --- eq. 5-9 -------------------------------------------------------------------------------
def triangulate(model: StereoModel, uv_left: tuple[float, float], uv_right: tuple[float, float]) -> F64:
    """``p^C`` of a point seen at pixel ``uv_left`` and ``uv_right`` (eq. 5-8).

    Image coordinates relative to the principal point: ``x = u - cx``, ``y = v - cy``; eq. 7
    averages the two y. Returns NaNs for a disparity ≤ 0 (at or beyond infinity).
    """
    xl, xr = uv_left[0] - model.cx, uv_right[0] - model.cx
    yl, yr = uv_left[1] - model.cy, uv_right[1] - model.cy
    d = xl - xr
    if not d > 1e-6:
        return np.full(3, np.nan)
    b = model.b
    return np.array([b * (xl + xr) / (2 * d), b * (yl + yr) / (2 * d), b * model.f / d])


def triangulation_cov(
    model: StereoModel, uv_left: tuple[float, float], uv_right: tuple[float, float], sigma_px: float
) -> F64:
    """3x3 covariance of eq. 8's ``p^C`` for independent pixel noise ``sigma_px`` on each of
    x_L, x_R, y_L, y_R (first-order propagation through eq. 8)."""
    xl, xr = uv_left[0] - model.cx, uv_right[0] - model.cx
    yl, yr = uv_left[1] - model.cy, uv_right[1] - model.cy
    d = xl - xr
    b, f = model.b, model.f
    d2 = d * d
    # columns: d/dxL, d/dxR, d/dyL, d/dyR
    J = np.array(
        [
            [-b * xr / d2, b * xl / d2, 0.0, 0.0],
            [-b * (yl + yr) / (2 * d2), b * (yl + yr) / (2 * d2), b / (2 * d), b / (2 * d)],
            [-b * f / d2, b * f / d2, 0.0, 0.0],
        ]
    )
    return (sigma_px * sigma_px) * (J @ J.T)


def H_CB(alpha: float, beta: float) -> F64:
    """Eq. 9: rotation of the camera frame C in the head base B at pan α, tilt β
    (``Ry(α) Rx(β)``, 3x3; the head's axes meet at the cameras' midpoint, no translation)."""
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    return np.array([[ca, sa * sb, sa * cb], [0.0, cb, -sb], [-sa, ca * sb, ca * cb]])


def project(model: StereoModel, p_C: F64) -> tuple[F64, F64]:
    """Eq. 5-6: (N, 3) points in C → (N, 2) left and right pixels (NaN behind the cameras)."""
    P = np.asarray(p_C, dtype=np.float64).reshape(-1, 3)
    z = P[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        zl = np.where(z > 1e-3, z, np.nan)
        y = model.f * P[:, 1] / zl + model.cy
        ul = model.f * (P[:, 0] + model.b / 2) / zl + model.cx
        ur = model.f * (P[:, 0] - model.b / 2) / zl + model.cx
    return np.column_stack([ul, y]), np.column_stack([ur, y])


def in_image(uv: F64, width: int, height: int, margin: float = 0.0) -> NDArray[np.bool_]:
    a = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    return (
        np.isfinite(a).all(axis=1)
        & (a[:, 0] >= margin)
        & (a[:, 0] <= width - 1 - margin)
        & (a[:, 1] >= margin)
        & (a[:, 1] <= height - 1 - margin)
    )


@dataclass(frozen=True)
class PointMeasurement:
    """A point feature seen in both images: pixels, ``p^B`` and its covariance in B."""

    uv_left: tuple[float, float]
    uv_right: tuple[float, float]
    p_B: F64  # noqa: N815 (the seed's frame superscript)
    cov_B: F64  # noqa: N815 (the seed's frame superscript)


def measure_point(
    model: StereoModel, R_BC: F64, left: Blob, right: Blob, sigma_px: float = 0.3
) -> PointMeasurement | None:
    """Eq. 8 then eq. 9 for one matched blob pair (None when the pair is not a valid match:
    disparity ≤ 0 or rows more than 6 px apart on parallel cameras)."""
    if abs(left.v - right.v) > 6.0:
        return None
    ul, ur = (left.u, left.v), (right.u, right.v)
    pC = triangulate(model, ul, ur)
    if not np.isfinite(pC).all():
        return None
    cov = triangulation_cov(model, ul, ur, sigma_px)
    return PointMeasurement(ul, ur, R_BC @ pC, R_BC @ cov @ R_BC.T)
