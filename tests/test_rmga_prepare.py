"""The RM-GA's per-frame image preparation writes the same score planes as OpenCV's
LUT/multiply chain, also where it skips the look-ups (rows that no ball's colour reaches)."""

from __future__ import annotations

import cv2
import numpy as np

from vergence.vision.hue.color import HueScorer


def _reference(sc: HueScorer, img: np.ndarray) -> np.ndarray:
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV_FULL)
    h, s, v = cv2.split(hsv)
    gate = cv2.multiply(cv2.LUT(s, sc._sat_lut[:, None]), cv2.LUT(v, sc._val_lut[:, None]))
    return np.stack([cv2.multiply(cv2.LUT(h, sc._hue_lut[k][:, None]), gate)
                     for k in range(sc.n_balls)])


def test_unlit_rows_are_the_same_zeros() -> None:
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (96, 128, 3), dtype=np.uint8)
    grey = rng.integers(0, 256, (96, 128, 1), dtype=np.uint8)
    img[::2] = np.repeat(grey, 3, axis=2)[::2]  # grey rows: S = 0
    img[1::4] //= 40  # dark rows: V < 0.03 (some of them also unsaturated)
    sc = HueScorer()
    s_lit, v_lit = sc._lit
    # pixels just at and below the gates' thresholds in one row each, saturated and bright
    edge = np.array([[[255, 255 - s_lit + 1, 255 - s_lit + 1]], [[255, 255 - s_lit, 255 - s_lit]]],
                    np.uint8)  # S just below / at the threshold (red)
    img[4, :2] = edge[:, 0]
    img[8, 0] = (v_lit, 0, 0)  # V at the threshold
    img[12, 0] = (v_lit - 1, 0, 0)  # V just below
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV_FULL)
    out = sc.scores(img)
    ref = _reference(sc, img)
    assert np.array_equal(out.view(np.uint32), ref.view(np.uint32))  # +0.0 where ref has +0.0
    rows_unlit = ~((hsv[..., 1] >= s_lit) & (hsv[..., 2] >= v_lit)).any(axis=1)
    assert rows_unlit.sum() > 30 and (~rows_unlit).sum() > 20  # both paths taken
    assert out[:, ~rows_unlit].max() > 0.5
    assert not rows_unlit[[4, 8]].any() and rows_unlit[12]  # at a threshold: lit; below: not


def test_every_colour_scores_as_opencv() -> None:
    """All 2^24 RGB colours (a 4096 x 4096 image, one row of 4096 colours at a time sharing
    R and the high bits of G)."""
    c = np.arange(1 << 24, dtype=np.uint32)
    img = np.stack([(c >> 16), (c >> 8) & 255, c & 255], axis=-1).astype(np.uint8)
    sc = HueScorer()
    for part in np.split(img.reshape(4096, 4096, 3), 8):
        assert np.array_equal(sc.scores(part).view(np.uint32), _reference(sc, part).view(np.uint32))
