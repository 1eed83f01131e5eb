"""The seeds' studies as named sets of runs (``vergence reproduce``).

Each study is a list of :class:`Job` — a name and a run-config dict — so a user can print,
copy and change any of them (``vergence reproduce --list`` shows them as TOML). ``quick``
selects a reduced set (fewer ω, shorter runs) that finishes in about a minute on 2 cores.

Geometry: every study uses the hand/marker poses of seed 001 eq. 21-22, cameras 120 mm from
the head centre and ``Ed ψ_M = [0, −100, 545] mm``. Seed 002's lateral study has cameras at
150 mm and ``Ed ψ_M = [0, 0, 500] mm`` (eq. 49), but with parallel optical axes (the
fixed-camera head) the marker's outer ball then projects 317 px + its 30 px radius from the
centre of a 640 px wide image — outside the view before anything moves — so the fixed head
would lose the marker at every ω; the lateral studies therefore keep seed 001's head and
relation, and the report says so.
Seed 000's ``−150 + 150 cos(ωt)`` moves the marker 300 mm towards the robot, beyond the
simulated PA-10's reach from the seeds' start pose, so every longitudinal study here uses
seed 001's ``150 − 150 cos(ωt)`` (the same motion mirrored in depth).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: study name -> one-line description (report headings)
STUDIES = {
    "longitudinal": "Longitudinal frequency response, RM-GA, eye-vergence vs fixed (seed 001 Sect. 4)",
    "fullsearch": "RM-GA vs full search of the fitness (seed 000 Sect. 4-5, Tables 1-2)",
    "lateral": "Lateral frequency response and trackability, pose given (seed 002 Sect. V)",
    "lateral_rmga": "Lateral frequency response with the RM-GA in the loop (not in the seeds)",
    "patient": "Patient robot gazing at a face: rotating face and side-to-side person (seed 003 Sect. 6)",
    "humanoid": "Humanoid: EKF gripper tracking on a screw, stacking with mis-calibration (seed 004 Sect. 4)",
    "longitudinal_lens": "Longitudinal study through a real lens: eye-vergence vs fixed (seed 001 "
    "Sect. 4.3, seed 000 Sect. 3)",
    "fullsearch_xz": "Seed 000 Tables 1-2 as printed: the pure GA searching x, z, identified gains",
    "lateral_identified": "Lateral loss of sight with the identified gains (seed 002 Sect. V.B)",
    "seed002": "Seed 002 as printed: its head, relation, 33 fps and controllers (Sect. III, V)",
    "longitudinal_eyes": "Longitudinal study through a real lens with open-loop eye motors "
    "(seed 000 Sect. 3.2, seed 001 Sect. 4.3)",
}


def heading(study: str) -> str:
    """The report's level-2 heading of ``study``, numbered by its place in :data:`STUDIES`
    (the report's order); the conclusions come after them all (:func:`conclusions_number`)."""
    return f"## {list(STUDIES).index(study) + 1}. {STUDIES[study]}"


def conclusions_number() -> int:
    """The number of the report's closing section (after every study's)."""
    return len(STUDIES) + 1


LONG_OMEGAS = (1.256, 0.628, 0.314, 0.209)
#: The seeds' studies accept an RM-GA estimate by the seeds' rule, F >= 0.1 (seed 000 Sect. 4:
#: "the visual servoing feedback would be cut when fitness values become less than 0.1").
#: Our evidence rule once also refused a position-search pose with a ball outside an image,
#: which the fixed head meets whenever the target comes close (its outer ball leaves the
#: images): its feedback was cut and the target lost (measured 2026-12-12, longitudinal
#: ω = 1.256 and 0.628: 5 % and 3 % of frames valid, hand error 177 and 182 mm RMS). It now
#: accepts such a pose when two balls are seen in both images (``MarkerHueModel.
#: orientation_known``); the seeds' rule stays the faithful choice for their studies.
SEEDS_VALIDITY = "fitness"
FULLSEARCH_OMEGAS = (0.618, 0.309)
LATERAL_OMEGAS = (0.2, 0.3, 0.44, 0.6, 0.8, 1.0, 1.5, 2.0, 2.64, 3.5, 5.0, 7.0)
LATERAL_RMGA_OMEGAS = (0.3, 0.6, 1.0, 2.0, 2.64, 4.0)
HEADS = ("eye_vergence", "fixed")
#: radial distortion k1 of the true cameras in ``longitudinal_lens`` (barrel, within the
#: [-0.1, -0.3] of small wide-angle lenses; the seeds' 46° block camera at its wide end)
LENS_K1 = -0.25


@dataclass(frozen=True)
class Job:
    study: str
    key: str
    config: dict[str, Any]

    @property
    def omega(self) -> float:
        return float(self.config["target"]["omega"])

    @property
    def head(self) -> str:
        return str(self.config["robot"]["head"])


def _merge(base: dict[str, Any], *over: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    for o in over:
        for k, v in o.items():
            if isinstance(v, dict):
                out.setdefault(k, {}).update(v)
            else:
                out[k] = v
    return out


def _periods(omega: float, n: float, minimum: float) -> float:
    return float(round(max(minimum, n * 2 * np.pi / omega), 3))


def plan(quick: bool = False, only: str | None = None) -> list[Job]:
    """All jobs of all studies (or of ``only``: one study, or several separated by commas)."""
    chosen = None if only is None else [o.strip() for o in only.split(",")]
    for o in chosen or ():
        if o not in STUDIES:
            from vergence.errors import ConfigError

            raise ConfigError(f"unknown study {o!r}; choose one of {', '.join(STUDIES)}")
    jobs: list[Job] = []
    rec = {"record": {"every": 10, "save_frames": True}}
    # -- seed 001: longitudinal, RM-GA, both heads ----------------------------------------
    for w in LONG_OMEGAS[:1] if quick else LONG_OMEGAS:
        for head in HEADS:
            dur = 7.5 if quick else _periods(w, 2, 10.0)
            jobs.append(
                Job(
                    "longitudinal",
                    f"long_{head}_w{w:.3f}",
                    _merge(
                        {"name": f"longitudinal {head} ω={w}"},
                        rec,
                        {
                            "run": {"duration": dur, "seed": 1},
                            "robot": {"head": head},
                            "target": {"trajectory": "longitudinal", "amplitude": 0.15, "omega": w},
                            "tracker": {"kind": "rmga", "validity": SEEDS_VALIDITY},
                        },
                    ),
                )
            )
    # -- seed 000: RM-GA vs full search at six time points ----------------------------------
    for w in FULLSEARCH_OMEGAS[:1] if quick else FULLSEARCH_OMEGAS:
        dur = 6.0 if quick else _periods(w, 2, 10.0)
        snaps = [round(float(x), 3) for x in np.linspace(dur / 7, dur * 6 / 7, 6)]
        jobs.append(
            Job(
                "fullsearch",
                f"fullsearch_w{w:.3f}",
                _merge(
                    {"name": f"fullsearch ω={w}"},
                    rec,
                    {
                        "run": {"duration": dur, "seed": 2},
                        "robot": {"head": "eye_vergence"},
                        "target": {"trajectory": "longitudinal", "amplitude": 0.15, "omega": w},
                        "tracker": {"kind": "rmga", "validity": SEEDS_VALIDITY},
                        "record": {"snapshots": snaps},
                    },
                ),
            )
        )
    # -- seed 002: lateral, pose given -------------------------------------------------------
    for w in (0.5, 2.0) if quick else LATERAL_OMEGAS:
        for head in HEADS:
            dur = _periods(w, 2, 4.0) if quick else _periods(w, 4, 8.0)
            jobs.append(
                Job(
                    "lateral",
                    f"lat_{head}_w{w:.3f}",
                    _merge(
                        {"name": f"lateral {head} ω={w}"},
                        rec,
                        {
                            "run": {"duration": dur, "render": False},
                            "robot": {"head": head},
                            "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": w},
                            "tracker": {"kind": "oracle"},
                        },
                    ),
                )
            )
    # -- lateral with the RM-GA ---------------------------------------------------------------
    for w in (1.0,) if quick else LATERAL_RMGA_OMEGAS:
        for head in HEADS:
            dur = 4.0 if quick else _periods(w, 3, 8.0)
            jobs.append(
                Job(
                    "lateral_rmga",
                    f"latga_{head}_w{w:.3f}",
                    _merge(
                        {"name": f"lateral RM-GA {head} ω={w}"},
                        rec,
                        {
                            "run": {"duration": dur, "seed": 3},
                            "robot": {"head": head},
                            "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": w},
                            "tracker": {"kind": "rmga", "validity": SEEDS_VALIDITY},
                        },
                    ),
                )
            )
    # -- seed 003: the patient robot, face tracker in the loop ------------------------------
    from vergence.experiments.patient import patient_jobs

    jobs += [Job("patient", key, c) for key, c in patient_jobs(quick)]
    jobs.extend(humanoid_jobs(quick))
    jobs += _lens_jobs(quick, rec)
    jobs += _fullsearch_xz_jobs(quick, rec)
    jobs += _lateral_identified_jobs(quick, rec)
    jobs += _seed002_jobs(quick, rec)
    jobs += _eyes_jobs(quick, rec)
    return [j for j in jobs if chosen is None or j.study in chosen]


