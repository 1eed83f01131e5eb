"""The closed loop and its clock, over the protocols of a :class:`~vergence.systems.base.System`.

One control tick = one robot control period (1 kHz physics step in the simulation). Every
``1/frame_rate`` s of the robot's clock the stereo source exposes a frame and the tracker
runs on it; the estimate from frame k reaches the controller at frame
k + ``tracker.latency_frames`` (default 1: one frame of latency, as an image processed during
the next 33 ms would). The loop is lockstep and deterministic for a given config and seed;
``run.realtime`` paces it to the wall clock instead.

With a latency of one frame or more the tracker really can take those 33 ms: with
``run.pipeline`` (default) a tracker that says its update depends only on the frame and its
own state (``off_thread = True``: the RM-GA, the blob tracker) tracks frame k on a second
thread while this one runs the control ticks up to frame k + 1. The images are rendered on
this thread before the ticks (``run.pipeline_render = "loop"``, default: MuJoCo's CPU
rasteriser uses every core and is fastest with nothing beside it), or, with ``"tracker"``,
on the tracker's thread beside the ticks, for a source that captures in two stages (the
simulated cameras: ``expose`` here, ``develop`` there). The estimate reaches the
controller at the same tick as without the pipeline, so a run's numbers are the same; only
the wall clock changes. The frame's row, and what taps see of it, follow when its estimate
is in (one frame later than the images; a stop or the end of a run waits for it).

Data flow (one way)::

    Scene.update(t) ──truth──────────────────────────────────────────────┐
    StereoSource.capture() → StereoFrame → PoseTracker.update → PoseEstimate ─(latency)─┐
    Robot.state() ─→ Controller.observe (per frame) / .command (per tick) → JointCommand │
        → SafetyLayer.command → Robot.send (sim: joint servo → SafetyLayer.torque) → step
    Recorder taps every stage, truth kept apart from what the tracker sees ◄─────────────┘

SIGINT and SIGTERM end a run after the tick in progress: the run file is closed with
``complete = False`` and the signal in ``stop_reason``, then :class:`RunStopped` is raised.
"""

from __future__ import annotations

import contextlib
import json
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vergence.config import RunConfig, config_to_toml
from vergence.control.controller import Observation
from vergence.recorder import NAN7, Recorder, est_world
from vergence.robots.protocols import JointState
from vergence.systems import build_system
from vergence.systems.base import System
from vergence.taps import FrameEvent, LoopTap
from vergence.vision.frame import StereoFrame
from vergence.vision.tracker import PoseEstimate, PoseTracker

if TYPE_CHECKING:
    from vergence.sim.world import SimWorld

F64 = NDArray[np.float64]

#: signals that end a run cleanly, and the exit code a command line gives for each
STOP_SIGNALS = {signal.SIGINT: 130, signal.SIGTERM: 143}

PIPELINE_SWITCH_INTERVAL_S = 0.0005
"""Python's GIL switch interval while a pipelined run's tracker thread works (restored after
the run). The loop's thread runs Python ticks without pause; at the default 5 ms a tracker
thread that needs the GIL between two compiled calls can wait up to 5 ms each time. 0.5 ms
raised the RM-GA loop's real-time factor from 1.65x to 2.05x (median of 3 paired 5 s lateral
runs, idle 2-core machine; 0.1 ms gave no more). It changes only the wall clock: a run's
numbers do not depend on which thread holds the GIL."""


@dataclass
class Timing:
    physics: float = 0.0
    render: float = 0.0
    tracker: float = 0.0
    control: float = 0.0
    record: float = 0.0
    wait: float = 0.0
    """Wall seconds the loop waited for a pipelined tracker (its work is in ``tracker``)."""
    wall: float = 0.0
    sim: float = 0.0

    @property
    def realtime_factor(self) -> float:
        return self.sim / self.wall if self.wall > 0 else float("nan")


