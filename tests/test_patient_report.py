"""The patient robot's report section and summary keys, and `vergence demo --system patient`."""

from __future__ import annotations

import copy

import pytest
from typer.testing import CliRunner

from vergence.analysis.patient_report import patient_section
from vergence.analysis.summary import Summary
from vergence.cli import app
from vergence.experiments.execute import job_path, run_job
from vergence.experiments.patient import gaze_series, stops_matching
from vergence.experiments.studies import plan
from vergence.record import RunFile


def test_patient_section_reports_the_run_files(tmp_path) -> None:
    jobs = [copy.deepcopy(j) for j in plan(quick=True, only="patient")]
    assert {j.key for j in jobs} == {"patient_side", "patient_rot_T30", "patient_rot_T40", "patient_turn"}
    for j in jobs:  # shortened, oracle: the section's arithmetic, not the study's figures
        j.config["run"]["duration"] = 2.5
        if j.key == "patient_turn":  # the face tracker, turned fast past its yaw window
            j.config["run"]["duration"] = 2.2
            j.config["patient"].update({"start": 0.3, "turn_rate": 0.8})
        else:
            j.config["tracker"] = {"kind": "oracle"}
            j.config["run"]["render"] = j.key == "patient_side"  # its images: cameras.png
        run_job(j, tmp_path / "runs")
    s = Summary()
    md = patient_section(tmp_path / "runs", jobs, tmp_path, s)
    d = s.as_dict()
    for key in (
        "patient.side_to_side.gaze_error_rms_mm",
        "patient.side_to_side.gaze_error_peak_mm",
        "patient.rotating.T30.fitness_mean",
        "patient.rotating.T40.fitness_mean",
        "patient.turning.stops_matching_deg",
    ):
        assert key in d
    side = gaze_series(RunFile(job_path(tmp_path / "runs", next(j for j in jobs if j.key == "patient_side"))))
    assert d["patient.side_to_side.gaze_error_rms_mm"] == pytest.approx(side.rms_mm)
    assert f"| side to side | – | 2.5 | {side.rms_mm:.1f} |" in md
    assert d["patient.rotating.T30.fitness_mean"] == 1.0  # the oracle's
    # turned at 0.8 rad/s up to 80°: past the model's ±60° yaw window, so it stops matching
    jt = next(j for j in jobs if j.key == "patient_turn")
    angle, reached = stops_matching(RunFile(job_path(tmp_path / "runs", jt)), 0.3, 0.8)
    assert angle is not None and 10.0 < angle < 80.0 and reached == pytest.approx(80.2, abs=0.1)
    assert d["patient.turning.stops_matching_deg"] == angle
    assert f"up to **{angle:.0f}°**" in md
    for png in ("patient_side.png", "patient_rot_T30.png", "patient_rot_T40.png", "patient_turn.png"):
        assert (tmp_path / png).stat().st_size > 5000
    assert '"control error is only up to about 60 [mm]' in md


def test_demo_system_patient(tmp_path) -> None:
    res = CliRunner().invoke(
        app,
        ["demo", "--system", "patient", "--duration", "2", "--out", str(tmp_path)],
        env={"COLUMNS": "200"},
    )
    assert res.exit_code == 0, res.output
    assert "gaze error (image centre vs face centre)" in res.output
    (d,) = list(tmp_path.iterdir())
    assert (d / "patient_side.png").stat().st_size > 5000
    assert (d / "cameras.png").stat().st_size > 5000
    assert RunFile(d / "run.h5").system == "patient"
    bad = CliRunner().invoke(app, ["demo", "--system", "nope", "--out", str(tmp_path)])
    assert bad.exit_code == 2 and "unknown system" in bad.output