#: stacking trials of the full set, each with both loops (seeds 0..N-1: layouts, mis-calibrations)
HUMANOID_STACK_TRIALS = 20


def humanoid_jobs(quick: bool = False) -> list[Job]:
    """Seed 004: the screw (quick: 2 s of it) and, in the full set, the stacking trials with
    the EKF loop and the open-loop baseline on the same seeds (quick: none, they take ~40 s of
    simulation each; ``vergence reproduce --only humanoid`` runs them)."""
    rec = {"record": {"every": 20, "save_frames": True}}
    base = {"system": "humanoid", "run": {"frame_rate": 25.0}}
    screw_s = 2.0 if quick else 7.0
    jobs = [Job("humanoid", "screw", _merge(
        base, rec, {"name": "humanoid screw", "run": {"duration": screw_s + 5.0, "seed": 0},
                    "humanoid": {"task": "screw", "screw_seconds": screw_s}}))]
    for seed in range(0 if quick else HUMANOID_STACK_TRIALS):
        for loop in ("ekf", "open_loop"):
            jobs.append(Job("humanoid", f"stack_{loop}_{seed:03d}", _merge(
                base, rec, {"name": f"humanoid stack {loop} seed {seed}",
                            "run": {"duration": 90.0, "seed": seed},
                            "humanoid": {"task": "stack", "loop": loop, "miscalibrated": True}})))
    return jobs


