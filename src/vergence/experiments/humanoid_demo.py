"""``vergence demo --system humanoid``: one stacking run with figures and images.

Writes into the demo folder: ``run.h5`` (the run file, with stereo snapshots every few seconds),
``humanoid_profile.png`` (the EKF's gripper error against the truth, the gripper's height with
the task's phases, the head's pan/tilt, the grasp width, the stereo scales the EKF estimates
against the drawn truth), ``humanoid_sequence.png`` (left-camera
snapshots with the estimated gripper model drawn over them, like seed 004's Figs. 4 and 6) and
``humanoid_final.png`` (an outside view of the scene at the end).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.config import config_from_dict
from vergence.experiments.humanoid import judge
from vergence.record import RunFile
from vergence.runner import ClosedLoop
from vergence.spatial import inv_T, make_T, quat_to_R, transform_points

F64 = NDArray[np.float64]
DPI = 80
SNAP_EVERY = 4.0


def demo_config(duration: float, seed: int, miscalibrated: bool) -> Any:
    return config_from_dict(
        {
            "name": "humanoid demo",
            "system": "humanoid",
            "run": {"duration": duration, "frame_rate": 25.0, "seed": seed},
            "humanoid": {"task": "stack", "miscalibrated": miscalibrated},
            "record": {
                "every": 10,
                "save_frames": True,
                "snapshots": [float(t) for t in np.arange(0.2, duration, SNAP_EVERY)],
            },
        },
        "demo",
    )


def run_demo(
    outdir: Path, duration: float = 60.0, seed: int = 0, miscalibrated: bool = True
) -> dict[str, Any]:
    """Run the demo into ``outdir``; returns the figures (and the outcome) for the summary."""
    cfg = demo_config(duration, seed, miscalibrated)
    loop = ClosedLoop(cfg)
    try:
        tap = _ScaleTap()
        res = loop.run(outdir / "run.h5", taps=[tap])
        sy = loop.system
        _final_view(sy.world, outdir / "humanoid_final.png")
        led_G = sy.tracker.model.points(0.0)  # type: ignore[attr-defined]
    finally:
        loop.close()
    rf = RunFile(outdir / "run.h5")
    stacked, why = judge(res.outcome, duration)
    err = _profile(rf, res.outcome, outdir / "humanoid_profile.png", tap.rows)
    _sequence(rf, np.asarray(led_G), outdir / "humanoid_sequence.png", tap.rows, cfg.humanoid.baseline)
    return {
        "stacked": stacked,
        "reason": why,
        "sim_s": res.timing.sim,
        "wall_s": res.timing.wall,
        "est_err_rms_mm": err,
        "outcome": res.outcome,
        "frames": res.frames,
    }


def _final_view(world: Any, path: Path) -> None:
    r = mujoco.Renderer(world.model, 480, 640)
    try:
        cam = mujoco.MjvCamera()
        cam.lookat[:] = (0.36, -0.06, 0.08)
        cam.distance, cam.azimuth, cam.elevation = 0.95, 160.0, -30.0
        r.update_scene(world.data, camera=cam)
        img = r.render()
    finally:
        r.close()
    plt.imsave(path, img)


def _phases(outcome: dict[str, Any]) -> list[tuple[float, str]]:
    out = []
    for s in outcome.get("log", []):
        if "->" in s and s.startswith("t="):
            t = float(s[2 : s.index(" s:")])
            out.append((t, s.split("->")[-1].strip()))
    return out


def _scales(ax: Any, scales: list[tuple[float, F64]], outcome: dict[str, Any]) -> None:
    """The EKF's stereo scales over time against the drawn truth (dashed)."""
    true = outcome.get("stereo_scale_true", [1.0, 1.0])
    if scales:
        ts = np.array([s[0] for s in scales])
        cs = np.array([s[1] for s in scales])
        for k, (name, col) in enumerate((("across c_l", "C0"), ("depth c_d", "C1"))):
            ax.plot(ts, cs[:, k], color=col, lw=1, label=f"{name} (estimate)")
            ax.axhline(true[k], color=col, ls="--", lw=0.8)
        ax.legend(loc="upper right", fontsize=8)
    ax.set_ylabel("stereo scale")
    ax.set_title("stereo self-calibration: measured over true scale (dashed: the drawn truth)", fontsize=9)


