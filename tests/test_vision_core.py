"""Vision core: hue scores, genome, fitness kernel vs reference, full search, blobs."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from vision_scene import REAL_LENS, TARGET, TEST_EPS, TEST_OFFSET, VisionScene, cached_frame, make_rig

from vergence.spatial import eps_to_quat, quat_canonical, quat_mul, quat_to_R, rotation_angle
from vergence.vision.blobs import BlobTriangulationTracker
from vergence.vision.camera import StereoRig
from vergence.vision.frame import StereoFrame
from vergence.vision.fullsearch import full_search
from vergence.vision.ga.genome import DOF_NAMES, GenomeSpec
from vergence.vision.hue.color import HueScorer
from vergence.vision.hue.fitness import FitnessContext, fitness_numba, fitness_numpy
from vergence.vision.hue.sampling import MarkerSampling

EPS = TEST_EPS
OFFSET = TEST_OFFSET


@pytest.fixture(scope="module")
def frame3() -> StereoFrame:
    return cached_frame("3")


@pytest.fixture(scope="module")
def frame6() -> StereoFrame:
    return cached_frame("6")


def test_model_has_180_points() -> None:
    m = MarkerSampling()
    assert m.n_points == 180  # seed 000 eq. 1
    assert m.n_inner_points == 108


def test_hue_scores_graded_and_gated() -> None:
    img = np.zeros((4, 6, 3), dtype=np.uint8)
    img[0, :] = (220, 10, 10)  # red
    img[1, :] = (10, 200, 10)  # green
    img[2, :] = (128, 128, 128)  # grey
    img[3, 0] = (220, 80, 10)  # orange: partly red
    img[3, 1] = (255, 255, 255)  # white
    s = HueScorer().scores(img)
    assert s.shape == (3, 4, 6) and s.dtype == np.float32
    assert s[0, 0].min() > 0.95 and s[1, 0].max() == 0 and s[2, 0].max() == 0
    assert s[1, 1].min() > 0.95 and s[0, 1].max() == 0
    assert s[:, 2].max() == 0 and s[:, 3, 1].max() == 0
    assert 0.05 < s[0, 3, 0] < 0.95  # graded, not binary


@settings(max_examples=60, deadline=None)
@given(
    unknown=st.sets(st.sampled_from(DOF_NAMES), min_size=1).map(tuple),
    gray=st.booleans(),
    centre=st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: np.linalg.norm(q) > 0.1),
    data=st.data(),
)
def test_genome_round_trip(
    unknown: tuple[str, ...], gray: bool, centre: tuple[float, ...], data: st.DataObject
) -> None:
    g = GenomeSpec.make(unknown=unknown, gray=gray, orientation=centre)
    vals = np.array(
        [data.draw(st.floats(float(lo), float(hi))) for lo, hi in zip(g.lo, g.hi, strict=True)]
    )
    bits = g.encode(vals[None])
    assert bits.shape == (1, 12 * len(unknown))
    back = g.decode(bits)[0]
    assert np.all(np.abs(back - vals) <= g.step / 2 + 1e-12)
    assert np.array_equal(g.encode(back[None]), bits)
    params = g.to_params(bits)
    fixed = [i for i, n in enumerate(DOF_NAMES) if n not in g.unknown]
    assert np.allclose(params[0, fixed], np.asarray(g.fixed)[fixed])
    poses = g.to_poses(bits)
    assert np.allclose(poses, g.poses_fast(np.ascontiguousarray(bits)))
    assert np.allclose(g.pose_params(poses), params)  # ε back from the quaternion
    # ε are relative to the orientation centre: q = q_c ⊗ q(ε)
    q_c = quat_canonical(centre)
    expect = quat_mul(q_c, eps_to_quat(params[0, 3:]))
    assert abs(abs(float(poses[0, 3:] @ expect)) - 1.0) < 1e-9


def test_genome_validates() -> None:
    with pytest.raises(ValueError, match="subset"):
        GenomeSpec.make(unknown=("x", "q"))
    with pytest.raises(ValueError, match="lo < hi"):
        GenomeSpec.make(ranges={"x": (0.1, -0.1)})


@pytest.mark.parametrize("lens", [False, True])
def test_numba_matches_numpy(frame6: StereoFrame, lens: bool) -> None:
    if lens:  # same images, a strong lens in the rig: both kernels bend the circles alike
        cam = replace(frame6.rig.left, dist=REAL_LENS)
        rig = StereoRig(cam, cam, frame6.rig.T_ref_left, frame6.rig.T_ref_right)
        frame6 = StereoFrame(0.0, frame6.left, frame6.right, rig)
    ctx = FitnessContext.from_frame(frame6)
    rng = np.random.default_rng(1)
    p0 = np.array([*(TARGET + OFFSET), *EPS])
    P = p0 + rng.normal(size=(3000, 6)) * [0.02, 0.02, 0.05, 0.05, 0.05, 0.05]
    P[:500] = GenomeSpec().to_params(GenomeSpec().random(rng, 500))  # whole window
    a, b = fitness_numba(P, ctx), fitness_numpy(P, ctx)
    assert (a > 0).mean() > 0.3
    np.testing.assert_allclose(a, b, atol=1e-6)
    Q = np.column_stack([P[:, :3], np.array([eps_to_quat(e) for e in P[:, 3:]])])
    np.testing.assert_allclose(fitness_numba(Q, ctx), a, atol=1e-6)  # (N, 7) form


def test_fitness_peak_at_true_pose(frame6: StereoFrame) -> None:
    ctx = FitnessContext.from_frame(frame6)
    p0 = np.array([*(TARGET + OFFSET), *EPS])
    assert fitness_numba(p0, ctx)[0] >= 0.9
    for axis, d in ((0, 0.03), (1, -0.03), (2, 0.06), (2, -0.06), (5, 0.3)):
        p = p0.copy()
        p[axis] += d
        assert fitness_numba(p, ctx)[0] < 0.5
    far = np.array([0.12, 0.0, 0.8, 0.0, 0.0, 0.0])
    assert fitness_numba(far, ctx)[0] < 0.1


def test_black_image_scores_zero(frame3: StereoFrame) -> None:
    black = np.zeros_like(frame3.left)
    ctx = FitnessContext.from_frame(StereoFrame(0.0, black, black, frame3.rig))
    assert fitness_numba(np.array([*TARGET, 0, 0, 0]), ctx)[0] == 0.0


def test_full_search_peak_at_truth(frame3: StereoFrame) -> None:
    true = TARGET + OFFSET

    ctx = FitnessContext.from_frame(frame3)
    full_search(ctx, n=11)
    m = full_search(ctx, axes=("x", "z"), n=301, base_pose=[*true, 0, 0, 0])
    assert m.F.shape == (301, 301)
    assert abs(m.peak[0] - true[0]) < 0.003 and abs(m.peak[1] - true[2]) < 0.005
    assert m.peak_fitness > 0.9
    assert np.allclose(m.peak_pose[[1]], true[1])


def test_blobs_recover_pose(frame6: StereoFrame) -> None:
    est = BlobTriangulationTracker().update(frame6)
    assert est.valid
    assert np.linalg.norm(est.position - (TARGET + OFFSET)) < 0.003
    assert rotation_angle(quat_to_R(est.quat), quat_to_R(eps_to_quat(EPS))) < np.deg2rad(2)


def test_blobs_invalid_when_ball_missing(frame3: StereoFrame) -> None:
    left = frame3.left.copy()
    left[:, :, 0] = np.minimum(left[:, :, 0], left[:, :, 1])  # remove red
    est = BlobTriangulationTracker().update(StereoFrame(0.0, left, frame3.right, frame3.rig))
    assert not est.valid


def test_lens_distortion_is_honoured() -> None:
    """Images through a real 640x480 lens (k1 = -0.27) with the marker near a corner: with the
    lens in the rig the fitness at the true pose is as high as without a lens and the blob
    baseline is as accurate; a rig that ignores the lens puts the model pixels away."""
    pos = TARGET + np.array([0.15, 0.09, 0.0])
    rig_d = make_rig(TARGET, dist=REAL_LENS)
    with VisionScene(rig_d) as sc:
        frame = sc.render(pos)
    pose = np.array([*pos, 0.0, 0.0, 0.0])
    pinhole = StereoRig(replace(rig_d.left, dist=()), replace(rig_d.right, dist=()),
                        rig_d.T_ref_left, rig_d.T_ref_right)
    f_lens = fitness_numba(pose, FitnessContext.from_frame(frame))[0]
    f_none = fitness_numba(pose, FitnessContext.from_frame(
        StereoFrame(0.0, frame.left, frame.right, pinhole)))[0]
    assert f_lens >= 0.9 and f_none < 0.7, (f_lens, f_none)
    uv = rig_d.left.project(np.array([[0.1, 0.08, 0.6]]))
    assert np.allclose(rig_d.left.K @ np.r_[rig_d.left.normalize(uv)[0], 1.0], [
        *(rig_d.left.K @ [0.1 / 0.6, 0.08 / 0.6, 1.0])[:2], 1.0], atol=1e-6)
    est = BlobTriangulationTracker().update(frame)
    assert est.valid and np.linalg.norm(est.position - pos) < 0.002
    bad = BlobTriangulationTracker().update(StereoFrame(0.0, frame.left, frame.right, pinhole))
    assert np.linalg.norm(bad.position - pos) > 3 * np.linalg.norm(est.position - pos)
