"""The humanoid's experiments (seed 004 Sect. 4): the screw trajectory and the stacking trials.

* :func:`screw`: the gripper driven along and about its z axis (45 mm/s, 0.35 rad/s, 7 s) while
  the EKF tracks it with active vision. Scored two ways: against the simulation's truth (RMS
  position and orientation error of the estimate in B), and the seed's way (a least-squares
  line through each ramping pose component, its standard error: "about 2 mm and 0.04 radian").
* :func:`stack_trial` / :func:`stack_trials`: blue on green, yellow on top, from a large
  initial pose error, with a random layout and a random mis-calibration per seed; the EKF loop
  or the open-loop "look once, then move" baseline on the same seeds; each failure's reason
  from the controller and the truth (:class:`~vergence.systems.humanoid.HumanoidScene`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vergence.config import RunConfig, config_from_dict
from vergence.runner import ClosedLoop
from vergence.spatial import inv_T, quat_to_R, rotation_angle
from vergence.taps import FrameEvent
from vergence.vision.ekf import euler_from_R
from vergence.vision.gripper_tracker import GripperEstimate

F64 = NDArray[np.float64]


def humanoid_config(
    task: str,
    seed: int = 0,
    loop: str = "ekf",
    miscalibrated: bool = False,
    duration: float | None = None,
    **humanoid: Any,
) -> RunConfig:
    """A run of the humanoid (25 Hz frames, as the seed's PAL cameras). The screw (Fig. 5, a
    tracking experiment) runs the seed's EKF unless ``self_calibrate`` is given: in its 7 s the
    LEDs it shows fix the depth scale to only about 1 % (5 mm at 0.5 m of absolute depth)."""
    dur = duration if duration is not None else {"screw": 12.0, "stack": 90.0, "hold": 3.0}[task]
    return config_from_dict(
        {
            "name": f"humanoid-{task}-{loop}-{seed}",
            "system": "humanoid",
            "run": {"duration": dur, "frame_rate": 25.0, "seed": seed},
            "humanoid": {"task": task, "loop": loop, "miscalibrated": miscalibrated, **humanoid},
        },
        "humanoid",
    )


def linear_fit_se(t: F64, y: F64) -> float:
    """Standard error of a least-squares line through ``y(t)``: sqrt(Σ r² / (n − 2))."""
    A = np.column_stack([t, np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ coef
    return float(np.sqrt(np.sum(r * r) / max(len(t) - 2, 1)))


class _FrameLog:
    """A loop tap keeping each frame's estimate (in B) and the truth (in B)."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.est: list[F64] = []
        self.true: list[F64] = []
        self.valid: list[bool] = []
        self.T_BW = np.eye(4)

    def start(self, system: Any) -> None:
        self.T_BW = inv_T(system.extra["nominal"].site_pose("head_base"))

    def frame(self, ev: FrameEvent) -> None:
        e = ev.estimate
        self.t.append(ev.t)
        self.valid.append(bool(e.valid))
        self.est.append(e.T_ref_target if e.valid else np.full((4, 4), np.nan))
        self.true.append(self.T_BW @ ev.truth)

    def close(self, reason: str) -> None:
        """Nothing to release."""


@dataclass
class ScrewResult:
    """The screw trajectory's figures (see :func:`screw`)."""

    pos_rms_mm: float
    ori_rms_rad: float
    fit_se_pos_mm: float
    fit_se_ang_rad: float
    truth_fit_se_pos_mm: float
    truth_fit_se_ang_rad: float
    frames: int
    valid_frames: int
    miscalibrated: bool
    t: F64 = field(repr=False)
    est_rho: F64 = field(repr=False)
    true_rho: F64 = field(repr=False)
    pos_err_mm: F64 = field(repr=False)

    def figures(self) -> dict[str, float | int | bool]:
        return {k: v for k, v in asdict(self).items() if not isinstance(v, np.ndarray)}


def _rho(T: F64) -> F64:
    return np.concatenate([T[:3, 3], euler_from_R(T[:3, :3])])


