"""The face layout model (eq. 18 areas with the face's inner structure) and the recorded face
video the face benchmarks use."""

from __future__ import annotations

import numpy as np
import pytest

from vergence.errors import ConfigError
from vergence.vision.face.layout import AREAS, FaceLayoutModel, _grid
from vergence.vision.face.video import mono_rig, read_video, recorded_face_video, video_model
from vergence.vision.frame import StereoFrame

W_IMG, H_IMG, HFOV = 200, 160, 50.0


def _drawn_face(u: float, v: float, width: float) -> np.ndarray:
    """A schematic face: the layout's surface areas skin-coloured and bright, its stripes dark,
    on a mid-grey background, with noise."""
    rng = np.random.default_rng(3)
    img = np.full((H_IMG, W_IMG, 3), 110.0)
    for _, side, rect, _w in AREAS:
        x0, x1, y0, y1 = (np.array(rect) * width + [u, u, v, v]).round().astype(int)
        img[max(y0, 0) : y1 + 1, max(x0, 0) : x1 + 1] = (210, 160, 130) if side == "in" else (40, 30, 30)
    img += rng.normal(0, 4, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def _pose(model: FaceLayoutModel, u: float, v: float, width: float) -> np.ndarray:
    cam = mono_rig(W_IMG, H_IMG, HFOV).left
    z = model.width_m * cam.fx / width
    return np.array([(u - cam.cx) * z / cam.fx, (v - cam.cy) * z / cam.fy, z, 1.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("score", ["ncc", "contrast"])
def test_layout_peaks_at_the_drawn_face(score: str) -> None:
    model = FaceLayoutModel(score=score)
    u, v, w = 100.0, 80.0, 60.0
    img = _drawn_face(u, v, w)
    ctx = model.prepare(StereoFrame(0.0, img, img, mono_rig(W_IMG, H_IMG, HFOV), index=0))
    poses = np.array(
        [_pose(model, u, v, w), _pose(model, u, v - 0.3 * w, w), _pose(model, u + 0.2 * w, v, w),
         _pose(model, u, v, 1.4 * w), _pose(model, u, v, 0.7 * w)]
    )
    out = np.empty(len(poses))
    model.evaluate(ctx, poses, out)
    assert out[0] > 0.15 and np.all(out[0] > out[1:] + 0.02), out
    ev = model.evidence(ctx, poses[0])
    assert ev.valid, ev.reason
    # an empty grey frame holds no face, and the evidence says why
    grey = np.full((H_IMG, W_IMG, 3), 120, np.uint8)
    ctx = model.prepare(StereoFrame(0.0, grey, grey, mono_rig(W_IMG, H_IMG, HFOV), index=0))
    ev = model.evidence(ctx, poses[0])
    assert not ev.valid and "no face" in ev.reason


def test_layout_areas_are_on_both_sides_and_symmetric() -> None:
    for side in ("in", "out"):
        pts, w = FaceLayoutModel().layout.points(side)
        assert len(pts) and np.isclose(w.sum(), 1.0)
        assert abs(float(np.sum(w * pts[:, 0]))) < 1e-9  # mirror-symmetric about the face's axis
    assert len(_grid((0.0, 0.1, 0.0, 0.1), 0.04)) >= 4


def test_recorded_face_video_is_a_real_sequence() -> None:
    frames = read_video(recorded_face_video())
    assert len(frames) == 120 and frames[0].shape == (144, 176, 3)
    # a video, not one still: consecutive frames differ, and the head moves over the clip
    d = [float(np.abs(frames[k + 1].astype(int) - frames[k]).mean()) for k in (0, 60)]
    assert min(d) > 0.5
    with pytest.raises(ConfigError, match="seed"):
        video_model("nose")


def test_learned_template_tells_faces_from_background_crops() -> None:
    """The learned layout (a template from the LFW subset) on its own data through the real
    kernel: each 25 x 25 crop enlarged into a frame and the model put on it; faces score
    above the validity cut, the subset's background crops below it."""
    from skimage import data

    from vergence.vision.face.layout import LEARNED_BOX, LearnedFaceLayout

    model = FaceLayoutModel(LearnedFaceLayout(box=LEARNED_BOX, photo=False))  # its own training crops
    crops = data.lfw_subset()
    rig = mono_rig(W_IMG, H_IMG, HFOV)
    size = 100  # crop width in the frame, px
    u, v = W_IMG / 2, H_IMG / 2
    pose = _pose(model, u - LEARNED_BOX[0] * size, v - LEARNED_BOX[1] * size, LEARNED_BOX[2] * size)

    def score(k: int) -> float:
        import cv2

        wide = round(model.layout.aspect * size)  # the crops are squares of a taller face
        big = cv2.resize((255 * crops[k]).astype(np.uint8), (wide, size), interpolation=cv2.INTER_LINEAR)
        img = np.full((H_IMG, W_IMG), 128, np.uint8)
        y0, x0 = round(v - size / 2), round(u - wide / 2)
        img[y0 : y0 + size, x0 : x0 + wide] = big
        rgb = np.ascontiguousarray(np.stack([img] * 3, axis=-1))
        # grey crops have no skin colour: judge the pattern alone
        m = FaceLayoutModel(model.layout, skin=False)
        ctx = m.prepare(StereoFrame(0.0, rgb, rgb, rig, index=0))
        out = np.empty(1)
        m.evaluate(ctx, pose[None], out)
        return float(out[0])

    faces = [score(k) for k in range(0, 100, 5)]
    other = [score(k) for k in range(100, 200, 5)]
    assert np.median(faces) > model.min_correlation > np.median(other)
    assert np.mean(np.array(faces) > model.min_correlation) >= 0.75
    assert np.mean(np.array(other) > model.min_correlation) <= 0.1


def test_track_face_learned_on_the_recorded_video(tmp_path) -> None:
    """`vergence track VIDEO --model face --face-model learned` on the first frames of the
    recorded carphone video: the face is found, and where OpenCV's cascade boxes it the
    tracker's centre is near the box's (the benchmark gives the full figures)."""
    import cv2
    from typer.testing import CliRunner

    from vergence.cli import app
    from vergence.vision.offline import read_rows

    frames = read_video(recorded_face_video())[:10]
    d = tmp_path / "frames"
    d.mkdir()
    for k, f in enumerate(frames):
        cv2.imwrite(str(d / f"{k:03d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    out = tmp_path / "face.csv"
    res = CliRunner().invoke(
        app,
        ["track", str(d), "--model", "face", "--face-model", "learned", "--hfov", "40",
         "--depth", "0.3,1.0", "--out", str(out), "--seed", "1"],
        env={"COLUMNS": "200"},
    )
    assert res.exit_code == 0, res.output
    rows = read_rows(out)
    assert np.mean([r["valid"] > 0.5 for r in rows]) >= 0.8
    casc = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")
    errs = []
    for f, r in zip(frames, rows, strict=True):
        det = casc.detectMultiScale(cv2.cvtColor(f, cv2.COLOR_RGB2GRAY), 1.1, 5, minSize=(20, 20))
        if len(det):
            x, y, w, h = max(det, key=lambda b: b[2] * b[3])
            errs.append(np.hypot(r["u"] - (x + w / 2), r["v"] - (y + h / 2)) / w)
    assert errs and np.median(errs) < 0.15
    bad = CliRunner().invoke(app, ["track", str(d), "--model", "face", "--face-model", "nose"])
    assert bad.exit_code == 2 and "seed or learned" in bad.output
