"""What a system hands the closed loop, and the wiring every simulated system shares."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vergence.config import RunConfig, TargetSection
from vergence.control.controller import Controller
from vergence.control.safety import SafetyLayer
from vergence.errors import ConfigError
from vergence.robots.protocols import Robot, Scene, StereoSource
from vergence.sim.motion import R_SEED, TargetMotion
from vergence.sim.world import SimWorld
from vergence.spatial import make_T
from vergence.vision.camera import CameraIntrinsics
from vergence.vision.tracker import PoseTracker

F64 = NDArray[np.float64]


@dataclass
class System:
    """One system assembled for one run: what the loop drives, sees and records.

    The loop uses only the protocols (``robot``, ``source``, ``scene``, ``tracker``,
    ``controller``, ``safety``); the names and the target model tell the recorder what to
    tap. ``world`` is the simulation behind them (None for a real robot).
    """

    name: str
    robot: Robot
    source: StereoSource
    scene: Scene
    tracker: PoseTracker
    controller: Controller
    safety: SafetyLayer
    end_effector: str
    """Frame recorded as ``tick/hand`` (and servoed by the controller)."""
    reference: str
    """The stereo rig's reference frame Σ_ref (estimates are expressed in it)."""
    intrinsics: tuple[CameraIntrinsics, CameraIntrinsics]
    """(left, right) cameras, for the recorder's in-view check."""
    target_points: F64
    """Points of the target model in its frame Σ_M (in view = all of them in both images)."""
    world: SimWorld | None = None
    done: Callable[[], bool] = field(default=lambda: False)
    """Checked after every vision frame: True ends the run there (a task that finished or
    gave up; the run file is complete). Default: never (the run lasts ``run.duration``)."""
    outcome: Callable[[], dict[str, Any]] = field(default=dict)
    """The run's result as the system judges it (task success, failure reasons), taken at
    the end of the run; stored in the run file's ``outcome`` attribute (JSON) when not empty."""
    extra: dict[str, Any] = field(default_factory=dict)
    """System-specific handles for studies and tests (e.g. the humanoid's truth scene)."""

    def close(self) -> None:
        self.source.close()
        self.robot.close()


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def load_path(path: str) -> tuple[F64, F64]:
    """A ``target.path_file``: CSV rows ``t,x,y,z`` (offsets in Σ_M0, m), UTF-8, ``#``
    comments; at least two rows, times increasing strictly, every value finite. Raises
    :class:`ConfigError` naming the file and what is wrong."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"target.path_file {p} not found (a CSV file with rows t,x,y,z)")
    where = f"target.path_file {p}"
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{where}: not UTF-8 text (offset {exc.start}); save it as UTF-8 "
                          "CSV rows t,x,y,z") from None
    rows = [ln.split("#", 1)[0].strip() for ln in text.splitlines()]
    rows = [r for r in rows if r]
    if rows and not any(_is_number(v) for v in rows[0].split(",")):
        rows = rows[1:]  # a header line such as "t,x,y,z"
    if not rows:
        raise ConfigError(f"{where}: no rows; expected CSV rows t,x,y,z (at least 2)")
    try:
        a = np.array([[float(v) for v in r.split(",")] for r in rows if r.count(",") == 3])
    except ValueError as exc:
        raise ConfigError(f"{where}: expected CSV rows t,x,y,z of numbers ({exc})") from None
    bad = [r for r in rows if r.count(",") != 3]
    if bad:
        raise ConfigError(f"{where}: expected 4 columns t,x,y,z, got {bad[0].count(',') + 1} "
                          f"in row {bad[0]!r}")
    if len(a) < 2:
        raise ConfigError(f"{where}: needs at least 2 rows t,x,y,z, got {len(a)}")
    if not np.isfinite(a).all():
        k = int(np.argmax(~np.isfinite(a).all(axis=1)))
        raise ConfigError(f"{where}: every value must be finite; row {k + 1} is {rows[k]!r}")
    dt = np.diff(a[:, 0])
    if not (dt > 0).all():
        k = int(np.argmax(dt <= 0)) + 1
        raise ConfigError(f"{where}: times must increase strictly; row {k + 1} has t = "
                          f"{a[k, 0]:g} after t = {a[k - 1, 0]:g}")
    return a[:, 0], a[:, 1:]


def target_motion(tg: TargetSection) -> TargetMotion:
    """The target trajectory a config's ``[target]`` section asks for (seeds' orientation)."""
    path_t = path_xyz = None
    if tg.trajectory == "path":
        if not tg.path_file:
            raise ConfigError("target.trajectory = 'path' needs target.path_file")
        path_t, path_xyz = load_path(tg.path_file)
    try:
        return TargetMotion(
            T0=make_T(R_SEED, tg.initial_position), kind=tg.trajectory, amplitude=tg.amplitude,
            omega=tg.omega, sign=float(tg.sign), path_t=path_t, path_xyz=path_xyz, hide=tg.hide,
        )
    except ValueError as exc:
        raise ConfigError(f"[target]: {exc}") from None


def configured_tracker(cfg: RunConfig, truth: Callable[[float], F64], target_points: F64) -> PoseTracker:
    """The tracker ``cfg.tracker`` asks for. Only the oracle (controller studies) is handed the
    truth channel ``truth(t) = W T_M``; image trackers get nothing but frames."""
    tc = cfg.tracker
    if tc.kind == "oracle":
        from vergence.vision.oracle import OracleTracker

        return OracleTracker(truth, tc.oracle_pos_noise, tc.oracle_ori_noise,
                             seed=cfg.run.seed, marker_points=target_points)
    from vergence.vision.factory import make_tracker

    return make_tracker(cfg)
