"""Exposure and noise normalisation of a face video's frame before the face model reads it
(issue 8, held-out inputs: the recorded video dimmed x 0.5 and with sensor noise σ 12 DN).

The learned layout's correlation (:func:`~vergence.vision.face.layout.layout_ncc_kernel`) is
gain- and offset-free, but three things in front of it are not: the skin gate reads the
absolute warmth Cr − Cb (:func:`~vergence.vision.face.layout.warm_skin`), which halves with
the brightness (the face's +20 to +30 falls into the gate's ramp, while a dark background's
does not change much); the correlation's noise floor and the surface's minimum brightness are
in absolute brightness units; and at a small face the points read the finest pyramid level,
where sensor noise is at full strength. So, per frame and from the frame alone (never the
cascade's output or any truth):

* **gain** (:func:`exposure_gain`): a frame whose bright end (the 99th percentile of luma)
  is under ``gain_to`` is scaled up so that it reaches it (at most ``max_gain``); a frame
  already exposed to its bright end (the recorded video as shipped: 99th percentile 240-255
  DN; its gamma 0.5 and 2.0 copies too) is left as it is. A gamma change keeps the bright
  end, so it is not undone — the correlation does not need it undone;
* **noise** (:func:`noise_sigma`): the image noise σ is estimated from the frame's luma by
  the median absolute value of Immerkær's 3 x 3 operator (the difference of two Laplacians,
  zero on any locally planar image; median, so edges hardly count) — 0.25-1.25 DN on the
  recorded video and its compressed copy, 8 DN (luma) with σ 12 DN per colour channel added;
  above ``noise_from`` the frame is blurred with a Gaussian of σ_b = σ / ``noise_per_px``
  (white noise falls by 1 / (2 √π σ_b) under it), at most ``max_blur`` px, before its luma
  and skin gate are taken.

Both steps leave a clean, well-exposed frame exactly as it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

U8 = NDArray[np.uint8]

_IMMERKAER = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)


def _luma8(img: U8) -> NDArray[np.float32]:
    return np.asarray(cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY), dtype=np.float32)


def exposure_gain(img: U8, gain_to: float, max_gain: float = 4.0) -> float:
    """The gain (>= 1) that brings the 99th percentile of the frame's luma up to ``gain_to``
    (0..1 of full scale); 1 where it is there already (or the frame is black)."""
    p = float(np.percentile(_luma8(img), 99.0)) / 255.0
    if p <= 0.0:
        return 1.0
    return float(min(max_gain, max(1.0, gain_to / p)))


def noise_sigma(img: U8) -> float:
    """The frame's luma noise σ (DN, 8-bit), Immerkær's operator's median absolute value
    over the interior (for white noise of σ the operator's output has σ · 6, its median
    absolute value 0.6745 of that)."""
    y = _luma8(img)
    if min(y.shape) < 3:
        return 0.0
    c = cv2.filter2D(y, -1, _IMMERKAER)[1:-1, 1:-1]
    return float(np.median(np.abs(c)) / (0.6745 * 6.0))


@dataclass(frozen=True)
class FrameNormaliser:
    """The gain and noise steps (see the module docstring); ``gain_to = 0`` or
    ``noise_from = inf`` turns a step off."""

    gain_to: float = 0.94
    """Target of the 99th luma percentile (0..1): 240 DN."""
    max_gain: float = 4.0
    noise_from: float = 3.0
    """Noise σ (DN luma) above which the frame is blurred."""
    noise_per_px: float = 8.0
    """σ_b = σ / noise_per_px (px): 1 px, the pyramid's level-1 blur, at σ 8 DN."""
    max_blur: float = 1.2
    """Largest σ_b (px): more blur takes a small face's eyes and mouth with the noise (on the
    σ 12 DN copy σ_b ≥ 1.6 px lost the face to the head alias; docs/patient.md)."""

    def problems(self) -> list[str]:
        bad = []
        if not 0.0 <= self.gain_to <= 1.0:
            bad.append(f"gain_to must be in [0, 1], got {self.gain_to}")
        if self.max_gain < 1.0:
            bad.append(f"max_gain must be >= 1, got {self.max_gain}")
        if self.noise_per_px <= 0 or self.max_blur < 0:
            bad.append(f"noise_per_px must be > 0 and max_blur >= 0, got {self.noise_per_px}, "
                       f"{self.max_blur}")
        return bad

    def __post_init__(self) -> None:
        bad = self.problems()
        if bad:
            raise ValueError("; ".join(bad))

    def blur_sigma(self, img: U8) -> float:
        """The blur σ_b (px) for this frame's noise; 0 below ``noise_from``."""
        s = noise_sigma(img)
        return min(self.max_blur, s / self.noise_per_px) if s > self.noise_from else 0.0

    def __call__(self, img: U8) -> U8:
        """The frame as the model reads it (the same array where neither step applies)."""
        out = img
        sb = self.blur_sigma(img)
        if sb > 0:
            out = np.asarray(cv2.GaussianBlur(np.ascontiguousarray(out), (0, 0), sb), dtype=np.uint8)
        g = exposure_gain(out, self.gain_to, self.max_gain) if self.gain_to > 0 else 1.0
        if g > 1.0:
            out = np.clip(out.astype(np.float32) * np.float32(g) + 0.5, 0, 255).astype(np.uint8)
        return out
