"""The deterministic scan of the face tracker (vision/face/scan.py): it finds the peak the
model's own fitness has, the tracker's first lock does not depend on the GA's seed, and a
challenger in the tracked face's place must win several scans in a row."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vergence.vision.face.scan import ScanSettings, image_poses, polish, scan
from vergence.vision.face.video import mono_rig, read_video, recorded_face_video, video_model, video_tracker
from vergence.vision.frame import StereoFrame

HFOV, DEPTH = 40.0, (0.3, 1.0)


@pytest.fixture(scope="module")
def carphone() -> list[np.ndarray]:
    return read_video(recorded_face_video())


def _ctx(model, img):
    rig = mono_rig(img.shape[1], img.shape[0], HFOV)
    return model.prepare(StereoFrame(0.0, img, img, rig, index=0)), rig.left


def test_scan_finds_the_model_peak_and_is_deterministic(carphone) -> None:
    """The scan's best is at least the best of a dense upright grid of the same fitness (its
    roll and polishing can only add), near that grid's peak, and the same on a second call."""
    model = video_model("learned", z_range=DEPTH)
    img = carphone[0]
    ctx, cam = _ctx(model, img)
    roll = 2 * math.asin(0.3)
    a = scan(model, ctx, cam, z_range=DEPTH, roll_max=roll)
    b = scan(model, ctx, cam, z_range=DEPTH, roll_max=roll)
    assert a and [f for f, _ in a] == [f for f, _ in b]
    assert all(a[k][0] >= a[k + 1][0] for k in range(len(a) - 1))
    # a denser upright grid (3 px, widths 9 % apart) over the whole image
    ws = model.width_m * cam.fx / np.geomspace(DEPTH[1] / 1.01, DEPTH[0] * 1.01, 15)
    U, V, W = np.meshgrid(np.arange(10, 166, 3.0), np.arange(10, 134, 3.0), ws, indexing="ij")
    G = np.column_stack([U.ravel(), V.ravel(), W.ravel(), np.zeros(U.size)])
    F = np.empty(len(G))
    model.evaluate(ctx, np.ascontiguousarray(image_poses(cam, model.width_m, G)), F)
    best = G[int(np.argmax(F))]
    f0, p0 = a[0]
    assert f0 >= F.max() - 0.005
    u = cam.fx * p0[0] / p0[2] + cam.cx
    v = cam.fy * p0[1] / p0[2] + cam.cy
    assert math.hypot(u - best[0], v - best[1]) < 0.15 * best[2]
    # an empty frame has nothing to find
    grey = np.full_like(img, 128)
    ctx, cam = _ctx(model, grey)
    assert scan(model, ctx, cam, z_range=DEPTH, roll_max=roll) == []
    assert ScanSettings(step=0.0).problems() and not ScanSettings().problems()


def test_polish_climbs_and_keeps_the_ranges(carphone) -> None:
    model = video_model("learned", z_range=DEPTH)
    ctx, cam = _ctx(model, carphone[0])
    start = image_poses(cam, model.width_m, np.array([[86.0, 66.0, 50.0, 0.1]]))
    f0 = np.empty(1)
    model.evaluate(ctx, start, f0)
    f, p = polish(model, ctx, start, step=0.05, ratio=1.06, roll_step=0.1, levels=3, z_range=DEPTH,
                  roll_max=0.2)
    assert f[0] >= f0[0] and DEPTH[0] < p[0, 2] < DEPTH[1]
    assert abs(2 * math.atan2(p[0, 6], p[0, 3])) <= 0.2 + 1e-9


