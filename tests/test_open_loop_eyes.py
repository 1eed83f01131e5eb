"""Open-loop eye motors in the loop (``camera.eye_open_loop``, seed 000 Sect. 3.2): the eye
loop and the tracker's rig use the integrated commands, the simulated joints what the motors
actually ran."""

from __future__ import annotations

import numpy as np
import pytest

from vergence.config import RunConfig
from vergence.errors import ConfigError
from vergence.record import RunFile
from vergence.runner import ClosedLoop
from vergence.sim.open_loop_eyes import BelievedRigSource, OpenLoopEyesController
from vergence.systems import build_system


def _cfg(**camera) -> RunConfig:
    return RunConfig.model_validate({
        "run": {"duration": 2.0, "seed": 1},
        "target": {"trajectory": "longitudinal", "amplitude": 0.15, "omega": 1.256},
        "tracker": {"kind": "oracle"},
        "camera": {"eye_open_loop": True, **camera},
    })


def test_believed_rig_is_the_rig_of_the_believed_head_angles() -> None:
    """The tracker's rig puts the cameras where forward kinematics puts them for the believed
    angles (checked against the world itself moved there), not where the joints are."""
    sy = build_system(_cfg())
    try:
        src = sy.source
        assert isinstance(src, BelievedRigSource)
        w = sy.world
        assert w is not None
        head = w.layout.slice("head")
        src.angles.q = np.array([0.05, -0.08, 0.11])  # believed; the joints stay at zero
        told = src.capture().rig
        q_true = w.state().q
        q_bel = q_true.copy()
        q_bel[head] = src.angles.q
        w.set_q(q_bel)
        ref = w.stereo_rig()
        w.set_q(q_true)
        np.testing.assert_allclose(told.T_ref_left, ref.T_ref_left, atol=1e-12)
        np.testing.assert_allclose(told.T_ref_right, ref.T_ref_right, atol=1e-12)
        # ... and it differs from the true rig by the angle error
        assert not np.allclose(told.T_ref_left, w.stereo_rig().T_ref_left, atol=1e-3)
    finally:
        sy.close()


def test_motors_run_the_increment_with_their_step_error(tmp_path) -> None:
    """With a 5 % step error per motor the true head angles drift from the believed ones by
    that fraction of the rotation; without one, truth follows belief up to the motors' lag;
    the head's commands stay within its limits."""
    spread = {}
    for sigma in (0.0, 0.05):
        loop = ClosedLoop(_cfg(eye_scale_error_sigma=sigma, calibration_seed=3))
        ctl = loop.system.controller
        assert isinstance(ctl, OpenLoopEyesController)
        try:
            res = loop.run(tmp_path / f"s{sigma}.h5")
            w = loop.world
            assert w is not None
            q_true = w.state().q[w.layout.slice("head")]
            believed = ctl.angles.believed
            scale = ctl.angles.scale
        finally:
            loop.close()
        head = slice(7, 10)  # the safety layer never had to cut a head command
        assert all(int(np.sum(res.clamps[k][head])) == 0 for k in ("speed", "position", "torque"))
        assert res.clamps["nonfinite"] == 0
        rotated = np.abs(believed).max()
        assert rotated > 0.01  # the eyes did turn (vergence on a target moving in depth)
        spread[sigma] = np.abs(q_true - believed).max()
        if sigma > 0:
            np.testing.assert_allclose(q_true - believed, scale * believed, atol=1.5e-3)
        rf = RunFile(tmp_path / f"s{sigma}.h5")
        assert rf.complete
    assert spread[0.0] < 2e-3
    assert spread[0.05] > 2 * spread[0.0]


def test_open_loop_eyes_need_the_velocity_law() -> None:
    cfg = _cfg().model_copy(update={})
    d = cfg.model_dump()
    d["control"]["law"] = "seed002"
    d["robot"]["servo"] = "computed_torque"
    with pytest.raises(ConfigError, match="eye_open_loop"):
        build_system(RunConfig.model_validate(d))