#: ``longitudinal_eyes`` cases: tag -> (each motor's step-size error σ, step noise rad per
#: increment). ``lag``: no error, the believed angle only runs ahead of the joint during a
#: rotation (what seed 000 Sect. 3.2 states); ``gear``: each motor's step size off by a 2 %
#: σ draw (an error in proportion to the net rotation); ``slip``: that plus 0.3 mrad of
#: random error per increment (lost or extra micro-steps: a random walk over the run)
EYE_CASES = {"lag": (0.0, 0.0), "gear": (0.02, 0.0), "slip": (0.02, 0.0003)}


def _eyes_jobs(quick: bool, rec: dict[str, Any]) -> list[Job]:
    """``longitudinal_eyes``: the eye-vergence head of ``longitudinal_lens`` (same lens, pinhole
    tracker, seeds' validity rule) with its motors open loop (``camera.eye_open_loop``): the
    eye loop and the tracker's rig know the head angles only as the sum of the commanded
    increments, each run by the motors with a step-size error and step noise (:data:`EYE_CASES`).
    The fixed head commands no increment, so its runs in ``longitudinal_lens`` stand for it."""
    jobs: list[Job] = []
    cases = ("slip",) if quick else tuple(EYE_CASES)
    for w in LONG_OMEGAS[:1] if quick else LONG_OMEGAS:
        for tag in cases:
            sigma, noise = EYE_CASES[tag]
            dur = 3.0 if quick else _periods(w, 2, 10.0)
            jobs.append(Job("longitudinal_eyes", f"eyes_{tag}_w{w:.3f}", _merge(
                {"name": f"longitudinal lens k1={LENS_K1}, open-loop eyes ({tag}) ω={w}"},
                rec,
                {
                    "run": {"duration": dur, "seed": 1},
                    "robot": {"head": "eye_vergence"},
                    "target": {"trajectory": "longitudinal", "amplitude": 0.15, "omega": w},
                    "tracker": {"kind": "rmga", "validity": "fitness"},
                    "camera": {"dist": [LENS_K1], "lens_known": False, "eye_open_loop": True,
                               "eye_scale_error_sigma": sigma, "eye_step_noise_rad": noise},
                },
            )))
    return jobs