class _ScaleTap:
    """Keeps the tracker's stereo scales of every valid frame (for the profile)."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, F64]] = []

    def start(self, system: Any) -> None:
        """Nothing to set up."""

    def frame(self, ev: Any) -> None:
        sc = getattr(ev.estimate, "stereo_scale", None)
        if ev.estimate.valid and sc is not None:
            self.rows.append((float(ev.t), np.asarray(sc, dtype=np.float64)))

    def close(self, reason: str) -> None:
        """Nothing to release."""


def _profile(rf: RunFile, outcome: dict[str, Any], path: Path, scales: list[tuple[float, F64]]) -> float:
    tk = rf.tick
    t = tk["t"]
    est, true = tk["target_est"], tk["target_true"]
    ok = np.isfinite(est[:, 0])
    e = np.full(len(t), np.nan)
    e[ok] = np.linalg.norm(est[ok, :3] - true[ok, :3], axis=1) * 1e3
    fig, ax = plt.subplots(5, 1, figsize=(8, 9.5), sharex=True)
    ax[0].plot(t, e, lw=1)
    ax[0].set_ylabel("EKF error (mm)")
    ax[0].set_yscale("log")
    ax[0].set_title("gripper position, EKF estimate against the truth (absolute; until the stereo scales\n"
                    "have converged it carries the camera model's scale error)", fontsize=9)
    ax[1].plot(t, true[:, 2] * 1e3, lw=1, label="truth")
    ax[1].plot(t, est[:, 2] * 1e3, lw=1, ls="--", label="estimate")
    ax[1].set_ylabel("gripper height (mm)")
    ax[1].legend(loc="upper right", fontsize=8)
    for tp, name in _phases(outcome):
        for a in ax:
            a.axvline(tp, color="0.8", lw=0.6)
        ax[1].text(tp, ax[1].get_ylim()[1], name, rotation=90, va="top", fontsize=7)
    head = rf.joint_columns("q", "head")
    ax[2].plot(t, head[:, 0], label="pan α")
    ax[2].plot(t, head[:, 1], label="tilt β")
    ax[2].set_ylabel("head (rad)")
    ax[2].legend(loc="upper right", fontsize=8)
    grip = rf.joint_columns("q", "gripper")[:, 0]
    ax[3].plot(t, (0.070 - 2 * grip) * 1e3)
    ax[3].set_ylabel("grasp width ε (mm)")
    _scales(ax[4], scales, outcome)
    ax[4].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return float(np.sqrt(np.nanmean(e**2))) if ok.any() else float("nan")


def _sequence(
    rf: RunFile, led_G: F64, path: Path, scales: list[tuple[float, F64]] | None = None, baseline: float = 0.1
) -> None:
    """Left-camera snapshots with the EKF's gripper model drawn where the cameras' *model* sees
    it: the metric estimate squashed by the stereo scales of that moment (the module docstring
    of :mod:`vergence.vision.ekf`), then projected by the model's camera."""
    ts = np.array([s[0] for s in scales]) if scales else np.zeros(0)
    snaps = sorted(
        (k for k in rf.images if k.startswith("snap") and k.endswith("_left")), key=lambda k: int(k[4:-5])
    )
    if "last_left" in rf.images:
        snaps.append("last_left")
    if not snaps:
        return
    n = len(snaps)
    cols = min(4, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    for a in axes.ravel():
        a.axis("off")
    for a, k in zip(axes.ravel(), snaps, strict=False):
        img = rf.images[k]
        at = rf.image_attrs[k]
        a.imshow(img)
        a.set_title(f"t = {float(at['t']):.1f} s", fontsize=9)
        est = np.asarray(at["est"], dtype=np.float64)
        if np.isfinite(est).all():
            T_wg = make_T(quat_to_R(est[3:]), est[:3])
            T_cw = inv_T(np.asarray(at["T_world_cam"], dtype=np.float64))
            K = np.asarray(at["K"], dtype=np.float64)
            pts = transform_points(T_cw @ T_wg, np.vstack([led_G, [[0.0, 0.0, 0.0]]]))
            if scales:
                c = scales[int(np.argmin(np.abs(ts - float(at["t"]))))][1]
                mid = pts - np.array([baseline / 2, 0.0, 0.0])  # about the cameras' midpoint
                pts = mid * np.array([c[0], c[0], c[1]]) + np.array([baseline / 2, 0.0, 0.0])
            uv = (K @ (pts / pts[:, 2:3]).T).T[:, :2]
            a.plot(uv[:-1, 0], uv[:-1, 1], "o", mfc="none", mec="cyan", ms=6, mew=1)
            a.plot(uv[-1, 0], uv[-1, 1], "+", color="cyan", ms=8)
    fig.suptitle("left camera; cyan: the EKF's gripper model (LEDs, + grasp centre)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def outcome_json(d: dict[str, Any]) -> str:
    return json.dumps(d, indent=1, default=str)
