"""The face video's frame normalisation (vision/face/normalise.py): a clean, well-exposed
frame is read as it is; a dimmed copy and a noisy copy of the recorded video give the learned
tracker the same face as the original."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vergence.vision.face import video as face_video
from vergence.vision.face.normalise import FrameNormaliser, exposure_gain, noise_sigma
from vergence.vision.face.video import read_video, recorded_face_video, track_face_frames

HFOV, DEPTH = 40.0, (0.3, 1.0)
N = 8


@pytest.fixture(scope="module")
def carphone() -> list[np.ndarray]:
    return read_video(recorded_face_video())[:N]


def test_clean_frames_pass_unchanged_and_the_estimates_read_the_frame(carphone) -> None:
    norm = FrameNormaliser()
    img = carphone[0]
    assert norm(img) is img  # exposed to its bright end, no noise to speak of
    assert noise_sigma(img) < 2.0
    dim = (img // 2).astype(np.uint8)
    assert exposure_gain(dim, norm.gain_to) == pytest.approx(2 * exposure_gain(img, norm.gain_to), rel=0.05)
    back = norm(dim).astype(np.float64)
    lit = img > 40
    # brought up to the target's bright end (240 DN), not further: 240 / 250 of the original
    assert 0.9 < np.median(back[lit] / img[lit]) < 1.0
    rng = np.random.default_rng(3)
    noisy = np.clip(img + rng.normal(0, 12, img.shape), 0, 255).astype(np.uint8)
    # luma noise of σ 12 per channel: 12 · |(0.299, 0.587, 0.114)| ≈ 8 DN
    assert 6.5 < noise_sigma(noisy) < 9.5
    assert norm.blur_sigma(noisy) > 0.8 and norm.blur_sigma(img) == 0.0
    assert noise_sigma(norm(noisy)) < 0.5 * noise_sigma(noisy)
    very = np.clip(img + rng.normal(0, 40, img.shape), 0, 255).astype(np.uint8)
    assert norm.blur_sigma(very) == norm.max_blur  # capped: a small face keeps its eyes
    assert FrameNormaliser(gain_to=0.45)(dim) is dim  # a lower target leaves the dim frame
    with pytest.raises(ValueError):
        FrameNormaliser(gain_to=2.0)


def _centres(frames, **kw):
    rows = track_face_frames(frames, hfov_deg=HFOV, generations=15, seed=0, model="learned", depth=DEPTH,
                             **kw)
    return np.array([[r["u"], r["v"], r["width_px"]] for r in rows]), [r["valid"] for r in rows]


def test_dimmed_and_noisy_copies_track_the_same_face(carphone, monkeypatch) -> None:
    """The tracker's pose on each of the first frames and on their x 0.5 copy (and their
    σ 12 noisy copy) agree to 0.1 face width in centre and 10 % in size; without the
    normalisation the dimmed copy's first lock is the head, not the face (docs/patient.md)."""
    ref, ok = _centres(carphone)
    assert all(ok)
    rng = np.random.default_rng(12)
    copies = {
        "dim": [(f // 2).astype(np.uint8) for f in carphone],
        "noise": [np.clip(f + rng.normal(0, 12, f.shape), 0, 255).astype(np.uint8) for f in carphone],
    }
    for name, frames in copies.items():
        got, ok = _centres(frames)
        assert all(ok), name
        d = np.hypot(got[:, 0] - ref[:, 0], got[:, 1] - ref[:, 1]) / ref[:, 2]
        assert d.max() < 0.1, (name, d)
        assert np.abs(np.log(got[:, 2] / ref[:, 2])).max() < math.log(1.1), name
    monkeypatch.setattr(face_video, "LEARNED_NORMALISE", None)
    raw, _ = _centres(copies["dim"])
    assert raw[0, 2] > 1.2 * ref[0, 2]  # without it: the head, 1.3-1.7 times the face
