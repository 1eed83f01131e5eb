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


def test_reused_buffer_gives_fresh_scores_frame_after_frame() -> None:
    """A tracker's own score buffer (rows left as they are where they were and stay zero)
    holds, frame after frame, the scores a fresh stack gets: the marker moving over the
    image, a blank frame, a frame coloured all over, and a frame of another size."""
    from vergence.vision.bench import draw_marker, vergence_rig
    from vergence.vision.frame import StereoFrame
    from vergence.vision.hue.fitness import FitnessContext, ScoreBuffer
    from vergence.vision.hue.model import MarkerHueModel

    model = MarkerHueModel()
    rig = vergence_rig()
    frames = [draw_marker(rig, (x, 0.01 * k, 0.55 + 0.02 * k)) for k, x in
              enumerate((-0.06, 0.0, 0.05, 0.05))]
    blank = StereoFrame(0.0, np.zeros_like(frames[0].left), np.zeros_like(frames[0].right), rig)
    noisy = np.random.default_rng(2).integers(0, 256, frames[0].left.shape, dtype=np.uint8)
    full = StereoFrame(0.0, noisy, noisy[::-1].copy(), rig)
    small_rig = vergence_rig()
    from dataclasses import replace

    from vergence.vision.camera import CameraIntrinsics
    intr = CameraIntrinsics.from_fov(320, 240, 46.0)
    small_rig = replace(small_rig, left=intr, right=intr)
    small = draw_marker(small_rig, (0.01, 0.0, 0.6))
    buf = ScoreBuffer()
    seq = [frames[0], frames[1], blank, frames[2], full, frames[3], small, frames[0]]
    for k, f in enumerate(seq):
        got = model.prepare_reusing(f, buf)
        ref = FitnessContext.from_frame(f, model.sampling, model.scorer)
        assert np.array_equal(got.scores.view(np.uint32), ref.scores.view(np.uint32)), k
        assert not got.flat[got.scores.size:].any()  # the kernel's zero padding intact


def test_tracker_estimates_unchanged_by_the_reused_buffer() -> None:
    from vergence.vision.bench import draw_marker, vergence_rig
    from vergence.vision.rmga import RMGAConfig, RMGATracker

    rig = vergence_rig()
    frames = [draw_marker(rig, (0.02 - 0.004 * k, 0.015, 0.56 + 0.003 * k)) for k in range(6)]
    class Fresh:  # the marker model without its buffer-reusing prepare
        def __getattr__(self, name: str) -> object:
            if name == "prepare_reusing":
                raise AttributeError(name)
            return getattr(a.model, name)

    a, b = RMGATracker(RMGAConfig(seed=4)), RMGATracker(RMGAConfig(seed=4))
    b.model = Fresh()  # type: ignore[assignment]
    assert getattr(b.model, "prepare_reusing", None) is None
    for f in frames:
        ea, eb = a.update(f), b.update(f)
        assert np.array_equal(ea.position, eb.position) and ea.fitness == eb.fitness
        assert ea.valid == eb.valid and ea.reason == eb.reason
