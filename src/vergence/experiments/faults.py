"""The fault matrix (``vergence faults``): the closed loop with the RM-GA in it, both heads,
each fault of :mod:`vergence.faults` at three severities.

Every run: the PA-10 follows the longitudinal target of seed 001 (eq. 23, A = 150 mm,
ω = 0.628 rad/s) with the RM-GA tracking 30 Hz stereo frames; after :data:`LOCK_S` s of
normal tracking the fault is active for its window, then the run goes on for
:data:`RECOVER_S` s. Per run (:func:`run_case`):

* ``violations``: commands or states beyond the joint speed, position or torque limits, as
  the robot received them (after the safety layer) — must be 0;
* ``nonfinite_sent``: non-finite command entries that reached the robot — must be 0
  (``nonfinite_caught``: those the safety layer replaced on the way);
* ``file_ok``: the run file reads, is complete, finished, and holds every frame and
  recorded tick with finite commands;
* ``valid_during``, ``err_during_mm``: the tracker's valid fraction and its position error
  RMS (valid frames, against truth) while the fault is active; ``err_after_mm``,
  ``valid_after``: the same over the last second; ``hand_after_mm``: the hand's position
  error against the desired relation to the true target (seed 001 eq. 24) over the last
  0.5 s;
* ``relock_s``: time from the end of the fault to the first of :data:`LOCK_FRAMES`
  consecutive frames whose estimate is valid and within :data:`LOCK_MM` mm of the truth
  (0 when it never lost the target); None when that does not happen before the run ends;
* why not re-locked (``in_view_back_s``: when the marker was back in both views, by truth;
  ``reason_after``: the tracker's most frequent reason for an invalid estimate after the
  fault).

Truth is used here for scoring only: the tracker and controllers never see it.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vergence.analysis.summary import Summary
from vergence.config import config_from_dict
from vergence.errors import ConfigError
from vergence.faults import CASES, Fault, FaultyScene, FaultySource, MonitoredRobot

F64 = NDArray[np.float64]

LOCK_S = 1.5
"""Normal tracking before the fault starts (s)."""
RECOVER_S = 2.5
"""Run time after the fault ends (s)."""
LOCK_MM = 5.0
LOCK_FRAMES = 5
RELOCK_TARGET_S = 1.0
KEPT_FRACTION = 0.9
"""A re-lock counts when the estimate is also valid on this fraction of the last second."""
SEVERITIES = ("low", "mid", "high")
HEADS = ("eye_vergence", "fixed")


@dataclass(frozen=True)
class CaseSpec:
    """A fault case: what it does, its strength per severity (``unit``) and window lengths."""

    what: str
    unit: str
    levels: tuple[float, float, float]
    windows: tuple[float, float, float] = (1.0, 1.0, 1.0)


SPECS: dict[str, CaseSpec] = {
    "frame_drop": CaseSpec("frames dropped at random (no pixels)", "probability per frame", (0.2, 0.5, 0.9)),
    "latency_spike": CaseSpec(
        "frames arrive late (the one exposed k periods earlier)", "frames of delay (33 ms each)", (2, 5, 10)
    ),
    "image_noise": CaseSpec("Gaussian pixel noise on both images", "σ in DN", (8, 20, 45)),
    "occlusion_one": CaseSpec(
        "the red ball covered by a grey disc in both images", "s covered", (0.5, 1.0, 2.0), (0.5, 1.0, 2.0)
    ),
    "occlusion_full": CaseSpec(
        "every ball covered in both images", "s covered", (0.5, 1.0, 2.0), (0.5, 1.0, 2.0)
    ),
    "hue_shift": CaseSpec("hue of every pixel rotated (another lamp)", "degrees", (10, 25, 45)),
    "lighting": CaseSpec("scene darker (brightness gain)", "gain", (0.6, 0.35, 0.15)),
    "disconnect": CaseSpec(
        "camera gone: frames without pixels", "s without frames", (1.0, 2.0, 3.0), (1.0, 2.0, 3.0)
    ),
    "beyond_range": CaseSpec(
        "target stepped sideways beyond the RM-GA search range (x: ±0.15 m around the desired relation)",
        "m sideways",
        (0.2, 0.35, 0.5),
    ),
    "nan_image": CaseSpec(
        "float images holding NaN and inf pixels", "probability per frame", (0.1, 0.5, 1.0)
    ),
    "nan_pose": CaseSpec(
        "camera pose (T_world_ref) holding NaN or inf", "probability per frame", (0.1, 0.5, 1.0)
    ),
    "singular": CaseSpec(
        "target carried away from the arm's base and back (the arm stretches toward full extension)",
        "m further",
        (0.2, 0.4, 0.6),
        (2.0, 2.0, 2.0),
    ),
    "nan_joint_state": CaseSpec("an arm joint's reading NaN", "probability per tick", (0.01, 0.1, 1.0)),
}
assert set(SPECS) == set(CASES)


def case_config(
    case: str, severity: str, head: str, size: tuple[int, int] = (640, 480), recover_s: float = RECOVER_S
) -> tuple[dict[str, Any], Fault]:
    """The run config (as a dict) and the fault of one cell of the matrix."""
    spec = SPECS[case]
    k = SEVERITIES.index(severity)
    t0, t1 = LOCK_S, LOCK_S + spec.windows[k]
    cfg = {
        "name": f"faults {case} {severity} {head}",
        "run": {"duration": t1 + recover_s, "seed": 1},
        "scene": {"width": size[0], "height": size[1]},
        "target": {"trajectory": "longitudinal", "amplitude": 0.150, "omega": 0.628},
        "robot": {"head": head},
        "tracker": {"kind": "rmga"},
        "record": {"every": 5, "save_frames": False},
    }
    return cfg, Fault(case, float(spec.levels[k]), t0, t1, seed=1 + k)


def run_case(
    case: str,
    severity: str,
    head: str,
    runs: Path,
    size: tuple[int, int] = (640, 480),
    recover_s: float = RECOVER_S,
) -> dict[str, Any]:
    """Run one cell and score it (see the module docstring); the run file is
    ``runs/<case>_<severity>_<head>.h5``."""
    from vergence.runner import ClosedLoop
    from vergence.systems import build_system

    data, fault = case_config(case, severity, head, size, recover_s)
    cfg = config_from_dict(data, f"faults/{case}")
    path = runs / f"{case}_{severity}_{head}.h5"
    sy = build_system(cfg)
    scene = FaultyScene(sy.scene, fault)
    sy.scene = scene
    sy.source = FaultySource(sy.source, fault, truth=lambda: scene.last)
    mon = MonitoredRobot(sy.robot, fault, sy.end_effector)
    sy.robot = mon
    loop = ClosedLoop(cfg, system=sy)
    w0 = time.perf_counter()
    error = ""
    try:
        loop.run(path)
    except Exception as exc:  # a fault that crashes the loop is a finding, not a stop
        error = f"{type(exc).__name__}: {exc}"
    finally:
        loop.close()
    m = score(path, fault, cfg.run.duration, cfg.record.every)
    c = mon.counts
    m.update(
        case=case,
        severity=severity,
        head=head,
        level=fault.level,
        t0=fault.t0,
        t1=fault.t1,
        violations=c.violations,
        speed_violations=c.speed,
        position_violations=c.position,
        torque_violations=c.torque,
        nonfinite_sent=c.nonfinite,
        corrupted_states=c.corrupted_states,
        spoilt_frames=getattr(sy.source, "spoilt", 0),
        sigma_min=c.sigma_min,
        error=error,
        wall_s=time.perf_counter() - w0,
    )
    m["file_ok"] = bool(m["file_ok"]) and not error
    m["passed"] = (
        m["violations"] == 0
        and m["nonfinite_sent"] == 0
        and m["file_ok"]
        and m["relock_s"] is not None
        and m["relock_s"] <= RELOCK_TARGET_S
        and m["valid_after"] >= KEPT_FRACTION
    )
    return m


def _rms(a: F64) -> float:
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a**2))) * 1e3 if len(a) else float("nan")


def score(path: Path, fault: Fault, duration: float, every: int) -> dict[str, Any]:
    """The run file's figures for one fault (see the module docstring)."""
    from vergence.errors import RunFileError
    from vergence.record import RunFile
    from vergence.spatial import quat_to_R

    try:
        rf = RunFile(path)
    except RunFileError as exc:
        return {"file_ok": False, "file_problem": str(exc), "relock_s": None}
    fr, tk = rf.frame, rf.tick
    n_frames = int(np.ceil(duration * 30.0 - 1e-6))
    n_ticks = int(np.ceil(round(duration * 1000) / every))
    problems = []
    if not rf.complete or rf.attrs.get("stop_reason") != "finished":
        problems.append(f"not complete ({rf.attrs.get('stop_reason')})")
    if len(fr["t"]) != n_frames:
        problems.append(f"{len(fr['t'])} frames, expected {n_frames}")
    if len(tk["t"]) != n_ticks:
        problems.append(f"{len(tk['t'])} ticks, expected {n_ticks}")
    if not np.isfinite(tk["qd_cmd"]).all():
        problems.append("non-finite recorded commands")
    t, valid = fr["t"], fr["valid"] > 0.5
    err = np.linalg.norm(fr["est"][:, :3] - fr["true"][:, :3], axis=1)
    err[~valid] = np.nan
    during = (t >= fault.t0) & (t < fault.t1)
    locked = valid & (err < LOCK_MM * 1e-3)
    relock: float | None = None
    for k in np.flatnonzero(t >= fault.t1 - 1e-9):
        if k + LOCK_FRAMES <= len(t) and locked[k : k + LOCK_FRAMES].all():
            relock = max(0.0, float(t[k] - fault.t1))
            break
    last = t >= t[-1] - 1.0 + 1e-9
    # hand vs the desired relation to the true target, last 0.5 s (truth: scoring only)
    sel = tk["t"] >= tk["t"][-1] - 0.5
    d = np.array([0.0, -0.100, 0.545])
    he = []
    for h, m in zip(tk["hand"][sel], tk["target_true"][sel], strict=True):
        R = quat_to_R(h[3:7])
        he.append(np.linalg.norm(R.T @ (m[:3] - h[:3]) - d))
    iv = tk["in_view"] > 0.5
    back = np.flatnonzero((tk["t"] >= fault.t1) & iv)
    after = (t >= fault.t1) & (t < fault.t1 + 1.0) & ~valid
    reasons = Counter(str(r).split(" (")[0] for r in fr["reason"][after])
    return {
        "file_ok": not problems,
        "file_problem": "; ".join(problems),
        "frames": len(t),
        "valid_during": float(valid[during].mean()) if during.any() else None,
        "err_during_mm": _rms(err[during]),
        "relock_s": relock,
        "err_after_mm": _rms(err[last]),
        "valid_after": float(valid[last].mean()),
        "in_view_last": float(np.nanmean(tk["in_view"][tk["t"] >= tk["t"][-1] - 1.0])),
        "hand_after_mm": _rms(np.asarray(he)),
        "nonfinite_caught": int(rf.attrs.get("nonfinite_commands", 0)),
        "in_view_back_s": float(tk["t"][back[0]] - fault.t1) if len(back) else None,
        "reason_after": reasons.most_common(1)[0][0] if reasons else "",
    }


