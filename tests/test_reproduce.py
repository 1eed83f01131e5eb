"""`vergence reproduce --quick` end to end: the report's tables hold numbers computed from the
run files, and a second call reuses the finished runs."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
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


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One ``vergence reproduce --quick`` for the tests of this module: (runs, report)."""
    tmp = tmp_path_factory.mktemp("quick")
    runs, report = tmp / "runs", tmp / "report"
    res = CliRunner().invoke(app, ["reproduce", "--quick", "--runs", str(runs),
                                   "--report", str(report), "--workers", "2"])
    assert res.exit_code == 0, res.output
    return runs, report


def test_quick_reproduction_report_is_computed_from_run_files(quick):
    runs, report = quick
    md = (report / "README.md").read_text()
    for section in ("## 1.", "## 2.", "## 3.", "## 4."):
        assert section in md
    # the sections come in the order of their numbers, each number once
    nums = [int(line.split()[1].rstrip(".")) for line in md.splitlines()
            if line.startswith("## ") and line.split()[1].rstrip(".").isdigit()]
    assert nums == sorted(set(nums)) and len(nums) >= 4
    for png in ("longitudinal_w1.256.png", "fullsearch_maps_w0.618.png", "lateral_curves.png"):
        assert (report / png).stat().st_size > 5000
    # every table cell that should be a number is one
    long_rows = [r for r in _rows(md, "1.256") if len(r) == 11]  # study 1's table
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
    sec2 = md[md.index("## 2."):md.index("## 3.")]
    ours = [ln for ln in sec2.splitlines() if re.match(r"\| \([A-F]\) ", ln)]
    assert len(ours) == 6
    for ln in ours:
        f1, f2 = (float(c) for c in ln.strip("|").split("|")[1:3])
        assert 0.0 <= f1 <= 1.0 and 0.0 <= f2 <= 1.0
    # lateral: eye-vergence keeps the marker at ω = 2, the fixed head does not
    lat = {r[1]: r for r in _rows(md, "2.00")}
    assert lat["eye_vergence"][3] == "no" and lat["fixed"][3] == "yes"
    # a second call reuses every run
    res2 = CliRunner().invoke(app, ["reproduce", "--quick", "--runs", str(runs),
                                    "--report", str(report.parent / "report_lateral"),
                                    "--only", "lateral"])
    assert res2.exit_code == 0
    assert "reused 4 finished run(s)" in res2.output
    # and its report says so, with the run time behind it rather than the seconds of this call
    head = (report.parent / "report_lateral" / "README.md").read_text().splitlines()[2]
    assert "4 of the runs reused from an earlier invocation" in head
    assert float(head.split("invocation, ")[1].split(" s of run time")[0]) > 0


def test_unknown_study_is_a_clear_error(tmp_path):
    res = CliRunner().invoke(app, ["reproduce", "--only", "nope", "--runs", str(tmp_path)])
    assert res.exit_code == 2
    assert "unknown study" in res.output


def test_every_summary_figure_comes_from_the_run_files(quick, tmp_path):
    """summary.json holds nothing but what the run files give: rebuilt from a copy of the run
    files alone it is the same; swapping two runs' files swaps their figures; the issue-10
    figures recomputed here straight from the run files agree."""
    import math
    import shutil

    from vergence.analysis.identify import measure_dz
    from vergence.analysis.report import build_report

    runs, report = quick
    summary = json.loads((report / "summary.json").read_text())
    jobs = plan(quick=True)
    studies = {j.study for j in jobs}
    for key in summary:  # every key belongs to a study that has run files
        assert any(key.startswith(s.split("_")[0]) or key.startswith("identified.") for s in studies), key
    copy = tmp_path / "runs"
    shutil.copytree(runs, copy)
    build_report(copy, jobs, tmp_path / "again", {})
    assert json.loads((tmp_path / "again" / "summary.json").read_text()) == summary
    # swap the lens study's fixed and eye-vergence runs: their figures swap
    lens = {j.head: j for j in jobs if j.study == "longitudinal_lens"
            and not j.config["camera"]["lens_known"]}
    a, b = job_path(copy, lens["fixed"]), job_path(copy, lens["eye_vergence"])
    tmp = a.with_suffix(".tmp")
    a.rename(tmp)
    b.rename(a)
    tmp.rename(b)
    build_report(copy, jobs, tmp_path / "swapped", {})
    sw = json.loads((tmp_path / "swapped" / "summary.json").read_text())
    assert sw["longitudinal.lens.fixed_err_rms_mm"] == summary["longitudinal.lens.eye_err_rms_mm"]
    assert sw["longitudinal.lens.eye_err_rms_mm"] == summary["longitudinal.lens.fixed_err_rms_mm"]
    # recomputed from the run files
    jf = lens["fixed"]
    rf = RunFile(job_path(runs, jf))
    dur = jf.config["run"]["duration"]
    periods = dur * jf.omega / (2 * np.pi)
    t0 = min(0.5, periods - 0.55) * 2 * np.pi / jf.omega
    fixed_rms = tracking_errors(rf, 0, t0)["estimate_rms"] * 1e3
    assert summary["longitudinal.lens.fixed_err_rms_mm"] == pytest.approx(fixed_rms, rel=1e-12)
    jz = next(j for j in jobs if j.study == "fullsearch_xz")
    rz = RunFile(job_path(runs, jz))
    dz = measure_dz(rz, jz.omega, min(1.0, jz.config["run"]["duration"] * jz.omega / (2 * np.pi) - 0.55))
    assert summary["identified.dz_mm"] == pytest.approx(dz.amplitude * 1e3, rel=1e-12)
    assert summary["fullsearch_xz.w0.618.rows"] == sum(1 for k in rz.images if k.endswith("_left")
                                                       and k.startswith("snap"))
    for head in ("fixed", "eye_vergence"):
        jl = [j for j in jobs if j.study == "lateral_identified" and j.head == head]
        lost = [j.omega for j in jl if RunFile(job_path(runs, j)).tick["in_view"].min() < 1.0]
        got = summary[f"lateral.identified.{head}.lost_at_rad_s"]
        assert (got is None and not lost) or math.isclose(got, min(lost))
    # the open-loop eyes study: its angle error is the run's own, its ratio uses the lens
    # study's fixed run at the same ω
    je = next(j for j in jobs if j.study == "longitudinal_eyes")
    re_ = RunFile(job_path(runs, je))
    ang = json.loads(str(re_.attrs["outcome"]))["eye_open_loop"]
    key = f"longitudinal.eyes.w{je.omega:.3f}.slip"
    assert summary[f"{key}.angle_err_rms_mrad"] == pytest.approx(max(ang["rms_rad"]) * 1e3, rel=1e-12)
    assert summary["longitudinal.eyes.slip.min_ratio"] == pytest.approx(
        summary["longitudinal.lens.fixed_err_rms_mm"] / summary[f"{key}.ga_err_rms_mm"], rel=1e-12)