def test_first_lock_does_not_depend_on_the_ga_seed(carphone) -> None:
    """With the scan, different GA seeds start on the same face (the scan decides the first
    lock) and stay on it over the first frames, within 10 % of OpenCV's box there."""
    import cv2

    casc = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")
    frames = carphone[:6]
    est = {}
    for seed in (0, 7):
        trk = video_tracker(176, HFOV, depth=DEPTH, model="learned", seed=seed)
        assert trk.scan is not None
        rig = mono_rig(176, 144, HFOV)
        est[seed] = [trk.update(StereoFrame(k / 30, f, f, rig, index=k)) for k, f in enumerate(frames)]
        assert trk.scans >= 2  # the first lock and the look at frame 5
    for k, f in enumerate(frames):
        a, b = est[0][k], est[7][k]
        assert a.valid and b.valid
        cam = trk._cam
        uv = [(cam.fx * e.position[0] / e.position[2] + cam.cx,
               cam.fy * e.position[1] / e.position[2] + cam.cy) for e in (a, b)]
        assert math.hypot(uv[0][0] - uv[1][0], uv[0][1] - uv[1][1]) < 2.0
        det = casc.detectMultiScale(cv2.cvtColor(f, cv2.COLOR_RGB2GRAY), 1.1, 5, minSize=(20, 20))
        if len(det):
            x, y, w, h = max(det, key=lambda d: d[2] * d[3])
            assert math.hypot(uv[0][0] - (x + w / 2), uv[0][1] - (y + h / 2)) <= 0.1 * w


def test_a_challenger_in_the_face_s_place_must_win_repeatedly(carphone) -> None:
    """The scan's best replaces a valid track at once when it is elsewhere, but in the tracked
    face's place (the head around it, a part of it) only after ``confirm`` winning scans."""
    trk = video_tracker(176, HFOV, depth=DEPTH, model="learned", seed=0)
    rig = mono_rig(176, 144, HFOV)
    trk.update(StereoFrame(0.0, carphone[0], carphone[0], rig, index=0))
    here = trk._last_valid.copy()
    assert here is not None
    same_place = here.copy()
    same_place[:3] *= 0.6  # the same direction, nearer: a larger head in the same place
    elsewhere = here.copy()
    elsewhere[0] += 0.15  # a face width to the side
    assert trk._concentric(same_place) and not trk._concentric(elsewhere)
    ctx = trk.model.prepare(StereoFrame(0.0, carphone[0], carphone[0], rig, index=0))

    def fake_scan(pose):
        def f(*_a, **_k):
            return [(trk.ga.best_fitness + 0.1, pose)]
        return f

    import vergence.vision.face.scan as scan_mod

    real = scan_mod.scan
    try:
        scan_mod.scan = fake_scan(same_place)
        before = trk.researched
        for k in range(trk.confirm - 1):
            trk._take_scan(ctx, 0.02)
            assert trk.researched == before, k
        trk._take_scan(ctx, 0.02)
        assert trk.researched == before + 1
        scan_mod.scan = fake_scan(elsewhere)
        trk._last_valid = here
        trk._take_scan(ctx, 0.02)
        assert trk.researched == before + 2
    finally:
        scan_mod.scan = real


def test_poses_on_the_edge_of_the_priors_are_refused() -> None:
    """A pose at the nearest or farthest depth of the prior, or at the end of the roll
    range, climbed a peak that lies outside: the scan does not return it and the tracker
    does not call it valid."""
    from vergence.vision.face.scan import on_prior_edge

    roll = math.radians(35)
    mid = np.array([0.0, 0.0, 0.6, 1.0, 0.0, 0.0, 0.0])
    far = mid.copy()
    far[2] = 0.999
    near = mid.copy()
    near[2] = 0.301
    turned = mid.copy()
    turned[3], turned[6] = math.cos(roll / 2), math.sin(roll / 2)
    assert not on_prior_edge(mid, DEPTH, roll)
    assert on_prior_edge(far, DEPTH, roll) and on_prior_edge(near, DEPTH, roll)
    assert on_prior_edge(turned, DEPTH, roll) and not on_prior_edge(turned, DEPTH, 0.0)
    trk = video_tracker(176, HFOV, depth=DEPTH, model="learned", seed=0)
    img = np.full((144, 176, 3), 128, np.uint8)
    ctx = trk.model.prepare(StereoFrame(0.0, img, img, mono_rig(176, 144, HFOV), index=0))
    ok, why = trk._judge(ctx, far, 0.5, [])
    assert not ok and "depth prior" in why
    # without the scan the earlier tracker's rule is unchanged (the evidence alone says no face)
    old = video_tracker(176, HFOV, depth=DEPTH, model="learned", seed=0, scan=False)
    assert old.scan is None and old.starts == 12
    ok, why = old._judge(ctx, far, 0.5, [])
    assert not ok and "depth prior" not in why