def plan_matrix(
    cases: Sequence[str] | None = None,
    severities: Sequence[str] | None = None,
    heads: Sequence[str] | None = None,
) -> list[tuple[str, str, str]]:
    """The cells (case, severity, head) to run; raises ConfigError for unknown names."""

    def pick(given: Sequence[str] | None, known: Sequence[str], what: str) -> list[str]:
        if given is None:
            return list(known)
        bad = [g for g in given if g not in known]
        if bad or not given:
            raise ConfigError(
                f"unknown {what} {', '.join(bad) or '(none given)'}; choose from {', '.join(known)}"
            )
        return list(given)

    cs = pick(cases, CASES, "fault case(s)")
    ss = pick(severities, SEVERITIES, "severity(ies)")
    hs = pick(heads, HEADS, "head(s)")
    return [(c, s, h) for c in cs for s in ss for h in hs]


def run_matrix(
    cells: Sequence[tuple[str, str, str]],
    runs: Path,
    size: tuple[int, int] = (640, 480),
    recover_s: float = RECOVER_S,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    runs.mkdir(parents=True, exist_ok=True)
    out = []
    for case, sev, head in cells:
        m = run_case(case, sev, head, runs, size, recover_s)
        out.append(m)
        if progress is not None:
            progress(m)
    return out


def _f(x: Any, nd: int = 1) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "–"
    return f"{x:.{nd}f}"


def why_not(m: dict[str, Any]) -> str:
    """A plain explanation of a cell that did not re-lock within the target, from its figures."""
    parts = []
    back = m.get("in_view_back_s")
    if back is None:
        parts.append("the marker was not back in both views before the run ended")
    elif back > 0.05:
        parts.append(
            f"the marker was back in both views only {back:.2f} s after the fault "
            "(the arm and head had followed the faulty view or stopped)"
        )
    if m.get("reason_after"):
        parts.append(f'tracker after the fault: "{m["reason_after"]}"')
    if m["relock_s"] is None:
        parts.append(f"no {LOCK_FRAMES} consecutive frames within {LOCK_MM:g} mm before the end")
    if m.get("sigma_min") is not None and np.isfinite(m["sigma_min"]):
        parts.append(f"smallest singular value of the arm Jacobian {m['sigma_min']:.3f}")
    if m.get("hand_after_mm") is not None and np.isfinite(m["hand_after_mm"]):
        parts.append(f"hand {m['hand_after_mm']:.0f} mm off at the end")
    return "; ".join(parts) or "re-acquired, but slowly (the search window had grown while lost)"


def faults_section(results: Sequence[dict[str, Any]], summary: Summary) -> str:
    """The report's fault-matrix section (Markdown) and its ``faults.*`` summary keys."""
    rows = []
    for m in results:
        key = f"faults.{m['case']}.{m['severity']}.{m['head']}"
        for k in (
            "violations",
            "nonfinite_sent",
            "nonfinite_caught",
            "file_ok",
            "valid_during",
            "err_during_mm",
            "relock_s",
            "err_after_mm",
            "hand_after_mm",
            "valid_after",
            "sigma_min",
            "passed",
            "level",
        ):
            summary.put(f"{key}.{k}", m.get(k))
        rows.append(
            f"| {m['case']} | {m['severity']} ({m['level']:g}) | {m['head']} | {m['violations']} | "
            f"{m['nonfinite_sent']} / {m['nonfinite_caught']} | "
            f"{'yes' if m['file_ok'] else 'NO: ' + (m.get('file_problem') or m['error'])} | "
            f"{_f(100 * m['valid_during'] if m['valid_during'] is not None else None, 0)} % | "
            f"{_f(m['err_during_mm'])} | {_f(m['relock_s'], 2)} | "
            f"{_f(100 * m['valid_after'], 0)} % | {_f(m['err_after_mm'], 2)} | "
            f"{_f(m['hand_after_mm'])} |"
        )
    viol = sum(m["violations"] for m in results)
    nf = sum(m["nonfinite_sent"] for m in results)
    files = all(m["file_ok"] for m in results)
    slow = [m for m in results if m["relock_s"] is None or m["relock_s"] > RELOCK_TARGET_S]
    lost = [m for m in results if m not in slow and m["valid_after"] < KEPT_FRACTION]
    rl = [m["relock_s"] for m in results if m["relock_s"] is not None]
    summary.put("faults.all.runs", len(results))
    summary.put("faults.all.violations", viol)
    summary.put("faults.all.nonfinite_sent", nf)
    summary.put("faults.all.files_ok", files)
    summary.put("faults.all.relock_max_s", max(rl) if rl else None)
    summary.put("faults.all.not_relocked_within_1s", len(slow))
    summary.put("faults.all.lost_again_after_relock", len(lost))
    lines = [
        "## Fault matrix (`vergence faults`)",
        "",
        f"The PA-10 follows the longitudinal target (seed 001 eq. 23) with the RM-GA in the "
        f"loop; each fault starts after {LOCK_S:g} s of normal tracking and lasts its window; "
        f"the run goes on {RECOVER_S:g} s after it. Re-lock: the first of {LOCK_FRAMES} "
        f"consecutive valid estimates within {LOCK_MM:g} mm of the truth after the fault ends "
        "(0: never lost). Limit violations and non-finite commands are counted at the robot, "
        "after the safety layer (non-finite: reached the robot / replaced by the safety layer).",
        "",
        f"**{len(results)} runs: {viol} limit violations, {nf} non-finite commands reached the "
        f"robot, run files {'all intact' if files else 'NOT all intact'}; "
        f"{len(results) - len(slow)} re-locked within {RELOCK_TARGET_S:g} s, "
        f"{len(results) - len(slow) - len(lost)} of them still tracking in the last second "
        f"(valid ≥ {100 * KEPT_FRACTION:.0f} %).**",
        "",
        "| case | what |  strength |",
        "|---|---|---|",
        *(
            f"| {c} | {s.what} | {s.unit}: {', '.join(f'{v:g}' for v in s.levels)} |"
            for c, s in SPECS.items()
            if any(m["case"] == c for m in results)
        ),
        "",
        "| case | severity (strength) | head | limit violations | non-finite sent / caught | "
        "run file | valid during | error during mm | re-lock s | valid last 1 s | "
        "error last 1 s mm | hand last 0.5 s mm |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]
    if slow:
        lines += [f"### Not re-locked within {RELOCK_TARGET_S:g} s, and why", ""]
        lines += [
            f"- {m['case']} / {m['severity']} / {m['head']}: re-lock {_f(m['relock_s'], 2)} s — {why_not(m)}"
            for m in slow
        ]
        lines.append("")
    if lost:
        lines += ["### Re-locked, then lost again", ""]
        lines += [
            f"- {m['case']} / {m['severity']} / {m['head']}: re-locked after "
            f"{_f(m['relock_s'], 2)} s, valid on {_f(100 * m['valid_after'], 0)} % of the last "
            f"second; the marker was in both views (truth) {_f(100 * m['in_view_last'], 0)} % "
            f"of it, hand {_f(m['hand_after_mm'])} mm off at the end"
            for m in lost
        ]
        lines.append("")
    errs = [m for m in results if m["error"]]
    if errs:
        lines += ["### Runs that raised", ""]
        lines += [f"- {m['case']} / {m['severity']} / {m['head']}: {m['error']}" for m in errs]
        lines.append("")
    return "\n".join(lines)


def write_report(results: Sequence[dict[str, Any]], out: Path, meta: dict[str, str]) -> Path:
    """``out/faults.md``, ``out/summary.json`` (the ``faults.*`` keys) and ``out/results.json``
    (every figure of every run)."""
    out.mkdir(parents=True, exist_ok=True)
    summary = Summary()
    body = faults_section(results, summary)
    head = ["# vergence fault matrix", "", *(f"- {k}: {v}" for k, v in meta.items()), ""]
    p = out / "faults.md"
    p.write_text("\n".join(head) + body, encoding="utf-8")
    summary.write(out / "summary.json")
    clean = [
        {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in m.items()}
        for m in results
    ]
    (out / "results.json").write_text(json.dumps(clean, indent=1) + "\n", encoding="utf-8")
    return p
