"""Acceptance checks of the RM-GA tracker in the closed loop on rendered images.

Every error is measured from the run file (``frame/est`` against ``frame/true``, ``tick/*``):
the tracker only ever sees the images. The tracker runs with its run-config defaults
(population 60, 10 generations per frame, 3-DoF position unknown). The same scenarios,
longer and with a table of numbers: ``benchmarks/rmga_accuracy.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vergence.config import RunConfig
from vergence.experiments.rmga_checks import (
    DISTRACTORS,
    LOCK_M,
    frame_errors,
    rmga_config,
    true_pose_fitness,
)
from vergence.record import RunFile
from vergence.runner import ClosedLoop, run_config
from vergence.spatial import inv_T

FRAME_S = 1.0 / 30.0


def run(cfg: RunConfig, tmp_path: Path, name: str) -> RunFile:
    out = tmp_path / f"{name}.h5"
    res = run_config(cfg, out)
    assert res.stop_reason == "finished"
    rf = RunFile(out)
    assert rf.complete
    return rf


def first_lock(err: np.ndarray, start: int = 0) -> int | None:
    ok = np.flatnonzero(np.nan_to_num(err[start:], nan=np.inf) < LOCK_M)
    return int(ok[0]) + start if ok.size else None


@pytest.mark.slow
def test_longitudinal_rms_error_after_lock_on(tmp_path: Path) -> None:
    """(a) A = 150 mm, ω = 0.628 rad/s, eye-vergence head, 10 s (one full period)."""
    cfg = rmga_config(
        10.0,
        target={"trajectory": "longitudinal", "omega": 0.628, "amplitude": 0.150},
        robot={"head": "eye_vergence"},
    )
    rf = run(cfg, tmp_path, "long")
    assert np.ptp(rf.frame["true"][:, 0]) > 0.29  # the marker really went 300 mm and back
    e3, ed = frame_errors(rf)
    k = first_lock(e3)
    assert k is not None and k < 10
    assert rf.frame["valid"][k:].all(), "estimate lost during the motion"
    rms3 = float(np.sqrt(np.mean(e3[k:] ** 2)))
    rmsd = float(np.sqrt(np.mean(ed[k:] ** 2)))
    assert rms3 <= 0.010, f"RMS 3-D error {rms3 * 1e3:.2f} mm"
    assert rmsd <= 0.010, f"RMS depth error {rmsd * 1e3:.2f} mm"


@pytest.mark.parametrize("seed", range(8))
def test_lock_on_within_10_frames(tmp_path: Path, seed: int) -> None:
    """(b) From a random population, static target: error < 20 mm within 10 frames."""
    rf = run(rmga_config(10 * FRAME_S + 1e-3, seed), tmp_path, f"lock{seed}")
    assert len(rf.frame["t"]) == 10
    e3 = frame_errors(rf)[0]
    k = first_lock(e3)
    assert k is not None, f"no lock in 10 frames: errors {np.round(e3 * 1e3, 1)} mm"


@pytest.mark.parametrize("settle", [0.0, 0.5])
def test_fitness_at_true_pose_on_rendered_frame(settle: float) -> None:
    """(c) F(true pose) >= 0.9 on a clean rendered frame (numba and NumPy agree), at the
    start posture and after ``settle`` s of closed loop (head verged on the marker)."""
    loop = ClosedLoop(rmga_config(settle or 0.1))
    try:
        assert loop.renderer is not None
        if settle:
            loop.run(None)
        f_nb, f_np = true_pose_fitness(loop)
    finally:
        loop.close()
    assert f_nb >= 0.9
    assert f_np == pytest.approx(f_nb, abs=1e-4)


@pytest.mark.slow
def test_hidden_target_is_invalid_and_relocks(tmp_path: Path) -> None:
    """(d) Marker out of both views for 1 s: every frame invalid, nothing reaches the
    controllers, re-lock within 1 s of its return."""
    t0, t1 = 0.5, 1.5
    rf = run(rmga_config(t1 + 1.0, target={"hide": [t0, t1]}), tmp_path, "hide")
    ft, tt = rf.frame["t"], rf.tick["t"]
    e3 = frame_errors(rf)[0]
    k0 = first_lock(e3)
    assert k0 is not None and ft[k0] < t0, "not locked before hiding"
    hid = (ft >= t0 - 1e-9) & (ft < t1 - 1e-9)
    assert hid.sum() >= 29
    hid_ticks = (tt >= t0) & (tt < t1)
    assert not rf.tick["in_view"][hid_ticks].any(), "the marker was not really hidden"
    assert not rf.frame["valid"][hid].any(), "a frame without the marker was marked valid"
    assert np.isnan(rf.frame["est"][hid]).all()
    # with one frame of latency the hidden frames' estimates are in use from the frame after
    # the first hidden one until the frame after the last hidden one is delivered
    hk = np.flatnonzero(hid)
    use = (tt >= ft[hk[0]] + FRAME_S - 1e-6) & (tt < ft[hk[-1]] + 2 * FRAME_S - 1e-6)
    assert use.sum() >= 190
    assert not rf.tick["valid"][use].any()
    assert np.isnan(rf.tick["target_est"][use]).all()
    back = int(np.flatnonzero(ft >= t1 - 1e-9)[0])
    k = first_lock(e3, back)
    assert k is not None, "no re-lock after the marker came back"
    assert ft[k] - t1 <= 1.0


@pytest.mark.slow
@pytest.mark.parametrize(
    "seed",
    [
        0,
        1,
        2,
    ],
)
def test_distractors_do_not_capture_the_ga(tmp_path: Path, seed: int) -> None:
    """(e) Red/green/blue boxes in both views behind and beside the marker: error < 20 mm
    at every frame after lock-on."""
    cfg = rmga_config(2.0, seed, scene={"distractors": DISTRACTORS})
    rf = run(cfg, tmp_path, f"distract{seed}")
    # the distractors are in both images at the end (after the head has verged on the marker)
    loop = ClosedLoop(rmga_config(1.0, scene={"distractors": DISTRACTORS}))
    try:
        loop.run(None)
        loop.world.forward()
        intr = loop.world.spec.intrinsics
        for d in DISTRACTORS:
            for side in ("left", "right"):
                pc = (inv_T(loop.world.camera_pose(side)) @ np.array([*d[:3], 1.0]))[:3]
                assert pc[2] > 0 and intr.in_image(intr.project(pc[None, :]))[0], (d, side)
    finally:
        loop.close()
    e3 = frame_errors(rf)[0]
    k = first_lock(e3)
    assert k is not None and k < 10
    after = np.nan_to_num(e3[k:], nan=np.inf)
    assert after.max() < LOCK_M, f"max error after lock-on {after.max() * 1e3:.1f} mm"


def test_fixed_head_keeps_its_feedback_while_a_ball_leaves_the_images(tmp_path: Path) -> None:
    """A fixed head's outer (red) ball leaves both images when the target comes close
    (seed 001's longitudinal motion at ω = 1.256): with the position searched (3-DoF) the
    two balls seen in both images pin the pose, so the estimate stays valid and accurate;
    with the orientation searched the same frame is refused, naming the ball."""
    from dataclasses import replace

    cfg = RunConfig.model_validate({
        "run": {"duration": 3.0, "seed": 1}, "robot": {"head": "fixed"},
        "target": {"trajectory": "longitudinal", "amplitude": 0.15, "omega": 1.256},
        "tracker": {"kind": "rmga", "unknown": ["x", "y", "z"]}, "record": {"every": 10}})
    loop = ClosedLoop(cfg)
    try:
        loop.run(tmp_path / "fixed.h5")
        frame = loop.system.source.capture()
        model = loop.tracker.model  # type: ignore[attr-defined]
    finally:
        loop.close()
    fr = RunFile(tmp_path / "fixed.h5").frame
    valid = np.asarray(fr["valid"]).astype(bool)
    assert valid.mean() >= 0.95
    err = np.linalg.norm(np.asarray(fr["est"])[valid, :3] - np.asarray(fr["true"])[valid, :3], axis=1)
    assert err.max() < 0.005
    pose = np.asarray(fr["est_ref"])[-1]
    ctx = model.prepare(frame)
    assert model.orientation_known
    assert model.evidence(ctx, pose).valid
    six = replace(model, orientation_known=False).evidence(ctx, pose)
    assert not six.valid and "red ball out of the" in six.reason
