"""Camera realism in the loop (``[camera]``), gain profiles and the fidelity studies' plans."""

from __future__ import annotations

import numpy as np
import pytest

from vergence.config import CameraSection, config_from_dict
from vergence.errors import ConfigError
from vergence.experiments.studies import LENS_K1, plan
from vergence.sim.optics import LensDistortion
from vergence.sim.render import StereoRenderer
from vergence.systems import build_system


def test_camera_effects_are_off_by_default_and_validated():
    cfg = config_from_dict({})
    assert not cfg.camera.enabled
    sy = build_system(config_from_dict({"tracker": {"kind": "rmga"}}))
    try:
        assert isinstance(sy.source, StereoRenderer)
    finally:
        sy.close()
    with pytest.raises(ConfigError, match=r"camera\.dist"):
        config_from_dict({"camera": {"dist": [0.1] * 6}})
    assert CameraSection(noise=True).enabled and CameraSection(dist=[-0.1]).distorts


@pytest.mark.parametrize("known", [False, True])
def test_lens_moves_the_marker_as_the_model_says_and_the_rig_knows_it_or_not(known):
    cfg = {
        "robot": {"head": "fixed"},
        "tracker": {"kind": "rmga"},
        "camera": {"dist": [LENS_K1], "lens_known": known},
    }
    sy = build_system(config_from_dict(cfg))
    plain = build_system(config_from_dict({"robot": {"head": "fixed"}, "tracker": {"kind": "rmga"}}))
    try:
        f = sy.source.capture()
        g = plain.source.capture()
        assert f.right.shape == g.right.shape == (480, 640, 3) and f.right.dtype == np.uint8
        # the tracker is told a pinhole rig (as in the seeds) or the true lens
        assert f.rig.right.dist[:1] == ((LENS_K1,) if known else ())
        # the image is the plain pinhole render seen through the lens: remapping the plain
        # 640x480 render (an independent path, no covering render, no fovy change) gives the
        # same image wherever the plain render covers the ray
        lens = LensDistortion(sy.source.camera)  # type: ignore[attr-defined]
        ref = lens.apply(g.right)
        covered = (lens.map_x >= 1) & (lens.map_x <= 638) & (lens.map_y >= 1) & (lens.map_y <= 478)
        diff = np.abs(f.right.astype(float) - ref)[covered]
        assert diff.mean() < 1.0 and np.quantile(diff, 0.999) < 60
        # and it differs from the undistorted render where the marker is (~3 px shift)
        assert np.abs(f.right.astype(float) - g.right).max(axis=2).sum() > 500 * 40
    finally:
        sy.close()
        plain.close()


def test_motion_blur_and_noise_leave_the_simulation_state_untouched():
    cfg = {
        "tracker": {"kind": "rmga"},
        "target": {"trajectory": "lateral", "omega": 2.0},
        "camera": {"exposure_s": 1 / 60, "subframes": 3, "noise": True},
    }
    sy = build_system(config_from_dict(cfg))
    try:
        w = sy.world
        w.data.qvel[:] = 0.3  # the joints moving during the exposure
        q, tgt = w.data.qpos.copy(), w.target_pose()
        a = sy.source.capture()
        b = sy.source.capture()
        np.testing.assert_array_equal(w.data.qpos, q)
        np.testing.assert_array_equal(w.target_pose(), tgt)
        assert not np.array_equal(a.left, b.left)  # fresh noise each frame
        assert np.abs(a.left.astype(int) - b.left.astype(int)).mean() < 5
    finally:
        sy.close()


def test_realistic_cameras_render_on_the_tracker_thread_and_give_the_same_run(tmp_path):
    """Lens, motion blur and noise in the pipelined loop: the images are made on the tracker's
    thread (two-stage capture) and the run file is the one-thread loop's, image for image."""
    import h5py

    from vergence.runner import run_config

    base = {"target": {"trajectory": "lateral", "amplitude": 0.1, "omega": 2.0},
            "tracker": {"kind": "rmga"}, "record": {"save_frames": True},
            "camera": {"dist": [LENS_K1], "exposure_s": 1 / 60, "subframes": 2, "noise": True}}
    sy = build_system(config_from_dict(base))
    try:
        assert hasattr(sy.source, "expose") and hasattr(sy.source, "develop")
    finally:
        sy.close()
    runs = []
    for pipe in (False, True):
        cfg = config_from_dict({**base, "name": f"p{pipe}",
                                "run": {"duration": 0.3, "pipeline": pipe,
                                        "pipeline_render": "tracker"}})
        run_config(cfg, tmp_path / f"{pipe}.h5")
        with h5py.File(tmp_path / f"{pipe}.h5") as f:
            names: list[str] = []
            f.visit(names.append)
            runs.append({n: f[n][()] for n in names
                         if isinstance(f[n], h5py.Dataset) and not n.endswith("track_s")})
    assert runs[0].keys() == runs[1].keys() and len(runs[0]["frame/t"]) == 9
    assert runs[0]["images/last_left"].shape == (480, 640, 3)  # an image through the lens
    for k, a in runs[0].items():
        b = runs[1][k]
        same = (np.array_equal(a, b, equal_nan=True) if a.dtype.kind in "fiub"
                else bool((a == b).all()))
        assert same, f"{k} differs between the pipelined and the one-thread loop"


