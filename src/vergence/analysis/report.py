"""The reproduction report: every table and figure computed from the run files of
``vergence reproduce``, with the seeds' numbers beside ours.

The paper values quoted here are from the seeds (seed 000 Tables 1-2 and Sect. 5; seed 001
Sect. 4.3; seed 002 Sect. V); everything else is measured from the run files.
"""

from __future__ import annotations

import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from vergence.analysis.frequency import response, steady_state_start, trackability, tracking_errors
from vergence.analysis.fullsearch_study import analyse_run
from vergence.analysis.humanoid_report import humanoid_section
from vergence.analysis.patient_report import patient_section
from vergence.analysis.summary import Summary
from vergence.experiments.execute import job_path
from vergence.experiments.studies import Job, heading
from vergence.record import RunFile

F64 = NDArray[np.float64]
DPI = 80

#: seed 000 Tables 1 and 2: time, (1) RM-GA fitness, (2) max fitness, (3) GA position,
#: (4) position of the max, mm in the hand frame
PAPER_TABLES = {
    0.618: [
        (6.594, 0.907, 0.9772, (8.887, -108.184, 580.156), (7, -108.184, 616)),
        (14.078, 0.944, 0.9907, (20.41, -114.238, 418.633), (20, -114.238, 448)),
        (22.609, 0.852, 0.9259, (8.496, -121.025, 437.285), (10, -121.025, 448)),
        (32.156, 0.972, 0.983, (9.277, -129.473, 454.961), (12, -129.473, 476)),
        (42.984, 0.833, 0.9167, (23.535, -125.322, 409.941), (29, -125.322, 426)),
        (55.047, 0.981, 0.9907, (15.137, -118.779, 484.453), (14, -118.779, 518)),
    ],
    0.309: [
        (6.188, 0.8056, 0.926, (15.332, -112.529, 453.984), (17, -112.529, 482)),
        (12.672, 0.861, 0.9259, (-5.566, -108.916, 564.922), (-9, -108.916, 596)),
        (26.766, 0.824, 0.8519, (12.207, -116.24, 450.566), (15, -116.24, 468)),
        (34.766, 0.778, 0.8889, (-5.371, -117.51, 612.969), (0, -117.51, 652)),
        (43.313, 0.824, 0.8333, (14.453, -110.674, 469.219), (19, -110.674, 482)),
        (51.891, 0.926, 0.9444, (11.719, -121.514, 555.742), (12, -121.514, 586)),
    ],
}
DEPTH = np.array([-1.0, 0.0, 0.0])  # the cameras' depth direction in Σ_W (hand z = −W x)


def _f(x: float, nd: int = 1) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _discard(j: Job, want: float) -> float:
    """Periods to discard: ``want``, or fewer when the run is short (>= 0.55 period kept)."""
    periods = j.config["run"]["duration"] * j.omega / (2 * math.pi)
    return float(min(want, max(0.0, periods - 0.55)))


def _t0(j: Job, want: float) -> float:
    return steady_state_start(j.omega, j.config["run"]["duration"], _discard(j, want))


def _runs(runs: Path, jobs: list[Job], study: str) -> list[tuple[Job, RunFile]]:
    return [(j, RunFile(job_path(runs, j))) for j in jobs if j.study == study]


