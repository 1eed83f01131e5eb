"""The report's closing table (``fidelity.conclusions_section``) and its section numbers:
the patient robot's and the humanoid's claims are judged from the summary's figures, and a
study that was not run leaves no row."""

from __future__ import annotations

from vergence.analysis.fidelity import conclusions_section
from vergence.analysis.summary import Summary
from vergence.experiments.studies import STUDIES, conclusions_number, heading


def _patient_humanoid(peak_mm: float, stacked: int) -> Summary:
    s = Summary()
    s.put("patient.side_to_side.gaze_error_peak_mm", peak_mm)
    s.put("patient.side_to_side.gaze_error_rms_mm", 14.8)
    s.put("patient.side_to_side.fitness_min", 0.267)
    for T in (30, 40):
        s.put(f"patient.rotating.T{T}.gaze_error_peak_mm", 11.0)
        s.put(f"patient.rotating.T{T}.valid_fraction", 1.0)
        s.put(f"patient.rotating.T{T}.fitness_min", 0.355)
    s.put("humanoid.screw.fit_se_pos_mm", 0.71)
    s.put("humanoid.screw.fit_se_ang_rad", 0.0039)
    s.put("humanoid.screw.pos_rms_mm", 0.44)
    s.put("humanoid.screw.ori_rms_rad", 0.0067)
    s.put("humanoid.stacking.successes", stacked)
    s.put("humanoid.stacking.trials", 20)
    s.put("humanoid.stacking.open_loop_successes", 1)
    return s


def _row(md: str, start: str) -> str:
    rows = [line for line in md.splitlines() if line.startswith(f"| {start}")]
    assert len(rows) == 1, md
    return rows[0]


def test_patient_and_humanoid_rows_carry_the_figures_and_verdicts() -> None:
    md = conclusions_section(_patient_humanoid(37.2, 20))
    side = _row(md, "Patient robot follows")
    assert "peak 37.2 mm, RMS 14.8 mm" in side and "reproduced (peak ≤ 60 mm)" in side
    rot = _row(md, "Patient robot tracks the rotating face")
    assert "T = 30 s: peak 11.0 mm, valid 100 %" in rot and rot.endswith("| reproduced |")
    screw = _row(md, "EKF gripper pose")
    assert "0.71 mm, 0.0039 rad" in screw and "reproduced" in screw
    stack = _row(md, "Self-calibrating loop")
    assert "EKF loop 20 of 20" in stack and "open loop (look once, then move) 1 of 20" in stack


def test_verdicts_follow_the_numbers() -> None:
    md = conclusions_section(_patient_humanoid(75.0, 12))
    assert "NOT reproduced (peak > 60 mm)" in _row(md, "Patient robot follows")
    assert "EKF loop below 95 %" in _row(md, "Self-calibrating loop")


def test_rows_of_studies_not_run_are_left_out() -> None:
    assert conclusions_section(Summary()) == ""
    s = Summary()
    s.put("humanoid.stacking.successes", 20)
    s.put("humanoid.stacking.trials", 20)
    md = conclusions_section(s)
    assert "Self-calibrating loop" in md and "Patient robot" not in md


def test_the_conclusions_come_after_every_study() -> None:
    assert heading("patient").startswith("## 5. Patient robot")
    assert conclusions_number() == len(STUDIES) + 1
    assert conclusions_section(_patient_humanoid(37.2, 20)).startswith(
        f"## {conclusions_number()}. Conclusions")
