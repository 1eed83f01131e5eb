"""The reproduction report's humanoid section (seed 004 Sect. 4), from the run files of the
``humanoid`` study (:func:`vergence.experiments.studies.humanoid_jobs`).

* Screw: the EKF's gripper pose against the truth (RMS) and the seed's linear-fit standard
  error on the ramping components, with a figure of the pose parameters like the seed's Fig. 5.
* Stacking: successes of the EKF loop and of the open-loop baseline on the same layouts and
  mis-calibrations, every failure's reason, the deepest contact of a held block, the lowest
  point of the gripper and the safety layer's clamps.

The paper's statements quoted are seed 004's (Sect. 4 and 5).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from vergence.analysis.summary import Summary
from vergence.experiments.execute import job_path
from vergence.experiments.humanoid import ScrewResult, judge, screw_figures
from vergence.experiments.studies import Job, heading
from vergence.record import RunFile
from vergence.spatial import inv_T, make_T, quat_to_R

F64 = NDArray[np.float64]
DPI = 80
#: seed 004 Sect. 4: the linear fit's standard error on the screw, position (mm) and angle (rad)
PAPER_SCREW_SE_MM, PAPER_SCREW_SE_RAD = 2.0, 0.04
PAPER_SCREW = ("a least-squares linear fit to the ramping components gives a standard error of about 2 mm "
               "and 0.04 radian")
PAPER_STACK = (
    "one run shown (Fig. 6): blue on green, yellow on top, from a large initial pose error; "
    "no success rate, calibration error or baseline is reported"
)


def _T(p7: F64) -> F64:
    return make_T(quat_to_R(p7[3:]), p7[:3]) if np.isfinite(p7).all() else np.full((4, 4), np.nan)


def screw_from_run(rf: RunFile) -> ScrewResult:
    """The screw's figures from a run file: estimates in B (``est_ref``), truth in B by the
    head base's (fixed) pose, derived from any valid frame (``est`` = W T_B · ``est_ref``)."""
    fr = rf.frame
    outcome = json.loads(str(rf.attrs.get("outcome", "{}")))
    win = outcome.get("screw_window")
    valid = fr["valid"] > 0.5
    if win is None or not valid.any():
        raise ValueError(f"{rf.path}: no screw in this run")
    i = int(np.flatnonzero(valid)[0])
    T_WB = _T(fr["est"][i]) @ inv_T(_T(fr["est_ref"][i]))
    T_BW = inv_T(T_WB)
    est = [_T(p) for p in fr["est_ref"]]
    true = [T_BW @ _T(p) for p in fr["true"]]
    return screw_figures(np.asarray(fr["t"]), est, true, valid, (float(win[0]), float(win[1])))