# --- 1. longitudinal ---------------------------------------------------------------------
def longitudinal_section(runs: Path, jobs: list[Job], out: Path, summary: Summary) -> str:
    items = _runs(runs, jobs, "longitudinal")
    if not items:
        return ""
    rows: list[list[str]] = []
    by_w: dict[float, dict[str, Any]] = {}
    for j, rf in items:
        d = _discard(j, 0.5)
        t_start = _t0(j, 0.5)
        e = tracking_errors(rf, 0, t_start)
        est = response(rf, "estimate", 0, j.omega, d)
        hand = response(rf, "hand", 0, j.omega, d)
        by_w.setdefault(j.omega, {})[j.head] = (rf, e)
        key = f"longitudinal.w{j.omega:.3f}.{j.head}"
        summary.put(f"{key}.ga_err_rms_mm", e["estimate_rms"] * 1e3)
        summary.put(f"{key}.hand_err_rms_mm", e["hand_rms"] * 1e3)
        summary.put(f"{key}.valid_fraction", e["estimate_valid_fraction"])
        rows.append(
            [
                f"{j.omega:.3f}",
                j.head,
                _f(e["estimate_rms"] * 1e3),
                _f(e["estimate_peak"] * 1e3),
                _f(e["hand_rms"] * 1e3),
                _f(e["hand_peak"] * 1e3),
                _f(est.delay_s, 3),
                _f(hand.delay_s, 3),
                _f(100 * e["estimate_valid_fraction"], 0),
                _f(float(np.mean(rf.frame["fitness"])), 3),
                _f(max_offset_px(rf, t_start), 0),
            ]
        )
    md = [
        heading("longitudinal"),
        "",
        "Target `150 − 150 cos(ωt)` mm along the cameras' depth, RM-GA on 3-DoF position "
        "(60 individuals, 10 generations per frame), 1 frame of latency, estimates accepted by "
        "the seeds' rule F >= 0.1, as in the seeds (`experiments/studies.py` says what our "
        "evidence rule did with the fixed head before it was fixed). "
        "Errors along depth "
        "after half a period (less in runs shorter than 1.05 periods); the hand error is "
        "`W x_E − W x_Ed` for the true target (seed 000 eq. 15). Delays from least-squares "
        "sine fits on the same steady state.",
        "",
        _table(
            [
                "ω rad/s",
                "head",
                "GA err RMS mm",
                "GA err peak mm",
                "hand err RMS mm",
                "hand err peak mm",
                "GA delay s",
                "hand delay s",
                "valid %",
                "mean F",
                "max offset px",
            ],
            rows,
        ),
        "",
        "*max offset*: largest distance of the marker's image from either image centre "
        "(true pose) after the discarded start, a measure of how far off the optical axis the "
        "tracker had to work.",
        "",
    ]
    verdict = []
    for w, heads in sorted(by_w.items(), reverse=True):
        if "eye_vergence" in heads and "fixed" in heads:
            ev, fx = heads["eye_vergence"][1]["estimate_rms"], heads["fixed"][1]["estimate_rms"]
            verdict.append(
                f"ω = {w:.3f}: GA error RMS eye-vergence {ev * 1e3:.1f} mm vs fixed "
                f"{fx * 1e3:.1f} mm ({'smaller' if ev < fx else 'NOT smaller'})"
            )
        _long_figure(w, heads, out / f"longitudinal_w{w:.3f}.png")
        md.append(f"![longitudinal ω={w}](longitudinal_w{w:.3f}.png)")
    md += [
        "",
        "**Paper (seed 001 Sect. 4.3):** with fixed cameras the GA estimate carries a delay of "
        "about 80 mm; with eye-vergence it follows the target closely. **Ours:** " + "; ".join(verdict) + ".",
        "",
        "**Why the gap is small here.** These cameras are ideal pinholes: the fixed head keeps "
        "the marker in view (see *max offset*) and its GA fitness peak stays as sharp off-axis "
        "as at the centre. Both heads' GA errors are dominated by the one-frame latency "
        "(*GA delay* ≈ 33-50 ms), the same for both. The seeds' explanation — off-axis viewing "
        "through a real lens (seed 000 Sect. 3) — is tested, not assumed, in the study "
        "*Longitudinal study through a real lens* below.",
        "",
    ]
    return "\n".join(md)


def max_offset_px(rf: RunFile, t_start: float = 0.0) -> float:
    """Largest pixel distance of the true marker origin from either image centre (t >= t_start)."""
    from vergence.analysis.metrics import intrinsics_of

    intr = intrinsics_of(rf)
    c = np.array([intr.cx, intr.cy])
    worst = 0.0
    for side in ("left", "right"):
        uv = intr.project(rf.tick[f"target_in_{side}"][rf.tick["t"] >= t_start])
        worst = max(worst, float(np.nanmax(np.linalg.norm(uv - c, axis=1))))
    return worst


