"""The humanoid of seed 004 on the closed loop: model, registry, EKF on rendered images, the
gripper PBVS and active vision, limits, mis-calibration."""

from __future__ import annotations

import numpy as np
import pytest

from vergence.config import HumanoidSection, config_from_dict
from vergence.control.active_vision import GazeGains, gaze_at
from vergence.control.gripper_pbvs import joint_rates, orientation_error, position_error
from vergence.errors import ConfigError
from vergence.robots.limits import JointLimits
from vergence.runner import ClosedLoop
from vergence.spatial import make_T, rot_x, rot_z, rotation_angle
from vergence.systems import SYSTEMS, robot_model
from vergence.systems.humanoid import LAYOUT, ROBOT, Miscalibration, nominal_world, random_layout
from vergence.vision.points import H_CB, StereoModel, project


def _cfg(task: str, duration: float, **hum: object) -> object:
    return config_from_dict(
        {
            "system": "humanoid",
            "run": {"duration": duration, "frame_rate": 25.0},
            "humanoid": {"task": task, **hum},
        }
    )


def test_registered_with_puma_limits() -> None:
    assert "humanoid" in SYSTEMS
    assert robot_model("humanoid") is ROBOT
    w = nominal_world(HumanoidSection())
    lim = JointLimits.from_model(w.model, ROBOT)
    assert LAYOUT.names == ("j1", "j2", "j3", "j4", "j5", "j6", "grip", "pan", "tilt")
    # Puma 260 ranges (deg): j1 -180..110, j2 -75..240, j3 -235..60, j5 -30..200
    np.testing.assert_allclose(np.rad2deg(lim.q_min[[0, 1, 2, 4]]), [-180, -75, -235, -30], atol=0.01)
    np.testing.assert_allclose(np.rad2deg(lim.q_max[[0, 1, 2, 4]]), [110, 240, 60, 200], atol=0.01)
    with pytest.raises(ConfigError):
        config_from_dict({"system": "humanoid", "humanoid": {"task": "dance"}})


def test_pbvs_errors_eq15_19_and_eq3_joint_rates() -> None:
    T = make_T(rot_z(0.3), [0.1, 0.0, 0.5])
    p = np.array([0.1, 0.02, 0.5])
    np.testing.assert_allclose(position_error(T, p, np.zeros(3)), rot_z(0.3).T @ [0, 0.02, 0], atol=1e-12)
    ds = orientation_error(T[:3, :3], T[:3, :3] @ rot_x(0.4))
    np.testing.assert_allclose(ds, [0.4, 0, 0], atol=1e-12)  # γ u^G, in the gripper frame
    w = nominal_world(HumanoidSection())
    q = np.zeros(LAYOUT.n)
    q[:6] = [0.9, -0.7, -1.4, 0.0, 0.8, 0.2]
    w.set_q(q)
    J = w.site_jacobian("gripper", w.dadr[LAYOUT.slice("arm")])
    R = w.site_pose("gripper")[:3, :3]
    tw = np.array([0.01, -0.02, 0.03, 0.1, 0.0, -0.2])
    qd = joint_rates(tw, R, J, damping=1e-9)
    np.testing.assert_allclose(np.concatenate([R.T @ J[:3] @ qd, R.T @ J[3:] @ qd]), tw, atol=1e-6)


def test_active_vision_eq4_centres_the_point() -> None:
    sm = StereoModel(0.1, 400.0, 159.5, 119.5)
    p = np.array([0.15, 0.1, 0.6])
    a = b = 0.0
    for _ in range(200):
        da, db = gaze_at(sm, GazeGains(3.0), a, b, p)
        a, b = a + 0.04 * da, b + 0.04 * db
    uv_l, uv_r = project(sm, (H_CB(a, b).T @ p)[None])
    assert abs(0.5 * (uv_l[0, 0] + uv_r[0, 0]) - sm.cx) < 0.5
    assert abs(uv_l[0, 1] - sm.cy) < 0.5


