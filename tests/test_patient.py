"""The patient robot (seed 003): model from Table 1, gaze control on the loop, limits kept."""

from __future__ import annotations

import numpy as np
import pytest

from vergence.config import config_from_dict, config_to_toml, load_config
from vergence.control.patient import look_at
from vergence.errors import ConfigError
from vergence.record import RunFile
from vergence.runner import run_config
from vergence.systems import build_system
from vergence.systems.patient import FACE, HEAD_POS0, LAYOUT, FaceMotion, face_points


def _cfg(**patient: object) -> dict[str, object]:
    return {
        "system": "patient",
        "scene": {"width": 320, "height": 240},
        "run": {"duration": 7.5, "render": False},
        "patient": patient,
    }


def gaze_error_mm(rf: RunFile) -> np.ndarray:
    g = 0.5 * (rf.tick["gaze_right"] + rf.tick["gaze_left"])
    return np.asarray(np.linalg.norm(g - rf.tick["target_true"][:, :3], axis=1) * 1000.0)


def test_model_follows_table_1() -> None:
    sy = build_system(config_from_dict(_cfg(motion="static")))
    try:
        w = sy.world
        assert w is not None
        m = w.model
        masses = [float(m.body(b).mass[0]) for b in ("link1", "link2", "link3", "link4")]
        assert masses == pytest.approx([3.0, 3.0, 3.0, 1.0])
        head = [float(m.body(b).mass[0]) for b in ("head_mount", "cam_right_body", "cam_left_body")]
        assert head == pytest.approx([1.0, 1.0, 1.0])
        # q = 0: head frame 0.58 + 0.08 + 0.205 + 0.27 + 0.3 + 0.07 m up, link 4's 0.3 m forward
        T = sy.robot.pose("head")
        assert T[:3, 3] == pytest.approx(HEAD_POS0, abs=1e-9)
        assert T[:3, 2] == pytest.approx([1.0, 0.0, 0.0], abs=1e-9)  # looks at the trainee
        # cameras d_CR = d_CL = 35 mm either side of the head centre
        d = sy.robot.camera_pose("right")[:3, 3] - sy.robot.camera_pose("left")[:3, 3]
        assert np.linalg.norm(d) == pytest.approx(0.070, abs=1e-9)
        assert sy.robot.layout.names == ("q1", "q2", "q3", "q4", "q5", "q6", "q7")
    finally:
        sy.close()


def test_face_is_rendered_in_both_cameras() -> None:
    cfg = config_from_dict({**_cfg(motion="static"), "run": {"duration": 1.0, "render": True}})
    sy = build_system(cfg)
    try:
        fr = sy.source.capture()
        for img, cam, T_rc in (
            (fr.left, fr.rig.left, fr.rig.T_ref_left),
            (fr.right, fr.rig.right, fr.rig.T_ref_right),
        ):
            T_cw = np.linalg.inv(fr.rig.T_world_ref @ T_rc)
            T_M = FaceMotion(cfg.patient).pose(0.0)
            pts = (T_cw @ T_M @ np.c_[face_points() * 0.5, np.ones(12)].T).T[:, :3]
            uv = cam.project(pts)
            assert cam.in_image(uv).all()
            u, v = np.mean(uv, axis=0).astype(int)
            skin = img[v - 3 : v + 4, u - 3 : u + 4].reshape(-1, 3).mean(axis=0)
            wall = img[5:20, 5:20].reshape(-1, 3).mean(axis=0)
            assert skin.mean() > 80.0 and skin[0] - skin[2] > 20.0  # the photo's skin: warm
            assert abs(wall[0] - wall[2]) < 12.0 and wall.mean() > 120.0  # the grey wall
    finally:
        sy.close()


def test_side_to_side_with_oracle_tracks_within_limits(tmp_path) -> None:
    out = tmp_path / "p.h5"
    res = run_config(config_from_dict(_cfg(motion="side_to_side")), out)
    rf = RunFile(out)
    assert rf.system == "patient" and rf.groups["body"] == ("q1", "q2", "q3", "q4")
    e = gaze_error_mm(rf)[rf.tick["t"] > 0.5]
    assert np.sqrt(np.mean(e**2)) < 15.0 and e.max() < 30.0
    # the face went 0.5 m to the side and the waist followed it (about 29 deg at 0.9 m)
    assert rf.tick["target_true"][:, 1].max() == pytest.approx(0.5, abs=1e-6)
    assert rf.joint_columns("q", "body")[:, 0].max() > 0.3
    # never beyond the limits: nothing clamped, measured motion inside position/speed limits
    assert all(int(np.sum(res.clamps[k])) == 0 for k in ("speed", "position", "torque"))
    assert int(np.sum(rf.attrs["clamps_torque"])) == 0
    lim = build_system(config_from_dict(_cfg())).robot.limits
    q, qd = rf.tick["q"], rf.tick["qd"]
    assert (q >= lim.q_min).all() and (q <= lim.q_max).all()
    assert (np.abs(rf.tick["qd_cmd"]) <= lim.qd_max + 1e-12).all()
    assert (np.abs(qd) <= 1.05 * lim.qd_max).all()
    assert (np.abs(rf.tick["tau"]) <= lim.tau_max + 1e-9).all()


