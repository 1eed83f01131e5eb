"""Hue score images p(r) for the marker balls (seed 000 Sect. 2, seed 001 eq. 8).

The seeds write the fitness with ``p(I r_i)``, "the hue value" of the image at a sampling
point, scored against the colour of the ball the point belongs to. vergence turns each RGB
image into one float32 *score image per ball*, ``p_k(u, v) ∈ [0, 1]``:

``p_k = h_k(H) · g_s(S) · g_v(V)``

* ``h_k`` — a *graded* hue match: a raised cosine of the circular hue distance
  ``d = |H − H_k|`` (degrees, wrapped to 0..180): ``h = ½ (1 + cos(π d / Δ))`` for
  ``d < Δ``, else 0, with half-width ``Δ = 45°`` by default. Red/green/blue sit 120° apart,
  so the windows of different balls never overlap, and a shaded or slightly tinted pixel
  scores a little less instead of dropping from 1 to 0. Graded scores plus bilinear sampling
  keep the fitness continuous in the pose (DESIGN.md, "Notes on the fitness").
* ``g_s``, ``g_v`` — smoothstep gates on saturation and value: grey, white (specular
  highlights) and black pixels have an undefined or meaningless hue and score 0.
  Defaults: S ramps 0.20 → 0.45, V ramps 0.03 → 0.10. The value gate is low on purpose: in
  dim light (30 % of the default lighting, ``benchmarks/rmga_acceptance.py``) the shaded half
  of a ball has V ≈ 0.1; a gate at 0.08 → 0.20 cut it off, every ball looked like its lit
  crescent and both the RM-GA and the blob baseline were 1.8-2.2 mm RMS off (towards the
  light); with 0.03 → 0.10 the refined RM-GA is at 0.16 mm there, as in full light, and the
  blob baseline at 0.17 mm.

OpenCV's ``COLOR_RGB2HSV_FULL`` is used on the uint8 image (H quantised to 256 steps over
360°, i.e. 1.4°), and the three factors are 256-entry look-up tables; one compiled pass
(:func:`_score_planes`) reads each pixel's H, S, V once and writes all balls' scores, the
same float32 products ``h_k · (g_s · g_v)`` as OpenCV's ``LUT`` and ``multiply`` (bit for
bit). Measured on this 2-core machine, one 640x480 image, one core, min of 40 in one process
(the pair before/after: ``benchmarks/speed_compare.py``, ``prepare_ms``): the
OpenCV chain (split, five LUTs, four multiplies, a float32 temporary per step) 1.07-1.40 ms
at load 6 and 4.5-16 ms at load 14, the compiled pass 0.83 ms at either (0.31 ms of it the
HSV conversion, 0.51 ms the planes).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numba import njit
from numpy.typing import NDArray

from vergence.marker import DEFAULT_MARKER, Marker3D

F32 = NDArray[np.float32]


def _smoothstep(x: NDArray[np.float64], lo: float, hi: float) -> NDArray[np.float64]:
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


@dataclass(frozen=True)
class HueScorer:
    """Turns an RGB uint8 image into ``(n_balls, H, W)`` float32 hue scores in [0, 1]."""

    hues_deg: tuple[float, ...] = tuple(float(h) for h in DEFAULT_MARKER.hues_deg())
    half_width_deg: float = 45.0
    sat_lo: float = 0.20
    sat_hi: float = 0.45
    val_lo: float = 0.03
    val_hi: float = 0.10
    _hue_lut: F32 = field(init=False, repr=False, compare=False)
    _sat_lut: F32 = field(init=False, repr=False, compare=False)
    _val_lut: F32 = field(init=False, repr=False, compare=False)
    _lit: tuple[int, int] = field(init=False, repr=False, compare=False)
    """The smallest S and V bytes whose gate is above 0 (256: none): a pixel below either
    scores 0 for every ball (the gates are smoothsteps, non-decreasing)."""

    def __post_init__(self) -> None:
        if not 0.0 < self.half_width_deg <= 180.0:
            raise ValueError(f"half_width_deg must be in (0, 180], got {self.half_width_deg}")
        if not (
            0.0 <= self.sat_lo < self.sat_hi <= 1.0 and 0.0 <= self.val_lo < self.val_hi <= 1.0
        ):
            raise ValueError("gates need 0 <= lo < hi <= 1 for saturation and value")
        levels = np.arange(256, dtype=np.float64)
        hue = levels * (360.0 / 256.0)  # OpenCV FULL: H_byte = H_deg * 256 / 360
        luts = []
        for h0 in self.hues_deg:
            d = np.abs((hue - h0 + 180.0) % 360.0 - 180.0)
            w = np.where(
                d < self.half_width_deg, 0.5 * (1.0 + np.cos(np.pi * d / self.half_width_deg)), 0.0
            )
            luts.append(w)
        object.__setattr__(self, "_hue_lut", np.array(luts, dtype=np.float32))
        object.__setattr__(
            self, "_sat_lut", _smoothstep(levels / 255.0, self.sat_lo, self.sat_hi).astype(np.float32)
        )
        object.__setattr__(
            self, "_val_lut", _smoothstep(levels / 255.0, self.val_lo, self.val_hi).astype(np.float32)
        )
        lit = []
        for lut in (self._sat_lut, self._val_lut):
            on = np.flatnonzero(lut > 0)
            lit.append(int(on[0]) if on.size else 256)
            assert np.all(lut[lit[-1]:] > 0) and np.all(lut[:lit[-1]] == 0)
        object.__setattr__(self, "_lit", (lit[0], lit[1]))

    @classmethod
    def for_marker(cls, marker: Marker3D = DEFAULT_MARKER, **kw: float) -> HueScorer:
        return cls(hues_deg=tuple(float(h) for h in marker.hues_deg()), **kw)

    @property
    def n_balls(self) -> int:
        return len(self.hues_deg)

    def scores(self, rgb: NDArray[np.uint8], out: F32 | None = None,
               written: NDArray[np.uint8] | None = None) -> F32:
        """Score images ``(n_balls, H, W)`` float32 of one RGB uint8 image (H, W, 3).

        ``written`` (H,) uint8, with ``out`` kept from the last image of the same size: 1
        where a row of ``out`` may hold a non-zero score, 0 where it is all zeros already;
        an unlit row (see :func:`_score_planes`) marked 0 is then left as it is, and the
        marks are updated. None: every row of ``out`` is written."""
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.shape} {rgb.dtype}")
        hsv = np.asarray(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV_FULL), np.uint8)
        if out is None:
            out = np.empty((self.n_balls, rgb.shape[0], rgb.shape[1]), dtype=np.float32)
        if written is None or written.shape != (rgb.shape[0],):
            written = np.ones(rgb.shape[0], np.uint8)
        _score_planes(hsv, self._hue_lut, self._sat_lut, self._val_lut, self._lit[0],
                      self._lit[1], out, written)
        return out


@njit(cache=True, nogil=True)  # no fastmath: the products must round as OpenCV's multiply does
def _score_planes(
    hsv: NDArray[np.uint8], hue_lut: F32, sat_lut: F32, val_lut: F32, s_lit: int, v_lit: int,
    out: F32, written: NDArray[np.uint8],
) -> None:  # pragma: no cover - compiled
    """``out[k, y, x] = hue_lut[k, H] * (sat_lut[S] * val_lut[V])`` in float32.

    A row without a pixel at S >= ``s_lit`` and V >= ``v_lit`` (where both gates are above
    0) is all zeros, written as such without the look-ups: the same bytes (a gate of 0 times
    a hue score in [0, 1] is +0.0), in a 640x480 frame of the closed loop about three rows
    in four (the marker's colours fill a few; grey, white and dark pixels score 0); and
    not written at all where ``written[y]`` is 0 (the row holds zeros from an earlier image).
    ``written[y]`` is set to whether row y may now hold non-zeros."""
    h, w = hsv.shape[0], hsv.shape[1]
    gate = np.empty(w, dtype=np.float32)
    for y in range(h):
        lit = 0
        for x in range(w):
            lit += (hsv[y, x, 1] >= s_lit) & (hsv[y, x, 2] >= v_lit)
        if lit == 0:
            if written[y]:
                for k in range(hue_lut.shape[0]):
                    out[k, y, :] = 0.0
                written[y] = 0
            continue
        written[y] = 1
        for x in range(w):
            gate[x] = sat_lut[hsv[y, x, 1]] * val_lut[hsv[y, x, 2]]
        for k in range(hue_lut.shape[0]):
            lut = hue_lut[k]
            row = out[k, y]
            for x in range(w):
                row[x] = lut[hsv[y, x, 0]] * gate[x]


def hue_scores(rgb: NDArray[np.uint8], marker: Marker3D = DEFAULT_MARKER) -> F32:
    """Convenience: ``(n_balls, H, W)`` float32 scores with the default :class:`HueScorer`."""
    return HueScorer.for_marker(marker).scores(rgb)