def test_miscalibration_magnitudes_and_layouts() -> None:
    hs = HumanoidSection(miscalibrated=True)
    m = Miscalibration.draw(np.random.default_rng(0), hs)
    assert np.linalg.norm(m.hand_eye_t) == pytest.approx(0.010)
    assert np.rad2deg(np.linalg.norm(m.hand_eye_rotvec)) == pytest.approx(5.0)
    assert abs(m.baseline_scale - 1) == pytest.approx(0.05) and abs(m.focal_scale - 1) == pytest.approx(0.05)
    assert all(abs(s - 1) == pytest.approx(0.05) for s in m.link_scales)
    lay = random_layout(np.random.default_rng(3))
    pts = np.array(list(lay.values()))
    assert min(np.linalg.norm(pts[i] - pts[j]) for i in range(3) for j in range(i)) >= 0.085


def test_truth_differs_from_the_model_when_miscalibrated() -> None:
    loop = ClosedLoop(_cfg("hold", 0.04, miscalibrated=True))
    try:
        sy = loop.system
        true_T = sy.robot.pose("gripper")
        model = sy.extra["nominal"]
        assert np.linalg.norm(model.site_pose("gripper")[:3, 3] - true_T[:3, 3]) > 0.005
        cams = [sy.robot.camera_pose(s)[:3, 3] for s in ("left", "right")]
        assert abs(np.linalg.norm(cams[0] - cams[1]) - 0.1) == pytest.approx(0.005, abs=1e-9)
    finally:
        loop.close()


def test_ekf_converges_on_rendered_images_and_commands_stay_in_limits(tmp_path) -> None:
    """Start-up by flashing the LEDs, then the EKF on every frame: the gripper pose against
    the truth while the head turns to it and holds it in view."""
    from vergence.record import RunFile

    loop = ClosedLoop(_cfg("hold", 2.4))
    try:
        res = loop.run(tmp_path / "hold.h5")
    finally:
        loop.close()
    rf = RunFile(tmp_path / "hold.h5")
    fr = rf.frame
    ok = fr["valid"] > 0.5
    assert ok.sum() >= 20, list(fr["reason"])
    assert any(r.startswith("start-up") for r in fr["reason"])
    err = np.linalg.norm(fr["est"][ok, :3] - fr["true"][ok, :3], axis=1)
    assert np.sqrt(np.mean(err[-15:] ** 2)) < 0.002
    from vergence.spatial import quat_to_R

    ang = [
        rotation_angle(quat_to_R(a[3:]), quat_to_R(b[3:]))
        for a, b in zip(fr["est"][ok], fr["true"][ok], strict=True)
    ]
    assert np.sqrt(np.mean(np.square(ang[-15:]))) < 0.03
    _within_limits(rf)
    assert res.outcome["task"] == "hold"


def _within_limits(rf: object) -> None:
    from vergence.record import RunFile

    assert isinstance(rf, RunFile)
    w = nominal_world(HumanoidSection())
    lim = JointLimits.from_model(w.model, ROBOT)
    qd = rf.tick["qd_cmd"]
    q = rf.tick["q"]
    assert (np.abs(qd) <= lim.qd_max + 1e-12).all()
    assert (q >= lim.q_min - 1e-3).all() and (q <= lim.q_max + 1e-3).all()


def test_pbvs_with_active_vision_reaches_the_block(tmp_path) -> None:
    """The stacking task's first moves: blocks measured, gripper found, the servo reaches the
    pre-grasp above the blue block by the EKF loop (look-then-move: the blue spot is stored)."""
    from vergence.record import RunFile

    loop = ClosedLoop(_cfg("stack", 7.5, layout_seed=-1))
    try:
        res = loop.run(tmp_path / "stack.h5")
    finally:
        loop.close()
    log = res.outcome["log"]
    assert any("look -> find" in s for s in log) and any("find -> reach" in s for s in log)
    assert any("reach -> descend" in s for s in log), log
    rf = RunFile(tmp_path / "stack.h5")
    _within_limits(rf)
    # the head turned from the table to the gripper and followed it
    head = rf.joint_columns("q", "head")
    assert np.ptp(head[:, 1]) > 0.3