def test_eye_commands_are_rate_limited_open_loop() -> None:
    """Sect. 5.2.2: a new set-point every 33 ms, limited per frame; position servoed."""
    cfg = config_from_dict(_cfg(motion="static", eye_step=0.01))
    sy = build_system(cfg)
    try:
        ctl = sy.controller
        st = sy.robot.state()
        from vergence.control.controller import Observation
        from vergence.vision.tracker import PoseEstimate

        # a face far to the right (x_H = +0.3 m at 0.9 m): eq. 16 wants q6 = atan2(0.265, 0.9)
        est = PoseEstimate(0.0, np.array([0.3, 0.0, 0.9]), np.array([1.0, 0, 0, 0]), 1.0, True)
        ctl.observe(Observation(0.0, est, True, sy.robot.pose("head")), st)
        q_prev = None
        for _ in range(33):  # one frame of ticks
            cmd = ctl.command(st)
            assert cmd.q is not None
            q_prev = cmd.q
        assert q_prev is not None
        head = LAYOUT.slice("head")
        assert np.abs(q_prev[head]).max() == pytest.approx(0.01, abs=1e-3)
        for _ in range(33 * 60):
            cmd = ctl.command(st)
        assert cmd.q is not None
        assert cmd.q[head][1] == pytest.approx(np.arctan2(0.3 - 0.035, 0.9), abs=1e-6)
    finally:
        sy.close()


def test_look_at_is_upright_and_points_at_the_face() -> None:
    R = look_at(np.zeros(3), np.array([1.0, 0.5, 0.2]))
    z = np.array([1.0, 0.5, 0.2]) / np.linalg.norm([1.0, 0.5, 0.2])
    assert R[:, 2] == pytest.approx(z)
    assert R[2, 0] == pytest.approx(0.0, abs=1e-12)  # x_H horizontal: no roll
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_face_motions() -> None:
    base = config_from_dict(_cfg()).patient
    m = FaceMotion(base.model_copy(update={"motion": "rotating", "period": 30.0}))
    ys = [m.pose(t)[1, 3] for t in np.linspace(0, 30, 121)]
    zs = [m.pose(t)[2, 3] for t in np.linspace(0, 30, 121)]
    assert max(ys) == pytest.approx(0.15, abs=1e-3) and min(ys) == pytest.approx(-0.15, abs=1e-3)
    assert max(zs) - min(zs) == pytest.approx(0.30, abs=1e-3)
    assert m.pose(30.0)[:3, 3] == pytest.approx(m.pose(0.0)[:3, 3])
    t = FaceMotion(base.model_copy(update={"motion": "turning", "turn_rate": 0.5}))
    assert t.turn_angle(base.start + 1.0) == pytest.approx(0.5)
    # turning keeps the face where it is, about its vertical axis
    R = t.pose(base.start + 1.0)[:3, :3]
    assert R[:, 1] == pytest.approx([0.0, 0.0, -1.0])
    assert FACE.surface_z(np.array(0.0), np.array(0.0)) < 0.0  # the cap bulges to the viewer


def test_patient_config_errors_are_clear(tmp_path) -> None:
    with pytest.raises(ConfigError, match=r"patient\.distance"):
        config_from_dict({"system": "patient", "patient": {"distance": -1.0}})
    with pytest.raises(ConfigError, match="face"):
        build_system(config_from_dict({"system": "patient", "tracker": {"kind": "blobs"}}))
    # run files of the PA-10 keep their old config text; patient ones carry [patient], and a
    # system's own section appears only in its own runs' files
    assert "[patient]" not in config_to_toml(config_from_dict({}))
    assert "[humanoid]" not in config_to_toml(config_from_dict({}))
    assert "[humanoid]" not in config_to_toml(config_from_dict({"system": "patient"}))
    text = config_to_toml(config_from_dict(_cfg(motion="rotating", period=40.0)))
    p = tmp_path / "c.toml"
    p.write_text(text)
    assert load_config(p).patient.period == 40.0
