"""The face tracker (seed 003 eq. 18) on the RM-GA: kernel, evidence, lock, closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from vergence.config import config_from_dict
from vergence.errors import ImageError
from vergence.record import RunFile
from vergence.runner import run_config
from vergence.spatial import R_to_quat, inv_T, quat_to_R, transform_points
from vergence.systems import build_system
from vergence.vision.face.model import FaceBrightnessModel, luma, rpy_of
from vergence.vision.frame import StereoFrame
from vergence.vision.tracker import PoseTracker

CFG = {
    "system": "patient",
    "scene": {"width": 320, "height": 240},
    "tracker": {"kind": "face"},
    "run": {"duration": 7.5},
}


@pytest.fixture(scope="module")
def scene() -> tuple[StereoFrame, np.ndarray, PoseTracker]:
    sy = build_system(config_from_dict({**CFG, "patient": {"motion": "static"}}))
    fr = sy.source.capture()
    T = inv_T(fr.rig.T_world_ref) @ sy.scene.update(0.0)
    truth = np.r_[T[:3, 3], R_to_quat(T[:3, :3])]
    tracker = sy.tracker
    sy.close()
    return fr, truth, tracker


def _reference_f(model: FaceBrightnessModel, frame: StereoFrame, pose: np.ndarray) -> float:
    """Eq. 18 with plain NumPy/SciPy for poses whose points are all inside: per image the mean
    brightness of S_in minus the weighted mean of S_out (stripe and eyes), halved over both."""
    T = np.eye(4)
    T[:3, :3] = quat_to_R(pose[3:])
    T[:3, 3] = pose[:3]
    dark, w = model.shape.dark()
    assert w.sum() == pytest.approx(1.0)
    f = 0.0
    for img, k in ((frame.left, 0), (frame.right, 1)):
        p = luma(img)
        vals = []
        for pts in (model.shape.surface(), dark):
            uv = frame.rig.project(transform_points(T, pts))[k]
            vals.append(map_coordinates(p, [uv[:, 1], uv[:, 0]], order=1))
        f += vals[0].mean() - (w * vals[1]).sum()
    return max(0.0, f / 2)


def test_kernel_is_eq_18(scene) -> None:
    fr, truth, tracker = scene
    model = tracker.model
    ctx = model.prepare(fr)
    rng = np.random.default_rng(1)
    poses = np.tile(truth, (6, 1))
    poses[:, :3] += rng.normal(0, 0.01, (6, 3))
    out = np.empty(6)
    model.evaluate(ctx, poses, out)
    ref = [_reference_f(model, fr, p) for p in poses]
    assert out == pytest.approx(ref, abs=2e-4)
    # the true pose is a strong match; 5 cm sideways (half a face) a weak one
    f = np.empty(2)
    off = truth.copy()
    off[0] += 0.05
    model.evaluate(ctx, np.stack([truth, off]), f)
    assert f[0] > 0.3 and f[1] < 0.4 * f[0]


def test_tracker_locks_on_the_face(scene) -> None:
    fr, truth, tracker = scene
    tracker.reset(3)
    for _ in range(12):
        est = tracker.update(fr)
    assert est.valid and est.reason == ""
    assert np.linalg.norm(est.position - truth[:3]) < 0.015
    assert est.fitness > 0.25
    roll, pitch, _yaw = rpy_of(est.quat)
    assert roll == pytest.approx(0.0, abs=1e-9) and pitch == pytest.approx(0.0, abs=1e-9)


def test_evidence_says_why_there_is_no_face(scene) -> None:
    fr, truth, tracker = scene
    model = tracker.model
    black = StereoFrame(fr.t, np.zeros_like(fr.left), np.zeros_like(fr.right), fr.rig)
    ev = model.evidence(model.prepare(black), truth)
    assert not ev.valid and "nothing lit" in ev.reason
    # the right image shows only the wall (no face): that image is named
    wall = np.full_like(fr.right, 185)
    ev = model.evidence(model.prepare(StereoFrame(fr.t, fr.left, wall, fr.rig)), truth)
    assert not ev.valid and "right image" in ev.reason and "left" not in ev.reason
    tracker.reset(0)
    for _ in range(6):
        est = tracker.update(black)
    assert not est.valid and est.reason
    with pytest.raises(ImageError):
        tracker.update(StereoFrame(fr.t, fr.left[:, :, 0], fr.right, fr.rig))


def test_rpy_of_reads_back_a_yaw() -> None:
    c, s = np.cos(0.4), np.sin(0.4)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # about y_M: yaw
    assert rpy_of(R_to_quat(R)) == pytest.approx([0.0, 0.0, 0.4])


def test_side_to_side_closed_loop_with_the_face_tracker(tmp_path) -> None:
    """Seed 003 Sect. 6.2: 0.5 m to the side and back; the issue's targets."""
    out = tmp_path / "face.h5"
    res = run_config(config_from_dict(CFG), out)
    rf = RunFile(out)
    t = rf.tick["t"]
    g = 0.5 * (rf.tick["gaze_right"] + rf.tick["gaze_left"])
    e = np.linalg.norm(g - rf.tick["target_true"][:, :3], axis=1)[t > 0.5] * 1000
    assert np.sqrt(np.mean(e**2)) <= 30.0 and e.max() <= 60.0
    fit = rf.frame["fitness"][rf.frame["t"] > 0.2]
    assert fit.min() > 0.1 and rf.frame["valid"][rf.frame["t"] > 0.2].all()
    assert all(int(np.sum(res.clamps[k])) == 0 for k in ("speed", "position", "torque"))


def test_first_frame_lock_does_not_depend_on_the_seed(scene) -> None:
    """The best of several random starts on the first frame: no wrong-but-valid lock (half
    the face, or the face at the wrong depth) from any of these seeds (two of them lock
    wrongly from a single start)."""
    fr, truth, tracker = scene
    for seed in (3, 6, 8, 9):
        tracker.reset(seed)
        for _ in range(3):
            est = tracker.update(fr)
        assert est.valid and np.linalg.norm(est.position - truth[:3]) < 0.02, seed


def test_planes_skin_gates_brightness(scene) -> None:
    """'skin' reads the skin-coloured brightness: the grey wall reads dark, the face bright."""
    fr, truth, tracker = scene
    from vergence.vision.face.model import skin_luma

    p = skin_luma(fr.left)
    assert p[5:20, 5:20].mean() < 0.05 < 0.4 < luma(fr.left)[5:20, 5:20].mean()
    model = FaceBrightnessModel(tracker.model.shape, plane="skin_surface")
    ctx = model.prepare(fr)
    assert ctx.luma_out is not None and ctx.luma_out.shape == ctx.luma.shape
    f = np.empty(1)
    model.evaluate(ctx, truth[None], f)
    assert f[0] > 0.2
    with pytest.raises(ValueError, match="plane"):
        FaceBrightnessModel(plane="hue")