def test_a_peak_on_a_slope_out_of_the_depth_prior_is_not_taken() -> None:
    """A pattern whose fitness keeps rising toward sizes smaller than the depth prior allows
    has, inside the prior, only a slope with a small wobble near the edge (as on the
    astronaut video's hair, docs/patient.md); it outscores the face there, but it is not a
    maximum in scale inside the prior: ``climbs_out`` says so, and the scan with
    ``interior`` returns the face first, without it the slope."""
    from dataclasses import dataclass

    from vergence.vision.camera import CameraIntrinsics
    from vergence.vision.face.scan import climbs_out

    cam = CameraIntrinsics.from_fov(176, 144, HFOV)

    @dataclass(frozen=True)
    class TwoPeaks:
        """F of a face at (60, 70) px, 0.6 m, against a pattern at (120, 50) whose F peaks
        at 1.4 m (beyond the prior's 1.0 m), with a wobble at 0.93 m and a dip at 0.975 m inside
        it (the prior's edge below the wobble); 0 outside z_range."""

        z_range: tuple[float, float] | None = DEPTH
        width_m: float = 0.15

        def evaluate(self, ctx, poses, out) -> None:
            P = np.asarray(poses).reshape(-1, 7)
            z = P[:, 2]
            u = cam.fx * P[:, 0] / z + cam.cx
            v = cam.fy * P[:, 1] / z + cam.cy
            w = self.width_m * cam.fx / z
            lz = np.log(z)
            face = 0.55 * np.exp(-((u - 60) ** 2 + (v - 70) ** 2) / (0.2 * w) ** 2
                                 - ((lz - math.log(0.6)) / 0.15) ** 2)
            slope = (0.65 - 0.4 * (lz - math.log(1.4)) ** 2
                     + 0.03 * np.exp(-((lz - math.log(0.93)) / 0.02) ** 2)
                     - 0.05 * np.exp(-((lz - math.log(0.975)) / 0.02) ** 2))
            hair = slope * np.exp(-((u - 120) ** 2 + (v - 50) ** 2) / (0.2 * w) ** 2)
            f = np.maximum(face, hair)
            if self.z_range is not None:
                f[(z < self.z_range[0]) | (z > self.z_range[1])] = 0.0
            out[:] = f

    model = TwoPeaks()
    ratio, step, rstep = math.sqrt(1.12), 0.05, math.radians(6)
    mk = lambda u, v, w: image_poses(cam, 0.15, np.array([[u, v, w, 0.0]]))  # noqa: E731
    at_wobble = mk(120, 50, 0.15 * cam.fx / 0.93)
    at_face = mk(60, 70, 0.15 * cam.fx / 0.6)
    f = np.empty(2)
    model.evaluate(None, np.vstack([at_wobble, at_face]), f)
    assert f[0] > f[1] + 0.02  # the slope outscores the face inside the prior
    kw = dict(z_range=DEPTH, ratio=ratio, step=step, roll_step=rstep, roll_max=0.0)
    out = climbs_out(model, None, np.vstack([at_wobble, at_face]), **kw)
    assert out.tolist() == [True, False]
    # the scan: with the interior rule the face comes first, without it the slope's wobble
    new = scan(model, None, cam, z_range=DEPTH, roll_max=0.0, settings=ScanSettings(interior=True))
    old = scan(model, None, cam, z_range=DEPTH, roll_max=0.0, settings=ScanSettings(interior=False))

    def centre(p):
        return cam.fx * p[0] / p[2] + cam.cx, cam.fy * p[1] / p[2] + cam.cy

    assert new and math.hypot(*np.subtract(centre(new[0][1]), (60, 70))) < 5
    assert old and math.hypot(*np.subtract(centre(old[0][1]), (120, 50))) < 5