def _lens_jobs(quick: bool, rec: dict[str, Any]) -> list[Job]:
    """``longitudinal_lens``: seed 001's longitudinal runs with the true cameras distorting
    (``camera.dist = [LENS_K1]``), the tracker's rig a pinhole model as in the seeds
    (``lens_known = false``) and, as the control, told the lens (``lens_known = true``).
    The tracker accepts an estimate by the seeds' rule (``validity = "fitness"``, F >= 0.1):
    our evidence rule refuses most of the fixed head's estimates through an unknown lens
    (the model's balls miss the distorted ones), which is a different experiment."""
    jobs: list[Job] = []
    cases = ((("fixed", False), ("eye_vergence", False), ("fixed", True)) if quick
             else tuple((h, k) for k in (False, True) for h in HEADS))
    for w in LONG_OMEGAS[:1] if quick else LONG_OMEGAS:
        for head, known in cases:
            dur = 3.0 if quick else _periods(w, 2, 10.0)
            tag = "known" if known else "pinhole"
            jobs.append(
                Job(
                    "longitudinal_lens",
                    f"lens_{tag}_{head}_w{w:.3f}",
                    _merge(
                        {"name": f"longitudinal lens k1={LENS_K1} ({tag}) {head} ω={w}"},
                        rec,
                        {
                            "run": {"duration": dur, "seed": 1},
                            "robot": {"head": head},
                            "target": {"trajectory": "longitudinal", "amplitude": 0.15, "omega": w},
                            "tracker": {"kind": "rmga", "validity": "fitness"},
                            "camera": {"dist": [LENS_K1], "lens_known": known},
                        },
                    ),
                )
            )
    return jobs


#: seed 000 Tables 1 (ω = 0.618) and 2 (ω = 0.309): the printed time points (s)
PAPER_TABLE_TIMES = {
    0.618: (6.594, 14.078, 22.609, 32.156, 42.984, 55.047),
    0.309: (6.188, 12.672, 26.766, 34.766, 43.313, 51.891),
}


def _fullsearch_xz_jobs(quick: bool, rec: dict[str, Any]) -> list[Job]:
    """``fullsearch_xz``: seed 000's Tables 1-2 as printed — the seeds' pure GA
    (``tracker.seed_faithful``) searching ``E x`` and ``E z`` only (``E y`` and the
    orientation held at the desired relation), the identified gains (``control.profile``),
    frames kept at the tables' own time points."""
    jobs: list[Job] = []
    for w in FULLSEARCH_OMEGAS[:1] if quick else FULLSEARCH_OMEGAS:
        times = PAPER_TABLE_TIMES[w]
        dur = 8.0 if quick else 57.0
        jobs.append(
            Job(
                "fullsearch_xz",
                f"fullsearch_xz_w{w:.3f}",
                _merge(
                    {"name": f"fullsearch x,z pure GA identified ω={w}"},
                    rec,
                    {
                        "run": {"duration": dur, "seed": 2},
                        # the hand starts at the desired relation (E y_M = −100 mm), which a
                        # search without y could not otherwise reach: seed 001 eq. 21 + 100 mm down
                        "robot": {"head": "eye_vergence", "initial_hand_pose": [-0.890, 0.0, 0.340]},
                        "target": {"trajectory": "longitudinal", "amplitude": 0.15, "omega": w},
                        "tracker": {"kind": "rmga", "seed_faithful": True, "unknown": ["x", "z"]},
                        "control": {"profile": "identified"},
                        "record": {"snapshots": [t for t in times if t < dur]},
                    },
                ),
            )
        )
    return jobs


