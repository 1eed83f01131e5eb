"""Closed loop with the oracle pose source: static accuracy, lateral trackability, limits."""

from __future__ import annotations

import numpy as np
import pytest

from vergence.analysis.metrics import hand_error, pixel_offsets
from vergence.config import config_from_dict
from vergence.record import RunFile
from vergence.robots.limits import JointLimits
from vergence.runner import run_config
from vergence.sim.scene import build_model


def run(tmp_path, name, **sections):
    cfg = config_from_dict({"name": name, **sections})
    path = tmp_path / f"{name}.h5"
    res = run_config(cfg, path)
    return res, RunFile(path)


def assert_within_limits(rf: RunFile) -> None:
    lim = JointLimits.from_model(build_model())
    q, qd_cmd, tau = rf.tick["q"], rf.tick["qd_cmd"], rf.tick["tau"]
    assert np.all(q >= lim.q_min) and np.all(q <= lim.q_max)
    assert np.all(np.abs(qd_cmd) <= lim.qd_max + 1e-12)
    assert np.all(np.abs(tau) <= lim.tau_max + 1e-12)
    assert np.isfinite(tau).all()


@pytest.mark.parametrize("servo", ["velocity_pi", "computed_torque"])
def test_static_target_reaches_desired_relation(tmp_path, servo):
    _res, rf = run(tmp_path, f"static_{servo}", run={"duration": 5.0, "render": False},
                  robot={"servo": servo})
    e_pos, e_ang = hand_error(rf)
    assert e_pos < 1e-3, f"hand {e_pos * 1000:.2f} mm from the desired relation"
    assert np.degrees(e_ang) < 0.5
    off_l, off_r = pixel_offsets(rf)
    assert np.linalg.norm(off_l) < 2.0 and np.linalg.norm(off_r) < 2.0
    assert rf.complete
    assert_within_limits(rf)


def test_lateral_eye_vergence_keeps_target_fixed_head_loses_it(tmp_path):
    """Seed 002 Sect. V: 200 sin(ωt) mm. Eye-vergence holds the marker in both views at
    ω = 2.6 rad/s; the fixed head loses it already at ω = 1.5 rad/s (thresholds in
    benchmarks/lateral_thresholds.py)."""
    lateral = {"trajectory": "lateral", "amplitude": 0.2}
    _, ev = run(tmp_path, "ev", run={"duration": 6.0, "render": False},
                target={**lateral, "omega": 2.6})
    _, fx = run(tmp_path, "fx", run={"duration": 6.0, "render": False},
                target={**lateral, "omega": 1.5}, robot={"head": "fixed"})
    assert ev.tick["in_view"].min() == 1.0
    assert fx.tick["in_view"].mean() < 0.9
    # losing sight cuts the feedback: no valid estimate while the marker is out of view
    lost = fx.tick["in_view"] < 0.5
    assert lost.any() and fx.tick["valid"][lost].mean() < 0.1
    assert_within_limits(ev)
    assert_within_limits(fx)


def test_fixed_head_holds_parallel_axes(tmp_path):
    """The head's servo holds q8..q10 at zero; the arm's accelerations deflect it slightly."""
    _, rf = run(tmp_path, "fixed", run={"duration": 1.0, "render": False},
                robot={"head": "fixed"})
    assert np.abs(rf.tick["q"][:, 7:]).max() < np.radians(0.5)


def test_ik_assisted_term_and_latency_options(tmp_path):
    """Seed 001 eq. 13's IK term (k_ik > 0) still settles on the desired relation; with zero
    latency the estimate in use at a frame is that frame's own."""
    _, rf = run(tmp_path, "ik", run={"duration": 4.0, "render": False}, control={"k_ik": 2.0})
    e_pos, e_ang = hand_error(rf)
    assert e_pos < 1e-3 and np.degrees(e_ang) < 0.5
    _, r0 = run(tmp_path, "lat0", run={"duration": 1.0, "render": False},
                target={"trajectory": "lateral", "omega": 2.0, "amplitude": 0.2},
                tracker={"latency_frames": 0})
    _, r2 = run(tmp_path, "lat2", run={"duration": 1.0, "render": False},
                target={"trajectory": "lateral", "omega": 2.0, "amplitude": 0.2},
                tracker={"latency_frames": 2})
    # estimate in use vs truth: the older the estimate, the larger the error on a moving target
    def lag_error(r):
        ok = r.tick["valid"] > 0.5
        return np.abs(r.tick["target_est"][ok, 1] - r.tick["target_true"][ok, 1]).mean()

    assert lag_error(r0) < lag_error(r2)
    assert r0.tick["valid"][0] == 1.0 and r2.tick["valid"][0] == 0.0
