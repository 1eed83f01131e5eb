"""RM-GA tracker (seed 000 Fig. 4): lock-on from random, determinism, bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
from vision_scene import TARGET, TEST_OFFSET, cached_frame

from vergence.errors import ImageError
from vergence.vision.frame import StereoFrame
from vergence.vision.rmga import RMGAConfig, RMGATracker
from vergence.vision.tracker import PoseTracker

#: Lock-on study used by the tests: 3-DoF position unknown, 12 generations per frame.
GENS = 12
FRAMES = 10


@pytest.fixture(scope="module")
def frame3() -> StereoFrame:
    return cached_frame("3")


def _lock_frames(tracker: RMGATracker, frame: StereoFrame, true: np.ndarray) -> int | None:
    for k in range(FRAMES):
        est = tracker.update(frame)
        if est.valid and np.linalg.norm(est.position - true) < 0.020:
            return k + 1
    return None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_locks_on_from_random_population(frame3: StereoFrame, seed: int) -> None:
    cfg = RMGAConfig(unknown=("x", "y", "z"), generations_per_frame=GENS, seed=seed)
    tr = RMGATracker(cfg)
    assert isinstance(tr, PoseTracker)
    true = TARGET + TEST_OFFSET
    errs = []
    for _ in range(FRAMES):
        est = tr.update(frame3)
        errs.append(np.linalg.norm(est.position - true) if est.valid else np.inf)
    lock = next((k + 1 for k, e in enumerate(errs) if e < 0.020), None)
    assert lock is not None, f"seed {seed}: no lock within {FRAMES} frames of {GENS} generations"
    assert max(errs[lock - 1 :]) < 0.020  # stays locked (elitism)
    assert est.fitness >= 0.9 and errs[-1] < 0.010
    assert est.t == frame3.t


def test_deterministic_with_seed(frame3: StereoFrame) -> None:
    cfg = RMGAConfig(unknown=("x", "z"), generations_per_frame=5, seed=7)
    a, b = RMGATracker(cfg), RMGATracker(cfg)
    for _ in range(3):
        ea, eb = a.update(frame3), b.update(frame3)
    assert np.array_equal(ea.position, eb.position) and ea.fitness == eb.fitness
    a.reset(7)
    assert np.array_equal(a.update(frame3).position, RMGATracker(cfg).update(frame3).position)


def test_relocks_after_target_out_of_view(frame3: StereoFrame) -> None:
    cfg = RMGAConfig(unknown=("x", "y", "z"), generations_per_frame=GENS, seed=3)
    tr = RMGATracker(cfg)
    true = TARGET + TEST_OFFSET
    assert _lock_frames(tr, frame3, true) is not None
    black = StereoFrame(1.0, np.zeros_like(frame3.left), np.zeros_like(frame3.right), frame3.rig)
    for _ in range(5):
        est = tr.update(black)
        assert not est.valid and est.fitness < 0.1
    assert _lock_frames(tr, frame3, true) is not None


def test_time_budget_mode(frame3: StereoFrame) -> None:
    tr = RMGATracker(RMGAConfig(time_budget_s=0.010))
    tr.update(frame3)
    assert tr.last_generations >= 1


def test_bad_images_raise(frame3: StereoFrame) -> None:
    tr = RMGATracker(RMGAConfig(generations_per_frame=1))
    small = StereoFrame(0.0, frame3.left[:100], frame3.right, frame3.rig)
    with pytest.raises(ImageError, match="camera is 640x480"):
        tr.update(small)
    as_float = StereoFrame(0.0, frame3.left.astype(np.float32) / 255, frame3.right, frame3.rig)
    with pytest.raises(ImageError, match="uint8"):
        tr.update(as_float)
    gray = StereoFrame(0.0, frame3.left[:, :, 0], frame3.right, frame3.rig)
    with pytest.raises(ImageError, match="shape"):
        tr.update(gray)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="population"):
        RMGAConfig(population=2)
    with pytest.raises(ValueError, match="unknown"):
        RMGAConfig(unknown=("x", "w"))