def test_screw_tracked_against_truth_and_linear_fit() -> None:
    """A short screw (Fig. 5): the EKF follows the gripper turning and moving along z_G while
    LEDs come and go; the seed's linear-fit standard error is computed on the ramps."""
    from vergence.experiments import humanoid as hx
    from vergence.experiments.humanoid import linear_fit_se, screw_figures

    t = np.linspace(0, 1, 50)
    assert linear_fit_se(t, 3 * t + 1) == pytest.approx(0.0, abs=1e-12)
    wiggle = np.where(np.arange(50) % 2, 0.01, -0.01)
    assert linear_fit_se(t, 3 * t + wiggle) == pytest.approx(0.0101, rel=0.02)
    cfg = hx.humanoid_config("screw", 0, duration=4.5, screw_seconds=1.5)
    loop = ClosedLoop(cfg)
    log = hx._FrameLog()
    try:
        res = loop.run(None, taps=[log])
    finally:
        loop.close()
    win = res.outcome["screw_window"]
    r = screw_figures(np.array(log.t), log.est, log.true, np.array(log.valid), (win[0], win[1]))
    assert r.valid_frames >= 0.9 * r.frames > 30
    assert r.pos_rms_mm < 1.5 and r.ori_rms_rad < 0.03
    # the gripper really moved: 45 mm/s along z_G = -x_B, 0.35 rad/s in θ
    slope = np.polyfit(r.t, r.true_rho[:, 0], 1)[0]
    assert slope == pytest.approx(-0.045, rel=0.15)
    assert np.polyfit(r.t, r.true_rho[:, 4], 1)[0] == pytest.approx(0.35, rel=0.15)


def test_stacking_verdict_needs_truth_and_a_finished_task() -> None:
    from vergence.experiments.humanoid import judge

    ok = {"stacked": True, "problems": [], "failure": None, "controller_done": True}
    assert judge(ok, 90) == (True, "")
    assert judge({**ok, "controller_done": False, "phase": "carry"}, 90)[0] is False
    bad = judge({**ok, "stacked": False, "problems": ["blue not on green (offset 30 mm)"]}, 90)
    assert bad[0] is False and "blue not on green" in bad[1]


def test_reproduce_quick_humanoid_section_and_summary_keys(tmp_path) -> None:
    """`vergence reproduce --quick --only humanoid`: the screw's figures in the report and in
    summary.json; the stacking keys are there (null: the quick set runs no stacking trial)."""
    import json

    from typer.testing import CliRunner

    from vergence.cli import app

    runs, report = tmp_path / "runs", tmp_path / "report"
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--only", "humanoid", "--runs", str(runs),
                                   "--report", str(report), "--workers", "1"])
    assert res.exit_code == 0, res.output
    md = (report / "README.md").read_text()
    assert "Screw trajectory" in md and "about 2 mm" in md and "Not run in the quick set" in md
    s = json.loads((report / "summary.json").read_text())
    assert 0 < s["humanoid.screw.pos_rms_mm"] < 2.0 and 0 < s["humanoid.screw.ori_rms_rad"] < 0.05
    assert s["humanoid.stacking.trials"] == 0 and s["humanoid.stacking.successes"] is None
    assert "humanoid.stacking.open_loop_successes" in s
    assert (report / "humanoid_screw.png").stat().st_size > 5000


def test_stereo_self_calibration_on_rendered_images_makes_the_pose_metric() -> None:
    """With a 5 % wrong baseline and focal length, the seed's EKF puts the gripper centimetres
    from where it is (every point is squashed by the camera model); with
    ``humanoid.self_calibrate`` the filter finds the two stereo scales from the LEDs' known shape
    (against the drawn truth) and its pose is metric (the spots' correction: tests/test_ekf.py).
    The scales are learnt from 4 or more LEDs on a slow gripper: the stacking's first reach and
    descent give those (the hold posture shows 3 LEDs)."""
    from vergence.taps import FrameEvent

    class Last:
        def start(self, system: object) -> None:
            self.sy = system

        def frame(self, ev: FrameEvent) -> None:
            self.ev = ev

        def close(self, reason: str) -> None:
            """Nothing to release."""

    errs = {}
    for sc in (False, True):
        task, dur = ("stack", 8.0) if sc else ("hold", 2.8)
        loop = ClosedLoop(_cfg(task, dur, miscalibrated=True, self_calibrate=sc, layout_seed=-1))
        tap = Last()
        try:
            res = loop.run(None, taps=[tap])
        finally:
            loop.close()
        est = tap.ev.estimate
        assert est.valid
        T_BW = np.linalg.inv(tap.sy.extra["nominal"].site_pose("head_base"))
        errs[sc] = float(np.linalg.norm(est.T_ref_target[:3, 3] - (T_BW @ tap.ev.truth)[:3, 3]))
        if sc:
            np.testing.assert_allclose(est.stereo_scale, res.outcome["stereo_scale_true"], atol=0.02)
        else:
            np.testing.assert_allclose(est.stereo_scale, [1.0, 1.0])
    assert errs[False] > 0.02 and errs[True] < 0.006, errs


