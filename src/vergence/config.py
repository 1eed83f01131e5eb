"""Run configuration: pydantic models loaded from TOML. Units are SI (m, rad, s).

Unknown or wrong fields are all reported in one :class:`~vergence.errors.ConfigError` that
names each field, what is wrong, and the file.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from vergence.errors import ConfigError


class _M(BaseModel):
    # every float, also inside lists and tuples, must be finite: a NaN or inf in a config is
    # reported here, not met as a NaN pose in the middle of a run
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RunSection(_M):
    duration: float = Field(10.0, gt=0, le=3600, description="simulated seconds")
    seed: int = 0
    realtime: bool = Field(False, description="pace the loop to wall-clock time")
    frame_rate: float = Field(30.0, gt=0, le=240)
    render: bool = Field(True, description="render camera images even for the oracle")
    pipeline: bool = Field(
        True, description="track frame k on a second thread during the ticks to frame k+1 "
        "(needs tracker.latency_frames >= 1; same results, less wall time)")
    pipeline_render: Literal["loop", "tracker"] = Field(
        "loop", description="with run.pipeline, which thread renders the images of a source "
        "that captures in two stages (the simulated cameras): 'loop' renders them on the loop's "
        "thread before the ticks (faster with a CPU rasteriser, which uses every core), "
        "'tracker' on the tracker's thread beside the ticks; same results either way")

    @model_validator(mode="after")
    def _one_frame(self) -> RunSection:
        if self.duration < 1.0 / self.frame_rate:
            least = math.ceil(1e4 / self.frame_rate) / 1e4
            raise ValueError(
                f"run.duration {self.duration:g} s is shorter than one camera frame "
                f"(1 / frame_rate = {1.0 / self.frame_rate:.4f} s): nothing would be tracked "
                f"or controlled; use at least {least:.4f} s (demo: --duration)")
        return self


class SceneSection(_M):
    camera_half_baseline: float = Field(0.120, gt=0.01, lt=0.5)
    hfov_deg: float = Field(46.0, gt=5, lt=150)
    width: int = Field(640, ge=32, le=4096)
    height: int = Field(480, ge=32, le=4096)
    antialias_samples: int = Field(0, ge=0, le=16, description="MSAA samples (0 = fastest)")
    floor: bool = Field(False, description="grey floor plane (costs ~25% render time)")
    marker_scale: float = Field(
        1.0, gt=0.1, le=3.0, description="the 3-ball marker scaled about its origin (ball "
        "offsets and radii); other than 1 only with tracker.kind = 'oracle'")
    distractors: list[tuple[float, float, float, float, float, float]] = Field(
        default_factory=list,
        description="extra coloured boxes: [x, y, z, r, g, b] (world, m; colour 0..1)",
    )


class RobotSection(_M):
    head: Literal["eye_vergence", "fixed"] = "eye_vergence"
    servo: Literal["velocity_pi", "computed_torque"] = "velocity_pi"
    initial_hand_pose: list[float] = Field(
        default_factory=lambda: [-0.890, 0.0, 0.440],
        description="W p_E0 (seed 001 eq. 21), the orientation is the seeds'",
    )


    @field_validator("initial_hand_pose")
    @classmethod
    def _xyz(cls, v: list[float]) -> list[float]:
        if len(v) != 3:
            raise ValueError("needs three numbers [x, y, z] in metres (W p_E0)")
        return v


class TargetSection(_M):
    trajectory: Literal["static", "longitudinal", "lateral", "path"] = "static"
    amplitude: float = Field(0.150, ge=0, le=1.0)
    omega: float = Field(0.628, ge=0, le=50)
    sign: Literal[1, -1] = 1
    initial_position: list[float] = Field(default_factory=lambda: [-1.435, 0.0, 0.440])
    path_file: str | None = Field(None, description="CSV with columns t,x,y,z (offsets in Σ_M0)")
    hide: tuple[float, float] | None = Field(None, description="[t0, t1]: marker out of view")

    @field_validator("initial_position")
    @classmethod
    def _three(cls, v: list[float]) -> list[float]:
        if len(v) != 3:
            raise ValueError("needs three numbers [x, y, z] in metres")
        return v

    @model_validator(mode="after")
    def _path_needs_file(self) -> TargetSection:
        if self.trajectory == "path" and not self.path_file:
            raise ValueError("target.trajectory = 'path' needs target.path_file (a CSV file "
                             "with rows t,x,y,z)")
        return self

    @field_validator("hide")
    @classmethod
    def _window(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        if v is not None and not v[0] < v[1]:
            raise ValueError(f"needs [t0, t1] with t0 < t1 (seconds), got {list(v)}")
        return v


class TrackerSection(_M):
    kind: Literal["oracle", "rmga", "blobs", "face"] = "oracle"
    oracle_pos_noise: float = Field(0.0, ge=0, le=0.1)
    oracle_ori_noise: float = Field(0.0, ge=0, le=0.5)
    latency_frames: int = Field(
        1, ge=0, le=30, description="frames between exposure and use by the controllers"
    )
    unknown: list[Literal["x", "y", "z", "e1", "e2", "e3"]] = Field(
        default_factory=lambda: ["x", "y", "z"]  # type: ignore[arg-type,return-value]
    )
    population: int = Field(60, ge=4, le=2000)
    generations_per_frame: int = Field(10, ge=1, le=10000)
    time_budget_ms: float | None = Field(None, gt=0, le=1000)
    refine: bool = Field(
        True, description="RM-GA: refine the best pose on the balls' sub-pixel outlines "
        "(false: the seeds' pure GA)")
    validity: Literal["evidence", "fitness"] = Field(
        "evidence", description="RM-GA: 'evidence' = every ball in view matched in both images "
        "(a position search may lose one from view while two are seen in both) and not on the "
        "window edge; 'fitness' = the seeds' F >= 0.1 rule")
    follow: bool = Field(
        True, description="RM-GA: the search window follows the target (false: fixed, as in "
        "the seeds)")
    seed_faithful: bool = Field(
        False, description="RM-GA: the seeds' pure GA (RMGAConfig.seed_faithful: no "
        "refinement, proposals or restarts, fixed window, F >= 0.1); overrides refine, "
        "validity and follow")
    ranges: dict[Literal["x", "y", "z", "e1", "e2", "e3"], tuple[float, float]] = Field(
        default_factory=dict,
        description="RM-GA search window [lo, hi] per pose parameter in the hand frame (m, "
        "quaternion ε); missing ones keep the defaults around the desired relation")

    @field_validator("ranges")
    @classmethod
    def _ranges(cls, v: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
        bad = [k for k, (lo, hi) in v.items() if not lo < hi]
        if bad:
            raise ValueError(f"each range must be [lo, hi] with lo < hi (bad: {', '.join(bad)})")
        return v


class ControlSection(_M):
    profile: Literal["default", "identified"] = Field(
        "default", description="named gain set (vergence.control.profile): 'identified' = "
        "K_Pp fitted to seed 000 Fig. 10; explicit gains below still win")
    desired_relation: list[float] = Field(
        default_factory=lambda: [0.0, -0.100, 0.545, 0.0, 0.0, 0.0],
        description="Ed ψ_M: [x, y, z, ε1, ε2, ε3] (seed 001 eq. 24)",
    )
    kp_pos: float = Field(4.0, ge=0, le=100)
    kv_pos: float = Field(0.3, ge=0, le=100)
    kp_ori: float = Field(4.0, ge=0, le=100)
    kv_ori: float = Field(0.1, ge=0, le=100)
    k_ik: float = Field(0.0, ge=0, le=100)
    eye_kp: float = Field(8.0, ge=0, le=200)
    eye_kd: float = Field(0.0, ge=0, le=50)
    eye_qd_max: float = Field(3.0, gt=0, le=6.3)
    fitness_threshold: float = Field(0.1, ge=0, le=1)
    law: Literal["velocity", "seed002"] = Field(
        "velocity", description="'velocity': seeds 000/001 (velocity commands); 'seed002': "
        "acceleration-level hand and eyes with MFF, computed torque (vergence.control.seed002; "
        "needs robot.servo = 'computed_torque')")
    accel_kp_pos: float = Field(16.0, ge=0, le=1e4, description="seed002 hand K_P (s⁻², also orientation)")
    accel_kd_pos: float = Field(8.0, ge=0, le=1e3, description="seed002 hand K_D (s⁻¹, also orientation)")
    accel_eye_kp: float = Field(400.0, ge=0, le=1e5, description="seed002 eye K_P (s⁻²)")
    accel_eye_kd: float = Field(40.0, ge=0, le=1e3, description="seed002 eye K_D (s⁻¹)")

    @model_validator(mode="before")
    @classmethod
    def _profile(cls, data: object) -> object:
        from vergence.control.profile import apply_profile

        return apply_profile(data) if isinstance(data, dict) else data

    @field_validator("desired_relation")
    @classmethod
    def _six(cls, v: list[float]) -> list[float]:
        if len(v) != 6:
            raise ValueError("needs six numbers [x, y, z, e1, e2, e3]")
        return v


class RecordSection(_M):
    every: int = Field(5, ge=1, le=1000, description="record one control tick in N (5: 200 Hz)")
    save_frames: bool = Field(True, description="keep the first/last camera images in the file")
    all_frames: bool = Field(False, description="keep every stereo frame (frames/left, right)")
    snapshots: list[float] = Field(
        default_factory=list,
        description="times (s): keep the first stereo frame at or after each (images/snap<k>_*)",
    )


class HumanoidSection(_M):
    """The humanoid of seed 004 (``system = "humanoid"``): task, loop and mis-calibration."""

    task: Literal["stack", "screw", "hold"] = Field(
        "stack", description="stack: blue on green, yellow on top (Sect. 4); screw: 45 mm/s along "
        "and 0.35 rad/s about the gripper's z for 7 s (Fig. 5); hold: keep still (tests)")
    loop: Literal["ekf", "open_loop"] = Field(
        "ekf", description="ekf: the gripper tracked by the EKF in the loop; open_loop: look once, "
        "then move by the arm's kinematics and the hand-eye model (the baseline)")
    layout_seed: int | None = Field(None, description="random block layout (None: run.seed; "
                                    "-1: the fixed default layout)")
    miscalibrated: bool = Field(False, description="draw a mis-calibration of the truth from "
                                "run.seed with the magnitudes below")
    hand_eye_mm: float = Field(10.0, ge=0, le=100, description="hand-eye translation error (mm)")
    hand_eye_deg: float = Field(5.0, ge=0, le=30, description="hand-eye rotation error (deg)")
    baseline_pct: float = Field(5.0, ge=0, le=30, description="camera baseline error (%)")
    focal_pct: float = Field(5.0, ge=0, le=30, description="focal length error (%)")
    link_pct: float = Field(5.0, ge=0, le=30, description="arm link length errors (%)")
    joint_offset_deg: float = Field(1.0, ge=0, le=10, description="arm joint zero offsets (deg)")
    baseline: float = Field(0.100, gt=0.02, lt=0.5, description="camera baseline b (m)")
    focal_px: float = Field(400.0, gt=50, lt=5000, description="focal length f (px)")
    width: int = Field(320, ge=64, le=2048)
    height: int = Field(240, ge=48, le=2048)
    c1: float = Field(2.0, gt=0, le=20, description="position gain c1 (1/s), eq. 3")
    c2: float = Field(2.0, gt=0, le=20, description="orientation gain c2 (1/s), eq. 3")
    gaze_gain: float = Field(3.0, gt=0, le=20, description="k_α f = k_β f of eq. 4 (1/s)")
    max_speed: float = Field(0.08, gt=0, le=0.5, description="gripper speed cap (m/s)")
    max_rate: float = Field(0.8, gt=0, le=3.0, description="gripper rotation-rate cap (rad/s)")
    screw_seconds: float = Field(7.0, gt=0, le=8.0, description="length of the screw (Fig. 5: 7 s)")
    self_calibrate: bool | None = Field(
        None, description="the EKF also estimates the stereo scales (baseline, focal length) from "
        "the gripper's known LED shape; None: on for stacking, off for the screw (the seed's EKF)")


class PatientSection(_M):
    """The patient robot (seed 003; ``system = "patient"``): where the trainee's face is and how
    it moves, and the gaze controller's gains. Ignored by other systems."""

    motion: Literal["static", "side_to_side", "rotating", "turning"] = Field(
        "side_to_side", description="static; side_to_side (Sect. 6.2: ~0.5 m to the side and "
        "back); rotating (Sect. 6.1: a circle in the plane facing the robot, period T); "
        "turning (the face turns about its vertical axis: where the face model stops matching)")
    distance: float = Field(0.9, gt=0.3, le=3.0, description="face centre ahead of the head (m)")
    side_amplitude: float = Field(0.5, ge=0, le=1.0, description="side_to_side: distance (m)")
    side_duration: float = Field(2.5, gt=0.2, le=60, description="side_to_side: s each way")
    side_pause: float = Field(0.5, ge=0, le=60, description="side_to_side: s at the far end")
    start: float = Field(1.0, ge=0, le=60, description="s at rest before the motion starts")
    period: float = Field(30.0, gt=1.0, le=600, description="rotating: period T (s)")
    radius: float = Field(0.15, ge=0, le=0.5, description="rotating: circle radius (m)")
    turn_rate: float = Field(0.35, gt=0, le=3.0, description="turning: rad/s about the vertical")
    turn_max: float = Field(1.4, gt=0, le=1.6, description="turning: largest angle (rad)")
    kp_ori: float = Field(3.0, ge=0, le=50, description="gaze PBVS K_Po (eq. 11)")
    kv_ori: float = Field(0.3, ge=0, le=50, description="gaze PBVS K_Vo (eq. 11)")
    eye_step: float = Field(0.06, gt=0, le=0.5,
                            description="camera command limit per 33 ms frame (rad)")
    servo_omega: float = Field(40.0, gt=1, le=400, description="eq. 14 servo bandwidth (rad/s)")