def screw(
    seed: int = 0, miscalibrated: bool = False, out: str | None = None, self_calibrate: bool = False
) -> ScrewResult:
    """Run the screw task and score the EKF's gripper pose over the 7 s screw.

    Truth: the true gripper frame in B. The seed's figure: lines through the ramping
    components (X along the travel, θ the Euler angle the rotation about z_G turns, eq. 10),
    their standard errors, computed on the estimate and, for reference, on the truth itself
    (the servo's own departure from a perfect screw).
    """
    cfg = humanoid_config("screw", seed, miscalibrated=miscalibrated, self_calibrate=self_calibrate)
    loop = ClosedLoop(cfg)
    log = _FrameLog()
    try:
        res = loop.run(out, taps=[log])
    finally:
        loop.close()
    win = res.outcome.get("screw_window")
    if win is None:
        raise RuntimeError(f"the screw did not start: {res.outcome.get('log')}")
    return screw_figures(
        np.array(log.t), log.est, log.true, np.array(log.valid), (win[0], win[1]), miscalibrated
    )


def screw_figures(
    t: F64,
    est_B: Sequence[F64],
    true_B: Sequence[F64],
    valid: NDArray[np.bool_],
    window: tuple[float, float],
    miscalibrated: bool = False,
) -> ScrewResult:
    """Score a screw from per-frame gripper poses in B (estimate, truth) inside ``window``."""
    sel = (t >= window[0]) & (t <= window[1])
    ok = valid & sel
    est = [est_B[int(i)] for i in np.flatnonzero(ok)]
    true = [true_B[int(i)] for i in np.flatnonzero(ok)]
    tv = t[ok]
    pe = np.array([np.linalg.norm(a[:3, 3] - b[:3, 3]) for a, b in zip(est, true, strict=True)])
    oe = np.array([rotation_angle(a[:3, :3], b[:3, :3]) for a, b in zip(est, true, strict=True)])
    er = np.array([_rho(a) for a in est]).reshape(-1, 6)
    tr = np.array([_rho(b) for b in true]).reshape(-1, 6)
    if len(tv) < 3:
        nan = float("nan")
        return ScrewResult(
            nan, nan, nan, nan, nan, nan, int(sel.sum()), int(ok.sum()), miscalibrated, tv, er, tr, pe * 1e3
        )
    # the ramping components: X (travel along z_G = -x_B) and θ (the turn about z_G)
    return ScrewResult(
        pos_rms_mm=float(np.sqrt(np.mean(pe**2)) * 1e3),
        ori_rms_rad=float(np.sqrt(np.mean(oe**2))),
        fit_se_pos_mm=linear_fit_se(tv, er[:, 0]) * 1e3,
        fit_se_ang_rad=linear_fit_se(tv, er[:, 4]),
        truth_fit_se_pos_mm=linear_fit_se(tv, tr[:, 0]) * 1e3,
        truth_fit_se_ang_rad=linear_fit_se(tv, tr[:, 4]),
        frames=int(sel.sum()),
        valid_frames=int(ok.sum()),
        miscalibrated=miscalibrated,
        t=tv,
        est_rho=er,
        true_rho=tr,
        pos_err_mm=pe * 1e3,
    )


def judge(outcome: dict[str, Any], duration: float) -> tuple[bool, str]:
    """A stacking run's verdict from its outcome: stacked by the truth with the controller
    finished and nothing driven into anything; else the reasons."""
    problems = list(outcome.get("problems", []))
    if outcome.get("failure"):
        problems.insert(0, str(outcome["failure"]))
    elif not outcome.get("controller_done"):
        problems.insert(0, f"not finished in {duration:.0f} s (phase {outcome.get('phase')})")
    return bool(outcome.get("stacked")) and not problems, "; ".join(problems)


@dataclass
class StackTrial:
    """One stacking run: success by the truth, and why not."""

    seed: int
    loop: str
    stacked: bool
    reason: str
    sim_s: float
    wall_s: float
    miscalibration: str
    layout: dict[str, Any]
    max_penetration_mm: float
    min_gripper_z_mm: float
    offsets_mm: list[float]
    """Truth at the end: blue's axis off green's, yellow's off blue's (mm)."""
    clamps: int
    log: list[str]
    events: list[str]
    stereo_scale: list[float] = field(default_factory=lambda: [1.0, 1.0])
    """The EKF's stereo scales at the end (measured over true: across, in depth)."""
    stereo_scale_true: list[float] = field(default_factory=lambda: [1.0, 1.0])
    """What they should be (from the drawn mis-calibration)."""


