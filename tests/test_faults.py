"""Fault injection (issue 11 item 3): a reduced matrix of `vergence faults` on the closed loop
with the RM-GA in it, and the pieces it relies on (frame screening, the safety layer on NaN
joint readings, the wrappers). The full matrix is `vergence faults` (docs/results.md)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from vergence.control.safety import SafetyLayer
from vergence.experiments.faults import SPECS, faults_section, run_case
from vergence.faults import CASES, Fault, FaultySource, MonitoredRobot
from vergence.robots.limits import JointLimits
from vergence.robots.protocols import JointCommand
from vergence.runner import screen_frame

SIZE = (320, 240)  # the reduced matrix runs on smaller images (the full one: 640x480)

#: (case, severity, head): the faults that could put a NaN or an over-limit command on the
#: robot or crash the loop, at their worst, and one image fault per head
CELLS = [
    ("nan_image", "high", "eye_vergence"),
    ("nan_pose", "high", "fixed"),
    ("nan_joint_state", "high", "eye_vergence"),
    ("disconnect", "low", "fixed"),
    ("frame_drop", "high", "eye_vergence"),
    ("latency_spike", "high", "eye_vergence"),
    ("occlusion_full", "low", "eye_vergence"),
]


@pytest.fixture(scope="module")
def matrix(tmp_path_factory: pytest.TempPathFactory) -> list[dict]:
    runs = tmp_path_factory.mktemp("faults")
    return [run_case(c, s, h, runs, SIZE, recover_s=1.5) for c, s, h in CELLS]


def test_reduced_matrix_is_safe_and_recovers(matrix: list[dict]) -> None:
    for m in matrix:
        where = f"{m['case']}/{m['severity']}/{m['head']}"
        assert m["error"] == "", where
        assert m["violations"] == 0, where
        assert m["nonfinite_sent"] == 0, where
        assert m["file_ok"], (where, m["file_problem"])
        assert m["relock_s"] is not None and m["relock_s"] <= 1.0, (where, m)
        assert m["err_after_mm"] < 2.0, (where, m)
        assert m["valid_after"] >= 0.9 and m["passed"], (where, m)
    by = {m["case"]: m for m in matrix}
    # the faults really happened: frames spoilt, readings corrupted, the feedback cut
    assert by["nan_image"]["spoilt_frames"] >= 25 and by["nan_image"]["valid_during"] == 0.0
    assert by["nan_joint_state"]["corrupted_states"] >= 900
    assert by["nan_joint_state"]["nonfinite_caught"] >= 900  # replaced by the safety layer
    assert by["disconnect"]["valid_during"] == 0.0


def test_report_section_and_summary_keys(matrix: list[dict]) -> None:
    from vergence.analysis.summary import Summary

    s = Summary()
    text = faults_section(matrix, s)
    d = s.as_dict()
    assert d["faults.all.violations"] == 0 and d["faults.all.nonfinite_sent"] == 0
    assert d["faults.all.runs"] == len(CELLS) and d["faults.all.files_ok"] is True
    assert isinstance(d["faults.nan_pose.high.fixed.relock_s"], float)
    assert "| nan_joint_state | high (1) | eye_vergence | 0 |" in text
    json.dumps(d)


def test_every_case_has_three_severities() -> None:
    assert set(SPECS) == set(CASES) and len(CASES) >= 12
    assert all(len(s.levels) == 3 and len(s.windows) == 3 for s in SPECS.values())


def test_safety_layer_holds_a_joint_whose_reading_is_nan() -> None:
    lim = JointLimits(np.full(3, -1.0), np.full(3, 1.0), np.full(3, 2.0), np.full(3, 5.0))
    sl = SafetyLayer(lim)
    q = np.array([0.0, np.nan, 0.95])
    out = sl.velocity(np.array([0.5, 0.5, 0.5]), q)
    assert np.isfinite(out).all() and out[1] == 0.0 and out[0] == 0.5
    assert sl.nonfinite == 1
    pos = sl.position(np.array([0.2, np.nan, 0.0]), q)
    assert np.isfinite(pos).all()


def test_screen_frame_names_what_is_wrong() -> None:
    from vergence.sim.render import StereoRenderer
    from vergence.sim.world import SimWorld

    w = SimWorld()
    with StereoRenderer(w) as r:
        f = r.capture()
        assert screen_frame(f, True) is None
        for case, words in (
            ("disconnect", "no image"),
            ("nan_image", "uint8"),
            ("nan_pose", "non-finite camera pose"),
        ):
            src = FaultySource(r, Fault(case, 1.0, 0.0, 1.0), truth=lambda: np.eye(4))
            reason = screen_frame(src.capture(), True)
            assert reason is not None and words in reason, (case, reason)


def test_monitor_counts_what_reaches_the_robot() -> None:
    from vergence.config import config_from_dict
    from vergence.systems import build_system

    sy = build_system(config_from_dict({"run": {"render": False}}))
    mon = MonitoredRobot(sy.robot, None, sy.end_effector)
    n = sy.robot.layout.n
    qd = np.zeros(n)
    qd[0] = 10.0  # beyond the 1 rad/s of q1
    qd[1] = np.nan
    mon.send(JointCommand(qd))
    assert mon.counts.speed == 1 and mon.counts.nonfinite == 1 and mon.counts.violations == 1
    sy.close()


def test_cli_faults_validates_before_running(tmp_path: Path) -> None:
    from vergence.cli import app

    r = CliRunner().invoke(app, ["faults", "--cases", "earthquake", "--out", str(tmp_path / "f")])
    assert r.exit_code == 2 and "earthquake" in r.output and "frame_drop" in r.output
    assert not (tmp_path / "f").exists()
    (tmp_path / "g" / "runs").mkdir(parents=True)
    (tmp_path / "g" / "runs" / "x.h5").write_bytes(b"")
    r = CliRunner().invoke(app, ["faults", "--out", str(tmp_path / "g")])
    assert r.exit_code == 2 and "--force" in r.output