class CameraSection(_M):
    """Camera realism (:mod:`vergence.sim.optics`, applied by
    :mod:`vergence.sim.realistic_source`): what a real camera does that the pinhole render
    does not. Every effect is off by default; with all off the images are the plain renders."""

    dist: list[float] = Field(
        default_factory=list,
        description="lens distortion of the true cameras, OpenCV's (k1, k2, p1, p2, k3); "
        "missing ones are 0 ([] = ideal pinhole)")
    lens_known: bool = Field(
        False, description="the tracker's rig carries the true lens (dist) instead of a "
        "pinhole model (false: as in the seeds)")
    noise: bool = Field(False, description="sensor shot + read noise, then 8-bit quantisation")
    full_well_e: float = Field(10_000.0, gt=0, le=1e7)
    read_noise_e: float = Field(12.0, ge=0, le=1e4)
    defocus_f_number: float | None = Field(
        None, gt=0, le=64, description="thin-lens defocus by the target's depth (None = off)")
    defocus_focal_length_m: float = Field(4.2e-3, gt=0, le=0.5)
    focus_distance_m: float = Field(0.545, gt=0.01, le=100)
    exposure_s: float | None = Field(
        None, gt=0, le=0.1, description="motion blur: shutter open this long before each frame "
        "(None = instantaneous)")
    subframes: int = Field(4, ge=1, le=64, description="renders averaged over the exposure")
    focal_error_sigma: float = Field(
        0.0, ge=0, le=0.2, description="tracker's fx, fy relative error (1 σ)")
    principal_point_sigma_px: float = Field(0.0, ge=0, le=50)
    rotation_sigma_rad: float = Field(
        0.0, ge=0, le=0.2, description="camera mount rotation error (1 σ per axis)")
    translation_sigma_m: float = Field(0.0, ge=0, le=0.05)
    calibration_seed: int = Field(
        0, description="draws the calibration error (constant over a run)")
    eye_open_loop: bool = Field(
        False, description="the eye motors run open loop (seed 000 Sect. 3.2): the eye loop and "
        "the tracker's rig use the integrated commands, not the joints' angles (PA-10 head)")
    eye_step_limit_rad: float = Field(
        0.1, gt=0, le=1.0, description="largest eye increment per frame (rad)")
    eye_scale_error_sigma: float = Field(
        0.0, ge=0, le=0.2, description="each eye motor's step-size error, relative (1 σ, "
        "drawn once per run by calibration_seed)")
    eye_step_noise_rad: float = Field(
        0.0, ge=0, le=0.05, description="random error of each nonzero increment (rad, 1 σ)")

    @field_validator("dist")
    @classmethod
    def _dist(cls, v: list[float]) -> list[float]:
        if len(v) > 5:
            raise ValueError("takes up to five numbers (k1, k2, p1, p2, k3)")
        return v

    @property
    def distorts(self) -> bool:
        return any(d != 0 for d in self.dist)

    @property
    def calibration_error(self) -> bool:
        return any(x > 0 for x in (self.focal_error_sigma, self.principal_point_sigma_px,
                                   self.rotation_sigma_rad, self.translation_sigma_m))

    @property
    def enabled(self) -> bool:
        """Any effect on (images or the tracker's rig differ from the plain render's)."""
        return (self.distorts or self.noise or self.defocus_f_number is not None
                or self.exposure_s is not None or self.calibration_error)