def stack_trial(
    seed: int, loop: str = "ekf", miscalibrated: bool = True, out: str | None = None
) -> StackTrial:
    """One stacking run (layout and mis-calibration drawn from ``seed``)."""
    cfg = humanoid_config("stack", seed, loop=loop, miscalibrated=miscalibrated)
    t0 = time.perf_counter()
    cl = ClosedLoop(cfg)
    try:
        res = cl.run(out)
    finally:
        cl.close()
    o = res.outcome
    stacked, reason = judge(o, cfg.run.duration)
    cl_counts = res.clamps
    n_clamps = int(np.sum(cl_counts["speed"]) + np.sum(cl_counts["position"]) + np.sum(cl_counts["torque"]))
    return StackTrial(
        seed=seed,
        loop=loop,
        stacked=stacked,
        reason=reason,
        sim_s=float(res.timing.sim),
        wall_s=time.perf_counter() - t0,
        miscalibration=str(o.get("miscalibration", "")),
        layout=dict(o.get("layout", {})),
        max_penetration_mm=float(max(o.get("max_penetration_mm", {"-": 0.0}).values())),
        min_gripper_z_mm=float(o.get("min_gripper_z_mm", np.nan)),
        offsets_mm=[
            float(o.get(k, {}).get("offset_mm", np.nan)) for k in ("blue_on_green", "yellow_on_blue")
        ],
        clamps=n_clamps,
        log=list(o.get("log", [])),
        events=list(o.get("events", [])),
        stereo_scale=[float(v) for v in o.get("stereo_scale", [1.0, 1.0])],
        stereo_scale_true=[float(v) for v in o.get("stereo_scale_true", [1.0, 1.0])],
    )


def _trial(args: tuple[int, str, bool]) -> StackTrial:
    os.environ.setdefault("MUJOCO_GL", "egl")
    return stack_trial(*args)


def stack_trials(
    seeds: Sequence[int],
    loops: Sequence[str] = ("ekf", "open_loop"),
    miscalibrated: bool = True,
    jobs: int = 1,
    progress: Callable[[StackTrial], None] | None = None,
) -> list[StackTrial]:
    """Every seed with every loop (same layouts and mis-calibrations for each loop); ``jobs``
    processes in parallel."""
    work = [(s, lp, miscalibrated) for lp in loops for s in seeds]
    out: list[StackTrial] = []
    if jobs <= 1:
        for w in work:
            r = stack_trial(*w)
            out.append(r)
            if progress:
                progress(r)
        return out
    with ProcessPoolExecutor(jobs, mp_context=get_context("spawn")) as ex:
        for r in ex.map(_trial, work):
            out.append(r)
            if progress:
                progress(r)
    return out


def summarize(trials: Sequence[StackTrial]) -> dict[str, Any]:
    """Successes per loop, and each failure's reason."""
    out: dict[str, Any] = {}
    for lp in sorted({t.loop for t in trials}):
        ts = [t for t in trials if t.loop == lp]
        out[lp] = {
            "trials": len(ts),
            "successes": sum(t.stacked for t in ts),
            "failures": {t.seed: t.reason for t in ts if not t.stacked},
            "max_penetration_mm": max(t.max_penetration_mm for t in ts),
            "min_gripper_z_mm": min(t.min_gripper_z_mm for t in ts),
            "max_offset_stacked_mm": max((max(t.offsets_mm) for t in ts if t.stacked), default=float("nan")),
            "max_stereo_scale_err": max(
                float(np.max(np.abs(np.subtract(t.stereo_scale, t.stereo_scale_true)))) for t in ts
            ),
            "clamps": sum(t.clamps for t in ts),
            "mean_sim_s": float(np.mean([t.sim_s for t in ts])),
        }
    return out


__all__ = [
    "GripperEstimate",
    "ScrewResult",
    "StackTrial",
    "humanoid_config",
    "judge",
    "linear_fit_se",
    "quat_to_R",
    "screw",
    "screw_figures",
    "stack_trial",
    "stack_trials",
    "summarize",
]
