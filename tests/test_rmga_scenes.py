"""RM-GA on independently rendered sequences (tests/vision_scene.py), tracked the way
``vergence track`` does (:func:`make_offline_tracker` with its defaults unless said).

Short versions of ``benchmarks/rmga_acceptance.py``: sub-millimetre on clean frames, never
valid and more than 20 mm wrong under clutter, occlusion, dim light, a parallel or a
world-frame rig, a real lens; 6-DoF lock-on from random.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from vision_scene import CENTRE, Scenario, VisionScene, make_rig, scenario

from vergence.spatial import eps_to_quat, quat_to_R, rotation_angle
from vergence.vision.offline import make_offline_tracker

WRONG_M = 0.020


def track(sc: Scenario, kind: str = "rmga", **kw: Any) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Per frame: position error (m, NaN when invalid), orientation error (deg, NaN) and reason."""
    tr = make_offline_tracker(kind, sc.rig, **kw)
    tr.reset(0)
    err, ang, why = [], [], []
    for i, f in enumerate(sc.frames()):
        e = tr.update(f)
        ok = e.valid
        err.append(np.linalg.norm(e.position - sc.positions[i]) if ok else np.nan)
        ang.append(np.degrees(rotation_angle(quat_to_R(e.quat), quat_to_R(sc.quats[i])))
                   if ok else np.nan)
        why.append(e.reason)
    return np.array(err), np.array(ang), why


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean(a**2)))


@pytest.fixture(scope="module")
def clean() -> Scenario:
    return scenario("clean", n=45, speed=2.0)  # 3 s of motion, 45 frames


def test_clean_sequence_is_sub_millimetre(clean: Scenario) -> None:
    """0.5-0.75 m, moving in depth and sideways: 3-DoF (orientation known) <= 0.5 mm RMS,
    max <= 2 mm, within 3x the blob baseline on the same frames; 6-DoF <= 1 mm, <= 0.5 deg."""
    assert np.ptp(clean.positions[:, 2]) > 0.2 and np.ptp(clean.positions[:, 0]) > 0.1
    e3, _, why = track(clean, unknown=("x", "y", "z"), orientation=(1.0, 0.0, 0.0, 0.0))
    eb, _, _ = track(clean, "blobs")
    e6, a6, _ = track(clean)
    assert np.isfinite(e3).all(), why
    assert rms(e3) <= 0.0005 and np.nanmax(e3) <= 0.002
    assert rms(e3) <= 3 * rms(eb)
    assert np.isfinite(e6[2:]).all()
    assert rms(e6[2:]) <= 0.001 and rms(a6[2:]) <= 0.5


@pytest.mark.parametrize("name", ["clutter", "dim", "parallel", "world", "lens6"])
def test_never_confidently_wrong(name: str) -> None:
    """No valid estimate more than 20 mm off; and it does track (most frames valid, sub-mm)."""
    sc = scenario(name, n=50, speed=1.5)
    err, _, why = track(sc)
    assert not (np.nan_to_num(err, nan=0.0) > WRONG_M).any()
    assert np.isfinite(err).mean() >= 0.8, [w for w in why if w][:5]
    assert rms(err) <= 0.001


def test_occluder_hiding_one_then_both_cameras() -> None:
    """Invalid on every frame where a camera sees none of the balls; re-locked within 5
    frames of the marker being fully visible again; never valid and 20 mm off."""
    sc = scenario("occluder", n=80)
    hid = sc.hidden()
    gone = (hid == 3).any(axis=1)
    assert gone[25:40].all() and (hid[48:60] == 3).all()  # left camera, then both
    err, _, why = track(sc)
    assert not np.isfinite(err[gone]).any(), [w for w, g in zip(why, gone, strict=True) if g]
    assert all("no ball seen" in why[i] for i in np.flatnonzero(gone))
    assert not (np.nan_to_num(err, nan=0.0) > WRONG_M).any()
    back = int(np.flatnonzero((hid == 0).all(axis=1) & (np.arange(sc.n) > 60))[0])
    ok = np.flatnonzero(np.nan_to_num(err[back:], nan=1.0) < WRONG_M)
    assert ok.size and ok[0] <= 5


def test_six_dof_lock_on_from_random() -> None:
    """Static marker at random positions and orientations (±23°): every seed locks (error
    < 2 mm and < 1°) within 10 frames of 15 generations from a random population."""
    rng = np.random.default_rng(7)
    rig = make_rig(CENTRE)
    with VisionScene(rig) as scene:
        for seed in range(5):
            p = CENTRE + rng.uniform(-1, 1, 3) * [0.06, 0.04, 0.1]
            q = eps_to_quat(rng.uniform(-0.2, 0.2, 3))
            frame = scene.render(p, q)
            tr = make_offline_tracker("rmga", rig, seed=seed)
            tr.reset(seed)
            for _ in range(10):
                e = tr.update(frame)
                if (e.valid and np.linalg.norm(e.position - p) < 0.002
                        and rotation_angle(quat_to_R(e.quat), quat_to_R(q)) < np.deg2rad(1)):
                    break
            else:
                pytest.fail(f"seed {seed}: no 6-DoF lock within 10 frames")


def test_position_search_keeps_a_pose_whose_held_orientation_is_a_few_degrees_off(
        clean: Scenario) -> None:
    """A 3-DoF search holds the orientation it is given; a lagging hand turns the real
    marker away from it, and then the outlines miss although the position is right. Held 5°
    off (about the rig's y axis), the outline test alone refused 13 of these 45 frames; the
    6-DoF polish in the evidence (``MarkerHueModel.turned``) keeps them. The polished pose
    lies within 2 mm of the held one; the estimates it lets through stay within 2 mm of the
    truth on this sequence (1.3 mm measured)."""
    a = np.radians(5.0) / 2
    e3, _, why = track(clean, unknown=("x", "y", "z"), orientation=(np.cos(a), 0.0, np.sin(a), 0.0))
    assert np.isfinite(e3).sum() >= 44, why
    assert np.nanmax(e3) <= 0.002


def test_turned_polish_does_not_pass_a_pose_whose_position_is_off(clean: Scenario) -> None:
    """The polish may turn the marker, not move it: at the true position with the
    orientation held 7° off the outlines miss and the polish keeps the pose; 6 mm sideways
    or 20 mm deeper it is still refused (the position would have to move > 2 mm)."""
    from dataclasses import replace

    from vergence.vision.hue.model import MarkerHueModel

    model = replace(MarkerHueModel(), orientation_known=True)
    held = replace(model, max_turn_deg=0.0)  # the outline test on the pose as held
    frame = clean.frames()[10]
    ctx = model.prepare(frame)
    a = np.radians(7.0) / 2
    q = np.array([np.cos(a), 0.0, np.sin(a), 0.0])
    p = clean.positions[10]
    assert model.evidence(ctx, np.concatenate([p, clean.quats[10]])).valid
    turned = np.concatenate([p, q])
    ev_held = held.evidence(ctx, turned)
    assert not ev_held.valid and "outline" in ev_held.reason
    assert model.evidence(ctx, turned).valid
    for off in ((0.006, 0.0, 0.0), (0.0, 0.0, 0.020)):
        ev = model.evidence(ctx, np.concatenate([p + np.array(off), q]))
        assert not ev.valid and "outline" in ev.reason