def _screw_figure(r: ScrewResult, path: Path) -> None:
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    t = r.t - r.t[0]
    names = ("X", "Y", "Z")
    for k in range(3):
        axes[0].plot(t, r.est_rho[:, k] * 1e3, label=f"{names[k]} estimate")
        axes[0].plot(t, r.true_rho[:, k] * 1e3, "k:", lw=1)
    axes[0].set_ylabel("position in B (mm)")
    axes[0].legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    for k, n in enumerate(("φ (roll)", "θ (pitch)", "ψ (yaw)")):
        axes[1].plot(t, r.est_rho[:, 3 + k], label=f"{n} estimate")
        axes[1].plot(t, r.true_rho[:, 3 + k], "k:", lw=1)
    axes[1].set_ylabel("Euler angles (rad)")
    axes[1].set_xlabel("time in the screw (s); dotted: truth")
    axes[1].legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    fig.suptitle("Screw trajectory: EKF gripper pose (seed 004 Fig. 5)")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _f(x: float | None, nd: int = 2) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def humanoid_section(runs: Path, jobs: list[Job], out: Path, summary: Summary) -> str:
    """The report's humanoid section ("" if the study was not run)."""
    mine = [j for j in jobs if j.study == "humanoid"]
    if not mine:
        return ""
    lines = [heading('humanoid'), ""]
    screw_jobs = [j for j in mine if j.key == "screw"]
    if screw_jobs:
        j = screw_jobs[0]
        r = screw_from_run(RunFile(job_path(runs, j)))
        secs = j.config["humanoid"].get("screw_seconds", 7.0)
        _screw_figure(r, out / "humanoid_screw.png")
        lines += [
            f"### Screw trajectory ({secs:g} s at 45 mm/s and 0.35 rad/s about the gripper's z axis, "
            "head tracking the gripper)",
            "",
            "| figure | seed 004 | ours |",
            "|---|---|---|",
            f"| pose error against truth, position RMS | – (no ground truth) | {_f(r.pos_rms_mm)} mm |",
            f"| pose error against truth, orientation RMS | – | {_f(r.ori_rms_rad, 4)} rad |",
            f"| linear-fit standard error, position (X) | about {PAPER_SCREW_SE_MM:g} mm | "
            f"{_f(r.fit_se_pos_mm)} mm |",
            f"| linear-fit standard error, orientation (θ) | about {PAPER_SCREW_SE_RAD:g} rad | "
            f"{_f(r.fit_se_ang_rad, 4)} rad |",
            f"| the same fit on the true pose (the servo's own departure from a screw) | – | "
            f"{_f(r.truth_fit_se_pos_mm)} mm, {_f(r.truth_fit_se_ang_rad, 4)} rad |",
            f"| frames with an estimate | 7 s of estimates | {r.valid_frames} of {r.frames} |",
            "",
            f'Seed 004: "{PAPER_SCREW}". Ours is the same fit on the EKF\'s estimate; the truth '
            "columns are what the simulation adds. Cameras calibrated (the model is the truth).",
            "",
            "![screw](humanoid_screw.png)",
            "",
        ]
        summary.put("humanoid.screw.pos_rms_mm", r.pos_rms_mm)
        summary.put("humanoid.screw.ori_rms_rad", r.ori_rms_rad)
        summary.put("humanoid.screw.fit_se_pos_mm", r.fit_se_pos_mm)
        summary.put("humanoid.screw.fit_se_ang_rad", r.fit_se_ang_rad)
    stack = [j for j in mine if j.key.startswith("stack_")]
    per: dict[str, list[tuple[int, bool, str, dict[str, Any]]]] = {"ekf": [], "open_loop": []}
    for j in stack:
        rf = RunFile(job_path(runs, j))
        o = json.loads(str(rf.attrs.get("outcome", "{}")))
        ok, why = judge(o, float(j.config["run"]["duration"]))
        clamps = int(
            np.sum(rf.attrs.get("clamps_speed", 0))
            + np.sum(rf.attrs.get("clamps_position", 0))
            + np.sum(rf.attrs.get("clamps_torque", 0))
        )
        o["_clamps"] = clamps
        per[j.config["humanoid"]["loop"]].append((int(j.config["run"]["seed"]), ok, why, o))
    n = len(per["ekf"])
    succ = sum(ok for _s, ok, _w, _o in per["ekf"])
    succ_ol = sum(ok for _s, ok, _w, _o in per["open_loop"])
    summary.put("humanoid.stacking.trials", n)
    summary.put("humanoid.stacking.successes", succ if n else None)
    summary.put("humanoid.stacking.open_loop_successes", succ_ol if per["open_loop"] else None)
    lines += ["### Stacking with mis-calibration (blue on green, yellow on top)", ""]
    if not n:
        lines += [
            "Not run in the quick set (each trial is ~40 s of simulation): "
            "`vergence reproduce --only humanoid` runs 20 layouts with both loops.",
            "",
        ]
        return "\n".join(lines)
    allo = [o for v in per.values() for *_x, o in v]
    pen = max(max(o.get("max_penetration_mm", {"-": 0.0}).values()) for o in allo)
    low = min(float(o.get("min_gripper_z_mm", math.inf)) for o in allo)
    clamps = sum(int(o["_clamps"]) for o in allo)
    summary.put("humanoid.stacking.max_penetration_mm", pen)
    summary.put("humanoid.stacking.clamps", clamps)
    ekf_o = [o for _s, ok, _w, o in per["ekf"] if ok]
    off = max(
        (float(o[k]["offset_mm"]) for o in ekf_o for k in ("blue_on_green", "yellow_on_blue") if k in o),
        default=math.nan,
    )
    sc_err = max(
        (
            float(np.max(np.abs(np.subtract(o["stereo_scale"], o["stereo_scale_true"]))))
            for _s, _ok, _w, o in per["ekf"]
            if "stereo_scale" in o and "stereo_scale_true" in o
        ),
        default=math.nan,
    )
    summary.put("humanoid.stacking.max_offset_mm", off if math.isfinite(off) else None)
    per_loop = {
        lp: (
            max((max(o.get("max_penetration_mm", {"-": 0.0}).values()) for *_x, o in v), default=math.nan),
            min((float(o.get("min_gripper_z_mm", math.inf)) for *_x, o in v), default=math.nan),
        )
        for lp, v in per.items()
    }
    summary.put("humanoid.stacking.ekf_max_penetration_mm", per_loop["ekf"][0])
    summary.put("humanoid.stacking.stereo_scale_err_max", sc_err if math.isfinite(sc_err) else None)
    lines += [
        "Each seed draws a block layout and a mis-calibration of the truth against the controller's "
        "model: hand-eye 10 mm and 5°, camera baseline and focal length ±5 %, arm link lengths ±5 %, "
        "joint zeros up to ±1°. Success is judged on the truth: blue resting on green and yellow on "
        "blue (axes within 18 mm, upright), the task finished, and no block driven into the table "
        "or another block nor the hand into a block.",
        "",
        "| loop | seed 004 | stacked |",
        "|---|---|---|",
        f"| EKF gripper tracking + look-then-move (the seed's) | {PAPER_STACK} | {succ} of {n} |",
        f"| open loop: look once, then move by the arm's model | – | {succ_ol} of {len(per['open_loop'])} |",
        "",
        f"Stacked by the EKF loop: the largest offset between a block's axis and the one below it "
        f"{_f(off, 1)} mm (success allows 17.6 mm: 0.8 of the radius). The EKF's stereo scales "
        f"(self-calibration from the gripper's LED shape) ended within {_f(sc_err, 4)} of the drawn "
        "truth in every EKF run.",
        "",
        f"Deepest contact of a held block with the table or a block: {pen:.2f} mm; lowest point of the "
        f"gripper: {low:.1f} mm above the table top (EKF loop: {_f(per_loop['ekf'][0])} mm and "
        f"{_f(per_loop['ekf'][1], 1)} mm; open loop: {_f(per_loop['open_loop'][0])} mm and "
        f"{_f(per_loop['open_loop'][1], 1)} mm); safety-layer clamps over all runs: {clamps} "
        "(commands always pass the safety layer, so none reached the robot beyond a limit).",
        "",
    ]
    for lp in ("ekf", "open_loop"):
        fails = [(s, w) for s, ok, w, _o in per[lp] if not ok]
        if fails:
            lines += [f"Failures ({lp}):", ""] + [f"- seed {s}: {w}" for s, w in fails] + [""]
    return "\n".join(lines)
