"""`vergence reproduce --quick` end to end: the report's tables hold numbers computed from the
run files, and a second call reuses the finished runs."""

from __future__ import annotations

import json
import re

import numpy as np
from typer.testing import CliRunner

from vergence.analysis.frequency import tracking_errors
from vergence.cli import app
from vergence.experiments.execute import job_path
from vergence.experiments.studies import plan
from vergence.record import RunFile


def _rows(md: str, first_cell: str) -> list[list[str]]:
    out = []
    for line in md.splitlines():
        if line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if cells[0] == first_cell:
                out.append(cells)
    return out


def test_quick_reproduction_report_is_computed_from_run_files(tmp_path):
    runs, report = tmp_path / "runs", tmp_path / "report"
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--runs", str(runs),
                                   "--report", str(report), "--workers", "2"])
    assert res.exit_code == 0, res.output
    md = (report / "README.md").read_text()
    for section in ("## 1.", "## 2.", "## 3.", "## 4."):
        assert section in md
    for png in ("longitudinal_w1.256.png", "fullsearch_maps_w0.618.png", "lateral_curves.png"):
        assert (report / png).stat().st_size > 5000
    # every table cell that should be a number is one
    long_rows = _rows(md, "1.256")
    assert len(long_rows) == 2
    for r in long_rows:
        for cell in r[2:]:
            float(cell)
    # ... and it is the number the run file gives
    jobs = plan(quick=True)
    job = next(j for j in jobs if j.study == "longitudinal" and j.head == "fixed")
    rf = RunFile(job_path(runs, job))
    dur = job.config["run"]["duration"]
    t_start = dur - (dur - 0.5 * 2 * np.pi / job.omega)  # half a period discarded
    e = tracking_errors(rf, 0, t_start)
    fixed_row = next(r for r in long_rows if r[1] == "fixed")
    assert float(fixed_row[2]) == round(e["estimate_rms"] * 1e3, 1)
    # summary.json: flat, dotted keys, the same figure as the table, unrounded
    summary = json.loads((report / "summary.json").read_text())
    assert all(isinstance(v, (int, float, str, bool)) or v is None for v in summary.values())
    assert summary[f"longitudinal.w{job.omega:.3f}.fixed.ga_err_rms_mm"] == e["estimate_rms"] * 1e3
    assert "lateral.eye_vergence.kept_up_to_rad_s" in summary
    for key in ("patient.side_to_side.gaze_error_rms_mm", "patient.side_to_side.gaze_error_peak_mm",
                "patient.rotating.T30.fitness_mean", "patient.rotating.T40.fitness_mean"):
        assert isinstance(summary[key], float)
    # the full-search table has six of our rows with fitness values in [0, 1]
    ours = [ln for ln in md.splitlines() if re.match(r"\| \([A-F]\) ", ln)]
    assert len(ours) == 6
    for ln in ours:
        f1, f2 = (float(c) for c in ln.strip("|").split("|")[1:3])
        assert 0.0 <= f1 <= 1.0 and 0.0 <= f2 <= 1.0
    # lateral: eye-vergence keeps the marker at ω = 2, the fixed head does not
    lat = {r[1]: r for r in _rows(md, "2.00")}
    assert lat["eye_vergence"][3] == "no" and lat["fixed"][3] == "yes"
    # a second call reuses every run
    res2 = CliRunner().invoke(app, ["reproduce", "--quick", "--runs", str(runs),
                                    "--report", str(report), "--only", "lateral"])
    assert res2.exit_code == 0
    assert "reused 4 finished run(s)" in res2.output


def test_unknown_study_is_a_clear_error(tmp_path):
    res = CliRunner().invoke(app, ["reproduce", "--only", "nope", "--runs", str(tmp_path)])
    assert res.exit_code == 2
    assert "unknown study" in res.output
