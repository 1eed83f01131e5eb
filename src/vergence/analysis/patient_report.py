"""The patient robot's report section (seed 003 Figs. 12-20) with the paper's statements
beside ours, and its ``summary.json`` keys (``patient.*``)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from vergence.analysis.summary import Summary
from vergence.experiments.execute import job_path
from vergence.experiments.patient import (
    LOCK_S,
    MATCH_MM,
    GazeSeries,
    gaze_series,
    stops_matching,
    valid_but_off,
)
from vergence.experiments.studies import Job, heading
from vergence.record import RunFile

DPI = 80
CUT = 0.1  # control.fitness_threshold's default: below it the feedback is cut
#: seed 003 Sect. 6.2: the side-to-side control error "only up to about 60 [mm]"
PAPER_GAZE_PEAK_MM = 60.0


def _f(x: float | None, nd: int = 1) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def figure_rotating(s: GazeSeries, title: str, path: Path) -> None:
    """Figs. 12-14 / 15-17: y and z of the face and of the gazing point, and the fitness."""
    fig, ax = plt.subplots(3, 1, figsize=(7, 6.4), sharex=True)
    for k, (i, lab) in enumerate(((1, "y"), (2, "z"))):
        ax[k].plot(s.t, s.face[:, i] * 1e3, "k-", lw=1.2, label="face (truth)")
        ax[k].plot(s.t, s.gaze[:, i] * 1e3, "C3--", lw=1.0, label="gazing point")
        ax[k].set_ylabel(f"{lab} [mm] (world)")
        ax[k].legend(fontsize=7, loc="upper right")
        ax[k].grid(alpha=0.3)
    ax[2].plot(s.frame_t, s.fitness, "C0-", lw=0.9, label="fitness F (eq. 18)")
    ax[2].axhline(CUT, color="C3", ls=":", lw=1, label=f"feedback cut {CUT}")
    ax[2].set_ylim(0, max(0.5, float(s.fitness.max()) * 1.1))
    ax[2].set_ylabel("fitness")
    ax[2].set_xlabel("t [s]")
    ax[2].legend(fontsize=7, loc="lower right")
    ax[2].grid(alpha=0.3)
    ax[0].set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def figure_side(s: GazeSeries, path: Path) -> None:
    """Figs. 18-20: the control error (gazing point − face, lateral and vertical) and the
    fitness of the side-to-side person."""
    fig, ax = plt.subplots(3, 1, figsize=(7, 6.4), sharex=True)
    d = (s.gaze - s.face) * 1e3
    ax[0].plot(s.t, d[:, 1], "C3-", lw=1.0, label="lateral (world y)")
    ax[0].plot(s.t, d[:, 2], "C2-", lw=1.0, label="vertical (world z)")
    ax[0].plot(s.t, s.error_mm, "k-", lw=0.8, alpha=0.6, label="|error|")
    ax[0].axhspan(-PAPER_GAZE_PEAK_MM, PAPER_GAZE_PEAK_MM, color="0.9", zorder=0,
                  label=f"paper: up to ~{PAPER_GAZE_PEAK_MM:g} mm")
    ax[0].set_ylabel("control error [mm]")
    ax[0].legend(fontsize=7, loc="upper right", ncol=2)
    ax[0].grid(alpha=0.3)
    ax[1].plot(s.t, s.face[:, 1] * 1e3, "k-", lw=1.2, label="face y (truth)")
    ax[1].plot(s.t, s.gaze[:, 1] * 1e3, "C3--", lw=1.0, label="gazing point y")
    ax[1].set_ylabel("y [mm] (world)")
    ax[1].legend(fontsize=7, loc="upper right")
    ax[1].grid(alpha=0.3)
    ax[2].plot(s.frame_t, s.fitness, "C0-", lw=0.9, label="fitness F (eq. 18)")
    ax[2].axhline(CUT, color="C3", ls=":", lw=1, label=f"feedback cut {CUT}")
    ax[2].set_ylim(0, max(0.5, float(s.fitness.max()) * 1.1))
    ax[2].set_ylabel("fitness")
    ax[2].set_xlabel("t [s]")
    ax[2].legend(fontsize=7, loc="lower right")
    ax[2].grid(alpha=0.3)
    ax[0].set_title("Side-to-side person (0.5 m and back), face tracker in the loop", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def figure_turn(rf: RunFile, start: float, rate: float, turn_max: float, path: Path) -> None:
    import numpy as np

    fr = rf.frame
    keep = fr["t"] <= start + turn_max / rate  # while turning (then it holds its last angle)
    fr = {k: v[keep] for k, v in fr.items()}
    ang = np.degrees(np.clip((fr["t"] - start) * rate, 0.0, None))
    err = np.linalg.norm(fr["est"][:, :3] - fr["true"][:, :3], axis=1) * 1e3
    fig, ax = plt.subplots(2, 1, figsize=(7, 4.6), sharex=True)
    ax[0].plot(ang, fr["fitness"], "C0.-", lw=0.8, ms=3, label="fitness")
    inv = fr["valid"] < 0.5
    ax[0].plot(ang[inv], fr["fitness"][inv], "rx", ms=4, label="invalid")
    ax[0].set_ylabel("fitness")
    ax[0].legend(fontsize=7)
    ax[0].grid(alpha=0.3)
    ax[1].plot(ang, err, "k.-", lw=0.8, ms=3)
    ax[1].axhline(MATCH_MM, color="C3", ls=":", label=f"{MATCH_MM:.0f} mm")
    ax[1].set_yscale("log")
    ax[1].set_ylabel("estimate error [mm]")
    ax[1].set_xlabel("face turned about its vertical axis [deg]")
    ax[1].legend(fontsize=7)
    ax[1].grid(alpha=0.3)
    ax[0].set_title("Turning face: where the face model stops matching", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def patient_section(runs: Path, jobs: list[Job], out: Path, summary: Summary) -> str:
    """The patient study's section: rotating face (T = 30, 40 s), side-to-side person,
    turning face."""
    mine = {j.key: j for j in jobs if j.study == "patient"}
    if not mine:
        return ""
    lines = [
        heading("patient"),
        "",
        "The patient robot (4-DoF body, 3-DoF eye-vergence head, cameras 35 mm either side of "
        "the head centre; `assets/patient.xml`, Table 1) gazes at a textured head (the face of "
        "scikit-image's astronaut photo on a head-shaped cap) 0.9 m ahead, with the face "
        "tracker (brightness surface/stripe model, eq. 18, on the RM-GA) in the loop. The "
        "gazing point is the image centre (Fig. 10): where each camera's optical axis meets "
        "the plane through the face normal to the head's view axis, averaged over both "
        f"cameras; errors are measured after the first {LOCK_S} s (locking on). Clamps: "
        "joint commands the safety layer had to limit (position, speed, torque).",
        "",
        "| run | T [s] | duration [s] | gaze error RMS [mm] | peak [mm] | fitness mean | "
        "fitness min | valid frames | clamps |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    figs: list[str] = []
    for key, label, T in (
        ("patient_rot_T30", "rotating", 30),
        ("patient_rot_T40", "rotating", 40),
        ("patient_side", "side to side", None),
    ):
        j = mine.get(key)
        if j is None:
            continue
        s = gaze_series(RunFile(job_path(runs, j)))
        sc = s.frames_scored
        fit_mean, fit_min = float(s.fitness[sc].mean()), float(s.fitness[sc].min())
        valid = float(s.valid[sc].mean())
        lines.append(
            f"| {label} | {T or '–'} | {j.config['run']['duration']} | {_f(s.rms_mm)} | "
            f"{_f(s.peak_mm)} | {_f(fit_mean, 3)} | {_f(fit_min, 3)} | "
            f"{100 * valid:.0f} % | {s.clamps} |"
        )
        part = f"patient.rotating.T{T}" if T else "patient.side_to_side"
        summary.put(f"{part}.gaze_error_rms_mm", s.rms_mm)
        summary.put(f"{part}.gaze_error_peak_mm", s.peak_mm)
        summary.put(f"{part}.fitness_mean", fit_mean)
        summary.put(f"{part}.fitness_min", fit_min)
        summary.put(f"{part}.valid_fraction", valid)
        summary.put(f"{part}.clamps", s.clamps)
        png = f"patient_{key.removeprefix('patient_')}.png"
        if T:
            figure_rotating(
                s,
                f"Rotating face, T = {T} s (cf. seed 003 Figs. {'12-14' if T == 30 else '15-17'})",
                out / png,
            )
        else:
            figure_side(s, out / png)
        figs += ["", f"![{key}]({png})"]
    lines += figs
    lines += [
        "",
        "Seed 003 on these experiments, and ours beside it:",
        "",
        "| seed 003 says | we measure |",
        "|---|---|",
        '| Sect. 6.1: "gazing point is attenuated sometime, however, Fig. 14 and Fig. 17 '
        'show high fitness value. Therefore, patient robot can track the rotating model." | '
        "the rows above: the gazing point follows the circle with the error in the table, the "
        "fitness stays above the cut (its minimum in the table) |",
        '| Sect. 6.2: "control error is only up to about 60 [mm], so that patient robot can '
        'follow real human face" | side to side: the peak in the table (target: ≤ 60 mm peak, '
        "≤ 30 mm RMS) |",
        '| Sect. 6.2: "There are two points fitness value increase greatly in Fig. 20 ... the '
        'face was slowed down because these points are changing human move direction" | our '
        "fitness does not jump where the person turns back: a rendered face has no motion "
        "blur, so a slower face is not a sharper one here |",
    ]
    jt = mine.get("patient_turn")
    if jt is not None:
        rf = RunFile(job_path(runs, jt))
        p = jt.config["patient"]
        start = float(p.get("start", 1.0))
        angle, reached = stops_matching(rf, start, float(p["turn_rate"]), float(p["turn_max"]))
        summary.put("patient.turning.stops_matching_deg", angle)
        n_off, n_after = valid_but_off(rf, start)
        summary.put("patient.turning.valid_but_off_frames", n_off)
        summary.put("patient.turning.max_angle_deg", reached)
        figure_turn(rf, start, float(p["turn_rate"]), float(p["turn_max"]), out / "patient_turn.png")
        lines += [
            "",
            f"Turning face (not in the seed): the face turns about its vertical axis at "
            f"{p['turn_rate']} rad/s up to {reached:.0f}°. The face model (a frontal skin "
            "ellipse and its stripe, searched in position and yaw within ±0.5 in ε ≈ ±60°) "
            f"matches — valid and within {MATCH_MM:.0f} mm of the face centre — up to "
            + (
                f"**{angle:.0f}°**; at that angle the estimate is first invalid or off."
                if angle is not None
                else "the largest angle reached."
            )
            + " Beyond it the frontal ellipse no longer fits a face seen that obliquely (the "
            "search window's yaw edge is ±60°; a wider window lets the GA settle on an "
            "edge-on ellipse at 90°). Not all of what follows is flagged: "
            f"{n_off} of the {n_after} frames of the turn were judged valid while more than "
            f"{MATCH_MM:.0f} mm off (the model matched the side of the head); the evidence "
            "(contrast in each image) does not tell a face seen at 70° from its cheek and hair.",
            "",
            "![patient_turn](patient_turn.png)",
            "",
        ]
    return "\n".join(lines)


def camera_figure(rf: RunFile, path: Path, which: str = "last") -> Path | None:
    """Both cameras' images of frame ``which`` ("first"/"last") with the face model's surface
    (S_in, green) and stripe (S_out, red) projected at the estimate, the true face centre (+)
    and the image centre (the gazing point, x)."""
    import numpy as np

    from vergence.spatial import inv_T, quat_to_R, transform_points
    from vergence.systems.patient import face_shape

    names = [f"{which}_left", f"{which}_right"]
    if not all(n in rf.images for n in names):
        return None
    shape = face_shape()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for a, n in zip(ax, names, strict=True):
        img, at = rf.images[n], rf.image_attrs[n]
        a.imshow(img)
        K, T_cw = np.asarray(at["K"]), inv_T(np.asarray(at["T_world_cam"]))

        def proj(p_w: np.ndarray, K: np.ndarray = K, T_cw: np.ndarray = T_cw) -> np.ndarray:
            pc = transform_points(T_cw, p_w)
            uv = (K @ (pc / pc[:, 2:3]).T).T
            return np.asarray(uv[:, :2])

        est = np.asarray(at["est"])
        if np.isfinite(est).all():
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = quat_to_R(est[3:]), est[:3]
            for pts, c in ((shape.surface(), "lime"), (shape.stripe_points_m(), "red")):
                uv = proj(transform_points(T, pts))
                a.plot(uv[:, 0], uv[:, 1], ".", color=c, ms=2.5)
        tr = np.asarray(at["true"])
        uv = proj(tr[None, :3])
        a.plot(uv[0, 0], uv[0, 1], "c+", ms=10, mew=1.5)
        a.plot(K[0, 2], K[1, 2], "yx", ms=9, mew=1.5)
        a.set_title(
            f"{n.split('_')[1]} camera, t = {float(at['t']):.2f} s, F = {float(at['fitness']):.2f}",
            fontsize=8,
        )
        a.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def demo_figures(run_path: Path, outdir: Path) -> list[str]:
    """The patient demo's figures and figures of merit (``vergence demo --system patient``)."""
    rf = RunFile(run_path)
    s = gaze_series(rf)
    sc = s.frames_scored
    p1 = outdir / "patient_side.png"
    figure_side(s, p1)
    p2 = camera_figure(rf, outdir / "cameras.png")
    return [
        f"gaze error (image centre vs face centre) after {LOCK_S} s: RMS {s.rms_mm:.1f} mm, "
        f"peak {s.peak_mm:.1f} mm (seed 003: up to about 60 mm)",
        f"fitness: mean {float(s.fitness[sc].mean()):.3f}, min {float(s.fitness[sc].min()):.3f} "
        f"(feedback cut {CUT}); valid frames {100 * float(s.valid[sc].mean()):.0f} %",
        f"figures: {p1}" + (f"\n         {p2}" if p2 is not None else ""),
    ]