#: ω grids of ``lateral_identified`` per head, dense where each head loses the marker with the
#: identified gains (found by probing), plus the paper's two thresholds
LATERAL_ID_OMEGAS = {
    "fixed": (0.08, 0.1, 0.12, 0.14, 0.17, 0.2, 0.44),
    "eye_vergence": (2.64, 5.0, 5.6, 6.0, 6.4, 6.8, 7.2, 8.0),
}


def _lateral_identified_jobs(quick: bool, rec: dict[str, Any]) -> list[Job]:
    """``lateral_identified``: the lateral study (pose given) with the identified gains."""
    jobs: list[Job] = []
    for head in HEADS:
        grid = LATERAL_ID_OMEGAS[head]
        for w in grid[-1:] if quick else grid:
            dur = _periods(w, 0.6, 4.0) if quick else _periods(w, 1.0, 8.0)
            jobs.append(
                Job(
                    "lateral_identified",
                    f"latid_{head}_w{w:.3f}",
                    _merge(
                        {"name": f"lateral identified {head} ω={w}"},
                        rec,
                        {
                            "run": {"duration": dur, "render": False},
                            "robot": {"head": head},
                            "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": w},
                            "tracker": {"kind": "oracle"},
                            "control": {"profile": "identified"},
                        },
                    ),
                )
            )
    return jobs


#: seed 002's marker scale: its 150 mm parallel cameras see the relation's 500 mm target
#: 226 px off-centre, so the seeds' marker (balls 60 mm out, 20 mm radius) would reach 317 px
#: + 30 px of a 320 px half-image at rest; at half size its outer ball ends 286 px out
SEED002_MARKER_SCALE = 0.5
SEED002_OMEGAS = {
    "fixed": (0.2, 0.3, 0.35, 0.4, 0.44, 0.5, 0.6, 0.8, 1.0, 1.3, 1.7),
    "eye_vergence": (1.0, 2.0, 2.64, 3.5, 4.5, 6.0),
}


def _seed002_jobs(quick: bool, rec: dict[str, Any]) -> list[Job]:
    """``seed002``: seed 002 Sect. V as printed — cameras 150 mm from the head centre
    (l8L = l8R), ``Ed ψ_M = [0, 0, 500] mm`` (eq. 49), the target starting at that relation,
    33 fps, the pose given (Sect. V.A), the acceleration-level hand and eye laws with MFF
    and computed torque (``control.law = "seed002"``, eq. 6-8, 16-23), ``200 sin ωt`` mm
    sideways (eq. 48); the marker at :data:`SEED002_MARKER_SCALE` so that it fits the fixed
    cameras at rest."""
    jobs: list[Job] = []
    for head in HEADS:
        grid = SEED002_OMEGAS[head]
        for w in grid[-1:] if quick else grid:
            dur = _periods(w, 0.6, 4.0) if quick else _periods(w, 1.0, 8.0)
            jobs.append(
                Job(
                    "seed002",
                    f"s002_{head}_w{w:.3f}",
                    _merge(
                        {"name": f"seed 002 {head} ω={w}"},
                        rec,
                        {
                            "run": {"duration": dur, "render": False, "frame_rate": 33.0},
                            "robot": {"head": head, "servo": "computed_torque"},
                            "scene": {"camera_half_baseline": 0.150,
                                      "marker_scale": SEED002_MARKER_SCALE},
                            "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": w,
                                       "initial_position": [-1.390, 0.0, 0.440]},
                            "tracker": {"kind": "oracle"},
                            "control": {"law": "seed002",
                                        "desired_relation": [0.0, 0.0, 0.500, 0.0, 0.0, 0.0]},
                        },
                    ),
                )
            )
    return jobs