def test_final_approach_keeps_the_hover_measurement_of_its_target() -> None:
    """Look-then-move before the last move: while hovering the target's whole-spot sightings are
    averaged (0.5 s); in the descent (grasp) or the place, sightings of that target, partly hidden
    by the hand or the held block, no longer move it; other blocks are still measured."""
    from vergence.robots.protocols import JointState
    from vergence.systems.humanoid import stereo_model
    from vergence.tasks.humanoid import ArmModel, HumanoidController
    from vergence.vision.gripper_tracker import GripperEstimate, SpotSeen

    hs = HumanoidSection()
    c = HumanoidController(LAYOUT, ArmModel(nominal_world(hs)), stereo_model(hs), hs, 25.0)
    q = np.zeros(LAYOUT.n)
    q[LAYOUT.slice("head")] = (0.0, -0.8)
    p = {"blue": np.array([0.0, 0.25, 0.45]), "green": np.array([0.08, 0.25, 0.45])}

    def see(t: float, dz: float, area: int = 400) -> None:
        spots = {n: SpotSeen(v + np.array([0, 0, dz]), (0.0, 0.0), (0.0, 0.0), area) for n, v in p.items()}
        est = GripperEstimate(t, np.zeros(3), np.array([1.0, 0, 0, 0]), 1.0, True, spots=spots)
        c.t = t
        c._spots(est, JointState(t, q, np.zeros(LAYOUT.n)))

    c.st.phase = "reach"  # hovering above blue: sightings 0, +2, -2 mm deep average out
    for k, dz in enumerate((0.0, 0.002, -0.002)):
        see(0.04 * k, dz)
    np.testing.assert_allclose(c.store["blue"].p_B, p["blue"], atol=1e-12)
    c.st.phase = "descend"
    see(0.2, 0.009)  # blue's spot half behind the fingers: biased 9 mm
    np.testing.assert_allclose(c.store["blue"].p_B, p["blue"], atol=1e-12)
    assert c.store["green"].p_B[2] > p["green"][2] + 0.001  # green is still measured
    see(0.3, 0.0, area=5)  # a sliver of a spot is never used
    assert c.store["green"].t == pytest.approx(0.2)


def test_stored_sightings_follow_the_latest_stereo_scales() -> None:
    """A stored (even a frozen) target is kept as the camera model measured it and corrected by
    the newest stereo scales: when the filter's depth scale moves from 1.09 to 1.108, the stored
    spot moves with it instead of keeping the 1.09 one."""
    from vergence.robots.protocols import JointState
    from vergence.systems.humanoid import stereo_model
    from vergence.tasks.humanoid import ArmModel, HumanoidController
    from vergence.vision.ekf import unsquash
    from vergence.vision.gripper_tracker import GripperEstimate, SpotSeen

    hs = HumanoidSection()
    c = HumanoidController(LAYOUT, ArmModel(nominal_world(hs)), stereo_model(hs), hs, 25.0)
    q = np.zeros(LAYOUT.n)
    q[LAYOUT.slice("head")] = (0.1, -0.8)
    R = H_CB(0.1, -0.8)
    raw = np.array([0.0, 0.25, 0.45])

    def frame(t: float, scales: tuple[float, float], spots: bool) -> None:
        s = np.array(scales)
        seen = {"blue": SpotSeen(unsquash(raw, R, s), (0.0, 0.0), (0.0, 0.0), 400, raw, R)} if spots else {}
        est = GripperEstimate(
            t, np.zeros(3), np.array([1.0, 0, 0, 0]), 1.0, True, spots=seen, stereo_scale=s
        )
        c.t = t
        c._spots(est, JointState(t, q, np.zeros(LAYOUT.n)))

    c.st.phase = "reach"
    frame(0.0, (1.05, 1.09), True)
    c.st.phase = "descend"  # frozen: blue is not measured any more, the scales still improve
    frame(0.5, (1.05, 1.108), False)
    np.testing.assert_allclose(c.store["blue"].p_B, unsquash(raw, R, np.array([1.05, 1.108])), atol=1e-12)
    assert np.linalg.norm(c.store["blue"].p_B - unsquash(raw, R, np.array([1.05, 1.09]))) > 0.005