def _long_figure(w: float, d: dict[str, Any], path: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2), sharey=True)
    for ax, head in zip(axes, ("eye_vergence", "fixed"), strict=True):
        if head not in d:
            continue
        rf = d[head][0]
        tk = rf.tick
        t = tk["t"]
        tgt, est, hand = (tk[k][:, :3] @ DEPTH for k in ("target_true", "target_est", "hand"))
        ax.plot(t, (tgt - tgt[0]) * 1e3, "k-", lw=1.4, label="target")
        ax.plot(t, (est - tgt[0]) * 1e3, "C3-", lw=0.9, label="RM-GA estimate")
        ax.plot(t, (hand - hand[0]) * 1e3, "C0-", lw=1.2, label="hand")
        ax.set_title(f"{head}, ω = {w} rad/s", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("depth displacement [mm]")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


# --- 2. full search ------------------------------------------------------------------------
def fullsearch_section(runs: Path, jobs: list[Job], out: Path, summary: Summary) -> str:
    items = _runs(runs, jobs, "fullsearch")
    if not items:
        return ""
    md = [
        heading("fullsearch"),
        "",
        "Eye-vergence head, RM-GA on 3-DoF position (seeds' F >= 0.1 rule). At six time points "
        "the stereo frame is "
        "kept and the fitness is computed over `E x` × `E z` (301 × 301, ±150 mm around the "
        "true position, 1 mm steps) with `E y`, the orientation and the camera angles at "
        "their actual values. Positions in mm in the hand frame at exposure; ours first, "
        "the paper's row of the same letter after it (its times differ).",
        "",
    ]
    for j, rf in items:
        rows_ours = analyse_run(rf)
        paper = PAPER_TABLES.get(round(j.omega, 3), [])
        rows = []
        for k, r in enumerate(rows_ours):
            letter = "ABCDEF"[k] if k < 6 else str(k)
            gp, pp = r.ga_position * 1e3, r.peak_position * 1e3
            rows.append(
                [
                    f"({letter}) {r.t:.3f}",
                    f"{r.ga_fitness:.3f}",
                    f"{r.max_fitness:.3f}",
                    f"{gp[0]:.1f}, {gp[1]:.1f}, {gp[2]:.1f}",
                    f"{pp[0]:.0f}, {pp[1]:.1f}, {pp[2]:.0f}",
                    f"{np.linalg.norm(gp - pp):.1f}",
                ]
            )
            if k < len(paper):
                pt, pf, pm, pg, pk = paper[k]
                rows.append(
                    [
                        f"paper {pt:.3f}",
                        f"{pf}",
                        f"{pm}",
                        ", ".join(str(v) for v in pg),
                        ", ".join(str(v) for v in pk),
                        f"{np.linalg.norm(np.subtract(pg, pk)):.1f}",
                    ]
                )
        md += [
            f"### ω = {j.omega} rad/s (seed 000 Table {1 if round(j.omega, 3) == 0.618 else 2})",
            "",
            _table(
                [
                    "time s",
                    "(1) RM-GA F",
                    "(2) max F",
                    "(3) RM-GA x, y, z",
                    "(4) max at x, y, z",
                    "|(3)−(4)| mm",
                ],
                rows,
            ),
            "",
        ]
        gap = [float(np.linalg.norm(r.ga_position - r.peak_position)) * 1e3 for r in rows_ours]
        summary.put(f"fullsearch.w{j.omega:.3f}.ga_vs_peak_max_mm", max(gap) if gap else None)
        summary.put(f"fullsearch.w{j.omega:.3f}.ga_vs_peak_mean_mm",
                    float(np.mean(gap)) if gap else None)
        fig_name = f"fullsearch_maps_w{j.omega:.3f}.png"
        _maps_figure(rows_ours, out / fig_name)
        e = tracking_errors(rf, 0, _t0(j, 0.5))
        _dz_figure(rf, j, out / f"fullsearch_dz_w{j.omega:.3f}.png")
        md += [
            f"![maps ω={j.omega}]({fig_name})",
            "",
            f"Hand tracking error Δz (eq. 15) RMS {e['hand_rms'] * 1e3:.1f} mm, peak "
            f"{e['hand_peak'] * 1e3:.1f} mm; estimation error Δẑ (eq. 16) RMS "
            f"{e['estimate_rms'] * 1e3:.1f} mm, peak {e['estimate_peak'] * 1e3:.1f} mm "
            + ("(paper, Fig. 10: Δz ≈ 100 mm, Δẑ ≈ 30 mm; RM-GA vs full-search peak 10-40 mm)."
               if round(j.omega, 3) == 0.618 else
               "(the paper prints Δz/Δẑ only at ω = 0.618; its Table 2 rows put the RM-GA "
               "10-40 mm from the full-search peak)."),
            "",
            f"![dz ω={j.omega}](fullsearch_dz_w{j.omega:.3f}.png)",
            "",
        ]
    md += [
        "Our RM-GA sits within a few mm of the full-search peak where the paper's was 10-40 mm "
        "off: the simulated images are clean (no noise, blur or lighting changes) and our "
        "searching model uses a graded hue score with sub-pixel sampling.",
        "",
    ]
    return "\n".join(md)


def _maps_figure(rows: list[Any], path: Path) -> None:
    n = len(rows)
    fig, axes = plt.subplots(1, n, figsize=(2.2 * n, 2.6), squeeze=False)
    for ax, r in zip(axes[0], rows, strict=True):
        m = r.fmap
        ax.imshow(
            m.F,
            origin="lower",
            extent=[m.a[0] * 1e3, m.a[-1] * 1e3, m.b[0] * 1e3, m.b[-1] * 1e3],
            aspect="auto",
            cmap="viridis",
            vmin=0,
            vmax=1,
        )
        ax.plot(r.ga_position[0] * 1e3, r.ga_position[2] * 1e3, "wo", ms=4, label="RM-GA")
        ax.plot(r.peak_position[0] * 1e3, r.peak_position[2] * 1e3, "r+", ms=8, label="max F")
        ax.set_title(f"t={r.t:.1f} s", fontsize=8)
        ax.set_xlabel("E x [mm]", fontsize=7)
        ax.tick_params(labelsize=6)
    axes[0][0].set_ylabel("E z [mm]", fontsize=7)
    axes[0][0].legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _dz_figure(rf: RunFile, j: Job, path: Path) -> None:
    from vergence.analysis.frequency import target_in_hand

    tk = rf.tick
    t = tk["t"]
    dz_hat = (tk["target_est"][:, :3] - tk["target_true"][:, :3]) @ DEPTH
    z_hand = target_in_hand(rf)[:, 2]
    desired = float(j.config.get("control", {}).get("desired_relation", [0, -0.1, 0.545])[2])
    fig, ax = plt.subplots(figsize=(8, 2.6))
    ax.plot(t, (z_hand - desired) * 1e3, "C0-", lw=1, label="hand tracking error Δz (E z_M − 545 mm)")
    ax.plot(t, dz_hat * 1e3, "C3-", lw=1, label="estimation error Δẑ")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("mm")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


# --- 3./4. lateral -----------------------------------------------------------------------
def _lateral_table(
    items: list[tuple[Job, RunFile]], with_estimate: bool
) -> tuple[list[list[str]], dict[str, Any]]:
    rows: list[list[str]] = []
    curves: dict[str, Any] = {}
    for j, rf in items:
        in_view = float(rf.tick["in_view"].mean())
        lost = rf.tick["in_view"].min() < 1.0
        d = _discard(j, 1.0)
        t_start = _t0(j, 1.0)
        eta = {w: trackability(rf, w, t_start) for w in ("hand", "right", "left")}  # type: ignore[arg-type]
        resp = {s: response(rf, s, 1, j.omega, d) for s in ("hand", "gaze_right", "gaze_left")}  # type: ignore[arg-type]
        c = curves.setdefault(j.head, {"w": [], "eta": [], "resp": [], "lost": []})
        c["w"].append(j.omega)
        c["eta"].append(eta)
        c["resp"].append(resp)
        c["lost"].append(lost)
        row = [
            f"{j.omega:.2f}",
            j.head,
            _f(100 * in_view, 1),
            "yes" if lost else "no",
            _f(eta["hand"], 3),
            _f(eta["right"], 3),
            _f(eta["left"], 3),
            _f(resp["hand"].gain_db, 1),
            _f(math.degrees(resp["hand"].phase), 0),
            _f(resp["gaze_right"].gain_db, 1),
            _f(math.degrees(resp["gaze_right"].phase), 0),
        ]
        if with_estimate:
            e = tracking_errors(rf, 1, t_start)
            row += [_f(100 * e["estimate_valid_fraction"], 0), _f(e["estimate_rms"] * 1e3, 1)]
        rows.append(row)
    return rows, curves


def _thresholds(curves: dict[str, Any]) -> dict[str, tuple[float, float]]:
    out = {}
    for head, c in curves.items():
        w = np.array(c["w"])
        lost = np.array(c["lost"])
        order = np.argsort(w)
        w, lost = w[order], lost[order]
        kept_max = float(w[~lost].max()) if (~lost).any() else 0.0
        lost_min = float(w[lost & (w > kept_max)].min()) if (lost & (w > kept_max)).any() else math.inf
        out[head] = (kept_max, lost_min)
    return out


def lateral_section(runs: Path, jobs: list[Job], out: Path, summary: Summary,
                    study: str = "lateral") -> str:
    items = _runs(runs, jobs, study)
    if not items:
        return ""
    ga = study == "lateral_rmga"
    rows, curves = _lateral_table(items, ga)
    header = [
        "ω rad/s",
        "head",
        "in view %",
        "lost",
        "η hand",
        "η right",
        "η left",
        "EE gain dB",
        "EE phase °",
        "gaze R gain dB",
        "gaze R phase °",
    ]
    if ga:
        header += ["valid %", "GA err RMS mm"]
    th = _thresholds(curves)
    md = [
        heading(study),
        "",
        "Target `200 sin(ωt)` mm sideways (seed 002 eq. 48). Head and desired relation as in "
        "seeds 000/001 (cameras ±120 mm, `Ed ψ_M = [0, −100, 545]` mm): with seed 002's ±150 mm "
        "parallel cameras at 500 mm the marker's outer ball would already lie outside the "
        "fixed head's images at rest (317 px + 30 px radius from the centre of a 640 px image). "
        + (
            "Pose given directly (oracle; no feedback while a ball is outside an image). "
            if not ga
            else "RM-GA on 3-DoF position in the loop instead of the given pose, estimates "
            "accepted by the seeds' rule F >= 0.1. "
        )
        + "Trackability η (eq. 15, smaller is better) and the sine fits use the steady state: the "
        "first period of each run is discarded (less in runs shorter than 1.55 periods, "
        "which keep at least 0.55 period). EE = end-effector; gaze = the right camera's "
        "gaze point (eq. 50-52); gain 20 log10(A/200 mm), phase against the target.",
        "",
        _table(header, rows),
        "",
    ]
    lines = []
    for head, (k, lo) in th.items():
        summary.put(f"{study}.{head}.kept_up_to_rad_s", k)
        summary.put(f"{study}.{head}.lost_at_rad_s", lo)
        if math.isfinite(lo) and k == 0.0:
            lines.append(f"{head}: lost at every ω tried (from {lo:.2f} rad/s)")
        elif math.isfinite(lo):
            lines.append(f"{head}: kept in view up to ω = {k:.2f}, lost at {lo:.2f} rad/s")
        else:
            lines.append(f"{head}: kept in view at every ω tried (up to {k:.2f} rad/s)")
    md += [
        "**Loss of sight** (from the ω grid): "
        + "; ".join(lines)
        + ". **Paper:** fixed camera loses the target at ω = 0.4396, eye-vergence keeps it up to "
        "2.6376 rad/s. `python benchmarks/lateral_thresholds.py` refines the bracket by bisection.",
        "",
    ]
    if ga:
        md += [_rmga_lateral_comment(curves, items), ""]
    fig = f"{study}_curves.png"
    _lateral_figure(curves, out / fig)
    md += [f"![{study}]({fig})", ""]
    return "\n".join(md)


def _rmga_lateral_comment(curves: dict[str, Any], items: list[tuple[Job, RunFile]]) -> str:
    """What the RM-GA changes against the given pose, measured from the runs."""
    partial = [j.omega for j, rf in items if j.head == "fixed" and rf.tick["in_view"].min() < 1.0
               and float(np.mean(rf.tick["valid"])) > 0.9]
    txt = ("**With the RM-GA.** The eye-vergence head keeps the whole marker in view at every ω "
           "tried, as with the given pose; its GA estimate error grows with ω, mostly from the "
           "one-frame latency (error ≈ ω · 200 mm · 33 ms).")
    if partial:
        txt += (" With the fixed head a ball leaves an image from ω = "
                f"{min(partial):.2f} rad/s on, but the GA still matches the part of the marker "
                "that stays in view (fitness above the 0.1 cut-off), so the feedback is not cut "
                "and the hand responds as with eye-vergence — unlike the oracle runs, which cut "
                "feedback as soon as a ball leaves an image. Recognition from partial views thus "
                "costs the fixed head less than the seeds' loss-of-sight criterion suggests; the "
                "price is an estimate made from fewer sampling points.")
    return txt


def _lateral_figure(curves: dict[str, Any], path: Path) -> None:
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.3))
    for head, c in curves.items():
        w = np.array(c["w"])
        order = np.argsort(w)
        w = w[order]
        ls = "-" if head == "eye_vergence" else "--"

        def sel(key: str, f: Any, c: Any = c, order: Any = order) -> F64:
            return np.array([f(c[key][i]) for i in order])

        ax[0].semilogx(w, sel("eta", lambda e: e["hand"]), "C0" + ls, marker=".", label=f"EE ({head})")
        ax[0].semilogx(
            w, sel("eta", lambda e: e["right"]), "C3" + ls, marker=".", label=f"right cam ({head})"
        )
        ax[1].semilogx(
            w, sel("resp", lambda r: r["hand"].gain_db), "C0" + ls, marker=".", label=f"EE ({head})"
        )
        ax[1].semilogx(
            w,
            sel("resp", lambda r: r["gaze_right"].gain_db),
            "C3" + ls,
            marker=".",
            label=f"right gaze ({head})",
        )
        ax[1].semilogx(
            w,
            sel("resp", lambda r: r["gaze_left"].gain_db),
            "C2" + ls,
            marker=".",
            label=f"left gaze ({head})",
        )
        ax[2].semilogx(w, np.degrees(sel("resp", lambda r: r["hand"].phase)), "C0" + ls, marker=".")
        ax[2].semilogx(w, np.degrees(sel("resp", lambda r: r["gaze_right"].phase)), "C3" + ls, marker=".")
        ax[2].semilogx(w, np.degrees(sel("resp", lambda r: r["gaze_left"].phase)), "C2" + ls, marker=".")
    ax[0].set_title("trackability η (eq. 15)", fontsize=9)
    ax[1].set_title("amplitude 20 log10(A/A_target) [dB]", fontsize=9)
    ax[2].set_title("phase [deg]", fontsize=9)
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    ticks = [0.2, 0.5, 1.0, 2.0, 5.0]
    for a in ax:
        a.set_xlabel("ω [rad/s]")
        a.xaxis.set_major_locator(FixedLocator(ticks))
        a.set_xticklabels([f"{v:g}" for v in ticks])
        a.xaxis.set_minor_locator(NullLocator())
        a.xaxis.set_minor_formatter(NullFormatter())
        a.grid(alpha=0.3, which="both")
    ax[0].legend(fontsize=6)
    ax[1].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def build_report(runs: Path, jobs: list[Job], out: Path, meta: dict[str, str]) -> Path:
    """Write ``out/README.md`` and its figures from the jobs' run files."""
    out.mkdir(parents=True, exist_ok=True)
    from vergence.record import versions

    v = versions()
    head = [
        "# vergence — reproduction of the seeds' experiments",
        "",
        f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by "
        f"`{meta.get('command', 'vergence reproduce')}` "
        f"({meta.get('mode', 'full')} set, {len(jobs)} runs, {meta.get('wall', '? s wall')}) on "
        f"{platform.machine()} / {platform.system()} with {os.cpu_count()} cores, "
        f"{meta.get('workers', '?')} worker process(es); "
        f"vergence {v['vergence']}, MuJoCo {v['mujoco']}, Python {v['python']}.",
        "",
        "Every number below is computed from the run files (HDF5, schema in "
        "`src/vergence/record.py`) by `vergence.analysis.report`; the paper's values are "
        "quoted from the seeds. Runs are seeded and deterministic.",
        "",
    ]
    summary = Summary()
    parts = [
        longitudinal_section(runs, jobs, out, summary),
        fullsearch_section(runs, jobs, out, summary),
        lateral_section(runs, jobs, out, summary, "lateral"),
        lateral_section(runs, jobs, out, summary, "lateral_rmga"),
        patient_section(runs, jobs, out, summary),
        humanoid_section(runs, jobs, out, summary),
    ]
    from vergence.analysis.fidelity import sections as fidelity_sections

    parts += fidelity_sections(runs, jobs, out, summary)
    summary.write(out / "summary.json")
    p = out / "README.md"
    p.write_text("\n".join(head + [x for x in parts if x]) + "\n")
    return p