class RunConfig(_M):
    name: str = "run"
    system: str = Field("pa10", description="which robot + head + target set-up (vergence.systems)")
    run: RunSection = RunSection()
    scene: SceneSection = SceneSection()
    robot: RobotSection = RobotSection()
    target: TargetSection = TargetSection()
    tracker: TrackerSection = TrackerSection()
    control: ControlSection = ControlSection()
    record: RecordSection = RecordSection()
    humanoid: HumanoidSection = HumanoidSection()
    patient: PatientSection = Field(
        default_factory=lambda: PatientSection(),
        description="the patient robot's face motion and gains (system = 'patient' only)")
    camera: CameraSection = CameraSection()

    @field_validator("system")
    @classmethod
    def _known_system(cls, v: str) -> str:
        from vergence.systems import check_name

        try:
            return check_name(v)
        except ConfigError as exc:
            raise ValueError(str(exc)) from None


def _format(err: ValidationError, source: str) -> str:
    lines = [f"{source}: {err.error_count()} invalid field(s):"]
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown field (check the spelling; see configs/*.toml for the valid ones)"
        lines.append(f"  - {loc}: {msg} (got {e.get('input')!r})")
    return "\n".join(lines)


def config_from_dict(data: dict[str, object], source: str = "config") -> RunConfig:
    try:
        return RunConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format(exc, source)) from None


def load_config(path: str | Path) -> RunConfig:
    """Read and validate a TOML run config. Raises :class:`ConfigError` for a missing file, a
    folder, text that is not UTF-8 or not TOML, an empty config (no settings at all: it would
    run the defaults without saying so) and every invalid field."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"config {p} is a folder; give a TOML file (see configs/*.toml)")
    if not p.is_file():
        raise ConfigError(f"config file {p} not found; see configs/ for examples")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset "
                          f"{exc.start}); save the file as UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    if not data:
        raise ConfigError(f"{p} is empty (no settings); a run needs at least its sections, e.g. "
                          "[run] duration = 10.0 — copy one of configs/*.toml")
    return config_from_dict(data, str(p))


#: config sections that belong to one system (named as the system) and mean nothing to others
SYSTEM_SECTIONS = ("patient", "humanoid")


def config_to_toml(cfg: RunConfig) -> str:
    """Serialise (for the run file and for users copying a config)."""
    out: list[str] = [f"name = {_toml_value(cfg.name)}", f"system = {_toml_value(cfg.system)}"]
    for section, model in cfg.model_dump(mode="json").items():
        if not isinstance(model, dict):
            continue
        if section in SYSTEM_SECTIONS and cfg.system != section:
            continue  # a system's own section only in its own runs' files
        out.append(f"\n[{section}]")
        for k, v in model.items():
            if v is None:
                continue
            out.append(f"{k} = {_toml_value(v)}")
    return "\n".join(out) + "\n"


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)