def test_lens_study_plans_both_heads_every_omega_with_a_pinhole_tracker_and_a_control():
    full = plan(only="longitudinal_lens")
    assert {j.omega for j in full} == {1.256, 0.628, 0.314, 0.209}
    assert {(j.head, j.config["camera"]["lens_known"]) for j in full} == {
        (h, k) for h in ("fixed", "eye_vergence") for k in (False, True)
    }
    assert all(j.config["camera"]["dist"] == [LENS_K1] for j in full)
    assert -0.3 <= LENS_K1 <= -0.1
    assert len(plan(quick=True, only="longitudinal_lens")) == 3


def test_gain_profiles_fill_in_only_the_gains_a_config_leaves_out():
    from vergence.config import ControlSection
    from vergence.control.profile import IDENTIFIED_KP_POS, PROFILES

    default = ControlSection()
    assert {k: getattr(default, k) for k in PROFILES["default"]} == PROFILES["default"]
    ident = config_from_dict({"control": {"profile": "identified"}}).control
    assert ident.kp_pos == IDENTIFIED_KP_POS and ident.eye_kp == default.eye_kp
    assert config_from_dict({"control": {"profile": "identified", "kp_pos": 2.0}}).control.kp_pos == 2.0
    with pytest.raises(ConfigError, match=r"control\.profile"):
        config_from_dict({"control": {"profile": "tuned"}})
    # the run file's TOML round-trips to the same gains
    import tomllib

    from vergence.config import config_to_toml

    cfg = config_from_dict({"control": {"profile": "identified"}})
    assert config_from_dict(tomllib.loads(config_to_toml(cfg))).control == cfg.control


def test_seed_faithful_tracker_is_the_seeds_pure_ga_searching_what_it_is_told():
    from vergence.vision.factory import make_tracker

    t = make_tracker(config_from_dict({"tracker": {"kind": "rmga", "seed_faithful": True,
                                                   "unknown": ["x", "z"]}}))
    c = t.config  # type: ignore[attr-defined]
    assert (c.refine, c.validity, c.follow, c.propose, c.restart_after) == (
        False, "fitness", False, False, 0)
    assert c.unknown == ("x", "z")


def _seed002_cfg(**over):
    from vergence.experiments.studies import plan as _plan

    job = next(j for j in _plan(quick=True, only="seed002") if j.head == "eye_vergence")
    cfg = {k: dict(v) if isinstance(v, dict) else v for k, v in job.config.items()}
    for k, v in over.items():
        cfg.setdefault(k, {}).update(v)
    return cfg


def test_seed002_controller_holds_its_relation_and_verges_both_eyes_on_a_moving_target(tmp_path):
    from vergence.record import RunFile
    from vergence.runner import run_config

    cfg = _seed002_cfg(run={"duration": 2.0}, target={"omega": 1.0})
    res = run_config(config_from_dict(cfg), tmp_path / "r.h5")
    tk = RunFile(tmp_path / "r.h5").tick
    assert res.clamps["torque"].sum() == 0 and res.clamps["nonfinite"] == 0
    late = tk["t"] > 1.0
    assert tk["in_view"][late].min() == 1.0
    # both cameras keep the target near their optical axes (eq. 16-20 with MFF)
    for side in ("left", "right"):
        p = tk[f"target_in_{side}"][late]
        assert np.max(np.abs(p[:, 0] / p[:, 2])) < 0.05, (side, p[:, 0] / p[:, 2])
    assert res.final_hand_error[0] < 0.035  # 20 mm at ω = 1 rad/s


def test_seed002_and_marker_scale_refuse_what_they_cannot_do():
    with pytest.raises(ConfigError, match="computed_torque"):
        build_system(config_from_dict(_seed002_cfg(robot={"servo": "velocity_pi"})))
    with pytest.raises(ConfigError, match="marker_scale"):
        build_system(config_from_dict(_seed002_cfg(tracker={"kind": "rmga"})))