@dataclass
class RunResult:
    path: Path | None
    timing: Timing
    clamps: dict[str, Any]
    frames: int
    stop_reason: str = "finished"
    final_hand_error: F64 = field(default_factory=lambda: np.full(2, np.nan))
    """(position m, angle rad) of the end-effector against its desired pose at the end."""
    outcome: dict[str, Any] = field(default_factory=dict)
    """The system's verdict on the run (:attr:`System.outcome`; empty for the PA-10)."""


class RunStopped(KeyboardInterrupt):
    """A run ended early by SIGINT or SIGTERM. The run file (if any) is closed and readable,
    ``complete = False``. A KeyboardInterrupt, so callers that stop on Ctrl-C stop here too."""

    def __init__(self, signum: int, reason: str, path: Path | None) -> None:
        super().__init__(signum, reason, path)
        self.signum = signum
        self.reason = reason
        self.path = path

    @property
    def exit_code(self) -> int:
        return STOP_SIGNALS.get(signal.Signals(self.signum), 128 + self.signum)


class _StopRequest:
    """The first SIGINT/SIGTERM during a run, noted for the loop to act on at the next tick
    (a handler that raised mid-write could leave the file half-updated). A second one of the
    same signal gets the previous handler (Ctrl-C twice: KeyboardInterrupt at once)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
        signal.signal(signum, self._old.get(signum, signal.SIG_DFL))

    @contextmanager
    def installed(self) -> Iterator[_StopRequest]:
        if threading.current_thread() is not threading.main_thread():
            yield self  # signal handlers live in the main thread only
            return
        for sig in STOP_SIGNALS:
            self._old[sig] = signal.signal(sig, self._handle)
        try:
            yield self
        finally:
            for num, h in self._old.items():
                signal.signal(num, h)


_Done = tuple[StereoFrame, PoseEstimate, float, float]
"""A tracked frame: (frame, estimate, render seconds off the loop's thread, tracker seconds)."""


@dataclass
class _Tracked:
    """One exposed frame on its way through the tracker to the controller and the recorder."""

    index: int
    t: float
    T_M: F64
    state: JointState
    job: Future[_Done] | _Done
    in_use: PoseEstimate | None = None
    usable: bool = False

    def result(self, timing: Timing) -> _Done:
        """(frame, estimate, ...), waiting for a pipelined tracker if need be."""
        if isinstance(self.job, Future):
            t0 = time.perf_counter()
            self.job = self.job.result()
            timing.wait += time.perf_counter() - t0
        return self.job


def _track(tracker: PoseTracker, frame: StereoFrame, has_images: bool = True,
           t: float = 0.0) -> _Done:
    """Track a frame that passes :func:`screen_frame`; one that does not becomes an invalid
    estimate saying why (the tracker never sees it) and a frame without pixels."""
    t0 = time.perf_counter()
    problem = screen_frame(frame, has_images)
    if problem is None:
        est = tracker.update(frame)
    else:
        est = PoseEstimate.invalid(frame.t if np.isfinite(frame.t) else t, problem)
        frame = _safe_frame(frame, t)
    return frame, est, 0.0, time.perf_counter() - t0


def _develop_and_track(source: Any, exposure: Any, tracker: PoseTracker, t: float = 0.0) -> _Done:
    t0 = time.perf_counter()
    frame, est, _, track_s = _track(tracker, source.develop(exposure), True, t)
    return frame, est, time.perf_counter() - t0 - track_s, track_s


@dataclass
class _Loop:
    """State carried between frame steps and control ticks of one run."""

    timing: Timing
    rec: Recorder | None
    latency: int
    next_frame: float = 0.0
    frames: int = 0
    pending: deque[_Tracked] = field(default_factory=deque)
    """Frames tracked (or being tracked) whose estimate has not reached the controller."""
    unwritten: deque[_Tracked] = field(default_factory=deque)
    """Frames whose row (and tap event) waits for their estimate."""
    worker: ThreadPoolExecutor | None = None
    """The tracker's thread (``run.pipeline``), None: all on the loop's thread."""
    staged: bool = False
    """The source's images are rendered on the tracker's thread too (expose here, develop there)."""
    current: PoseEstimate = field(default_factory=lambda: PoseEstimate.invalid(0.0))
    current_world: F64 = field(default_factory=lambda: NAN7)
    taps: tuple[LoopTap, ...] = ()


class ClosedLoop:
    """One run of a system built from a :class:`RunConfig` (or handed in ready-made)."""

    def __init__(self, cfg: RunConfig, tracker: PoseTracker | None = None,
                 system: System | None = None) -> None:
        self.cfg = cfg
        self.system = system if system is not None else build_system(cfg, tracker)
        self.system.tracker.reset(cfg.run.seed)

    # simulation handles for studies and tests (None for a real robot / image-less source)
    @property
    def world(self) -> SimWorld | None:
        return self.system.world

    @property
    def renderer(self) -> Any:
        src = self.system.source
        return src if src.has_images else None

    @property
    def tracker(self) -> PoseTracker:
        return self.system.tracker

    def close(self) -> None:
        self.system.close()

    # --- one run ---------------------------------------------------------------------
    def run(self, out: str | Path | None, progress: Callable[[float], None] | None = None,
            taps: Sequence[LoopTap] = ()) -> RunResult:
        """Run ``cfg.run.duration`` seconds, recording to ``out`` (None: no run file);
        ``taps`` (:mod:`vergence.taps`) observe every frame."""
        cfg, sy = self.cfg, self.system
        robot = sy.robot
        n_ticks = round(cfg.run.duration / robot.dt)
        stop = _StopRequest()
        # handlers first: a stop while the run file is being made (imports for its
        # versions attribute can take a second) still ends the run cleanly
        with stop.installed():
            rec = (Recorder(out, sy, cfg.record, config_to_toml(cfg), cfg.run.seed)
                   if out is not None else None)
            lp = _Loop(Timing(), rec, cfg.tracker.latency_frames, taps=tuple(taps))
            switch0 = sys.getswitchinterval()
            if cfg.run.pipeline and lp.latency >= 1 and getattr(sy.tracker, "off_thread", False):
                lp.worker = ThreadPoolExecutor(1, thread_name_prefix="vergence-tracker")
                lp.staged = (cfg.run.pipeline_render == "tracker" and hasattr(sy.source, "expose")
                             and hasattr(sy.source, "develop"))
                sys.setswitchinterval(min(switch0, PIPELINE_SWITCH_INTERVAL_S))
            wall0 = time.perf_counter()
            reason = "finished"
            try:
                for tap in lp.taps:
                    tap.start(sy)
                for k in range(n_ticks):
                    if stop.signum is not None:
                        sig = signal.Signals(stop.signum).name
                        reason = f"stopped by {sig} at t = {robot.t:.3f} s"
                        break
                    t = robot.t
                    T_M = sy.scene.update(t)
                    if t >= lp.next_frame - 1e-9:
                        self._frame_step(lp, t, T_M, wall0, progress)
                        if sy.done():  # the system's task ended (default: never)
                            break
                    self._control_tick(lp, k, T_M)
                self._write_frames(lp, wait=True)
            except KeyboardInterrupt:
                reason = "interrupted (Ctrl-C)"
                raise
            except BaseException as exc:
                reason = f"error: {type(exc).__name__}: {exc}"
                raise
            finally:
                if lp.worker is not None:
                    with contextlib.suppress(Exception):  # the run's own error is on its way up
                        self._write_frames(lp, wait=True)
                    if lp.staged and hasattr(sy.source, "close_thread"):
                        with contextlib.suppress(Exception):
                            lp.worker.submit(sy.source.close_thread).result()
                    lp.worker.shutdown(wait=True, cancel_futures=True)
                    sys.setswitchinterval(switch0)
                tm = lp.timing
                tm.wall = time.perf_counter() - wall0
                tm.sim = robot.t
                clamps = sy.safety.counts()
                outcome = _outcome(sy)
                if rec is not None:
                    if outcome:
                        rec.writer.set_attrs(outcome=json.dumps(outcome, default=_json_default))
                    rec.close(reason == "finished", reason,
                              clamps_speed=clamps["speed"], clamps_position=clamps["position"],
                              clamps_torque=clamps["torque"], nonfinite_commands=clamps["nonfinite"],
                              wall_s=tm.wall, sim_s=tm.sim)
                for tap in lp.taps:
                    tap.close(reason)
        path = Path(out) if out else None
        if stop.signum is not None and reason != "finished":  # (a stop after the last tick: done)
            raise RunStopped(stop.signum, reason, path)
        return RunResult(path, lp.timing, clamps, lp.frames, reason, sy.controller.task_error(),
                         outcome)

    def _frame_step(self, lp: _Loop, t: float, T_M: F64, wall0: float,
                    progress: Callable[[float], None] | None) -> None:
        """Expose a frame, start tracking it, deliver the estimate of ``latency`` frames ago."""
        sy, cfg = self.system, self.cfg
        period = 1.0 / cfg.run.frame_rate
        lp.next_frame += period
        t0 = time.perf_counter()
        job: Future[_Done] | _Done
        if lp.worker is not None and lp.staged:
            src: Any = sy.source
            exposure = src.expose()
            lp.timing.render += time.perf_counter() - t0
            job = lp.worker.submit(_develop_and_track, src, exposure, sy.tracker, t)
        else:
            frame: StereoFrame = sy.source.capture()
            lp.timing.render += time.perf_counter() - t0
            imgs = sy.source.has_images
            job = (lp.worker.submit(_track, sy.tracker, frame, imgs, t) if lp.worker is not None
                   else _track(sy.tracker, frame, imgs, t))
        st = sy.robot.state()
        entry = _Tracked(lp.frames, t, T_M, st, job)
        lp.pending.append(entry)
        lp.unwritten.append(entry)
        if len(lp.pending) > lp.latency:
            old = lp.pending.popleft()
            old_frame, cur, _, _ = old.result(lp.timing)
            T_w_ref = old_frame.rig.T_world_ref
            lp.current = cur
            ok = cur.valid and cur.fitness >= cfg.control.fitness_threshold
            sy.controller.observe(Observation(t, cur, ok, T_w_ref), st)
            lp.current_world = est_world(cur, T_w_ref) if ok else NAN7
            entry.in_use, entry.usable = cur, ok
        else:
            sy.controller.observe(None, st)
        self._write_frames(lp, wait=False)
        lp.frames += 1
        if progress is not None:
            progress(t)
        if cfg.run.realtime:
            lag = t - (time.perf_counter() - wall0)
            if lag > 0:
                time.sleep(lag)

    def _write_frames(self, lp: _Loop, wait: bool) -> None:
        """Record (and show the taps) every frame whose estimate is in, oldest first; with
        ``wait``, all of them (the end of a run)."""
        while lp.unwritten:
            e = lp.unwritten[0]
            if not wait and isinstance(e.job, Future) and not e.job.done():
                return
            frame, est, render_s, track_s = e.result(lp.timing)
            lp.unwritten.popleft()
            lp.timing.render += render_s
            lp.timing.tracker += track_s
            if lp.rec is not None:
                lp.rec.frame(e.index, frame, est, e.T_M, track_s)
            if lp.taps:
                t_tap = time.perf_counter()
                ev = FrameEvent(e.index, e.t, frame, est, e.in_use, e.usable, e.T_M, e.state,
                                track_s)
                for tap in lp.taps:
                    tap.frame(ev)
                lp.timing.record += time.perf_counter() - t_tap

    def _control_tick(self, lp: _Loop, k: int, T_M: F64) -> None:
        """State → controller → safety layer → robot; record; advance the robot one tick."""
        sy = self.system
        robot = sy.robot
        t3 = time.perf_counter()
        st = robot.state()
        cmd = sy.safety.command(sy.controller.command(st), st.q)
        tau = robot.send(cmd)
        t4 = time.perf_counter()
        if lp.rec is not None and k % self.cfg.record.every == 0:
            lp.rec.tick(st, cmd, tau, T_M, lp.current, lp.current_world)
        t5 = time.perf_counter()
        robot.step()
        t6 = time.perf_counter()
        tm = lp.timing
        tm.control += t4 - t3
        tm.record += t5 - t4
        tm.physics += t6 - t5


def _json_default(o: object) -> object:
    if isinstance(o, np.ndarray | np.generic):
        return o.tolist()
    return str(o)


def _outcome(sy: System) -> dict[str, Any]:
    """The system's outcome hook, never raising (an error is reported in the outcome)."""
    try:
        return dict(sy.outcome())
    except Exception as exc:  # the run's own result must still be written
        return {"error": f"outcome failed: {type(exc).__name__}: {exc}"}


def screen_frame(frame: StereoFrame, has_images: bool) -> str | None:
    """Why ``frame`` must not reach the tracker (None: it may). A source may deliver a frame
    without pixels (a dropped frame, a camera that has gone away: empty images), pixels that
    are not uint8 RGB of the camera's size (a float image holding NaN, a truncated buffer),
    or a rig with non-finite poses (a bad encoder read); the loop then treats the frame as
    no estimate (feedback cut, seed 000 Sect. 4) instead of stopping the run."""
    if not np.isfinite(frame.t):
        return "frame rejected: non-finite time stamp"
    rig = frame.rig
    for name, T in (("T_world_ref", rig.T_world_ref), ("T_ref_left", rig.T_ref_left),
                    ("T_ref_right", rig.T_ref_right)):
        if not np.isfinite(T).all():
            return f"frame rejected: non-finite camera pose {name}"
    if not has_images:
        return None
    if frame.left.size == 0 or frame.right.size == 0:
        return "no image (frame dropped or camera disconnected)"
    from vergence.errors import ImageError
    from vergence.vision.frame import check_image

    try:
        check_image(frame.left, rig.left, "left")
        check_image(frame.right, rig.right, "right")
    except ImageError as exc:
        return f"frame rejected: {exc}"
    return None


def _safe_frame(frame: StereoFrame, t: float) -> StereoFrame:
    """A rejected frame as the recorder and taps may hold it: no pixels, a finite time, and
    the rig's poses where finite (identity where not: an invalid estimate never uses them).
    Runs on the tracker's thread: it touches nothing but the frame."""
    from dataclasses import replace

    rig = frame.rig
    fix = {k: (T if np.isfinite(T).all() else np.eye(4)) for k, T in (
        ("T_world_ref", rig.T_world_ref), ("T_ref_left", rig.T_ref_left),
        ("T_ref_right", rig.T_ref_right))}
    if any(fix[k] is not getattr(rig, k) for k in fix):
        rig = replace(rig, T_world_ref=fix["T_world_ref"], T_ref_left=fix["T_ref_left"],
                      T_ref_right=fix["T_ref_right"])
    empty = np.zeros((0, 0, 3), np.uint8)
    return StereoFrame(frame.t if np.isfinite(frame.t) else t, empty, empty, rig, frame.index)


def preflight(cfg: RunConfig) -> None:
    """Check what a valid config refers to (a ``target.path_file``) before any work starts
    or any output folder is made; raises :class:`~vergence.errors.ConfigError`."""
    from vergence.systems.base import target_motion

    target_motion(cfg.target)


def run_config(cfg: RunConfig, out: str | Path | None,
               progress: Callable[[float], None] | None = None,
               tracker: PoseTracker | None = None, taps: Sequence[LoopTap] = ()) -> RunResult:
    loop = ClosedLoop(cfg, tracker)
    try:
        return loop.run(out, progress, taps)
    finally:
        loop.close()
