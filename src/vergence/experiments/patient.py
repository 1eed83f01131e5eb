"""The patient robot's studies (seed 003 Sect. 6) and the figures they are judged by.

Jobs (``vergence reproduce --only patient``), all with the face tracker in the loop
(``tracker.kind = "face"``), 320x240 cameras (46° wide), the face 0.9 m ahead:

* ``patient_side``: the trainee moves 0.5 m to the side and back (Sect. 6.2, Figs. 18-20);
* ``patient_rot_T30`` / ``patient_rot_T40``: the face on a 0.15 m circle in the plane facing
  the robot, period T = 30 and 40 s (Sect. 6.1, Figs. 12-17); one period plus 2 s (``quick``:
  the first 3 s);
* ``patient_turn``: the face turns about its vertical axis at 0.35 rad/s up to 80°: the angle
  where the face model stops matching.

Measures, from the run files only (truth is the recorder's, never the tracker's):

* gaze error (Fig. 10's control error): the gazing point is the centre of the image — where
  each camera's optical axis meets the plane through the face normal to the head's view
  axis (the recorder's ``gaze_right``/``gaze_left``); the error is the distance from the mean
  of the two to the true face centre, in mm, after the first 0.5 s (the lock);
* fitness (eq. 18) and validity of every frame's estimate;
* the safety layer's clamp counts (the run file's attributes);
* for the turning face, the first angle at which the estimate is invalid or more than 20 mm
  from the true face centre.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vergence.record import RunFile

F64 = NDArray[np.float64]
LOCK_S = 0.5
"""The first half second (the GA locking on, the eyes converging) is not scored."""
MATCH_MM = 20.0
"""A turning face is still matched while its estimate is valid and within this of the truth."""
TURN_RATE = 0.35
TURN_MAX = 1.4


def _base(name: str, duration: float, seed: int, patient: dict[str, Any]) -> dict[str, Any]:
    return {
        "name": name,
        "system": "patient",
        "run": {"duration": duration, "seed": seed},
        "scene": {"width": 320, "height": 240},
        "tracker": {"kind": "face"},
        "record": {"every": 10, "save_frames": True},
        "patient": patient,
    }


def patient_jobs(quick: bool = False) -> list[tuple[str, dict[str, Any]]]:
    """(key, run config) of every patient job."""
    jobs = [("patient_side", _base("patient side to side", 7.5, 5, {"motion": "side_to_side"}))]
    for T in (30.0, 40.0):
        dur = 3.0 if quick else T + 2.0
        jobs.append(
            (
                f"patient_rot_T{T:.0f}",
                _base(f"patient rotating T={T:.0f}", dur, 6, {"motion": "rotating", "period": T}),
            )
        )
    jobs.append(
        (
            "patient_turn",
            _base(
                "patient turning face",
                4.5 if quick else 5.5,
                7,
                {
                    "motion": "turning",
                    "turn_rate": TURN_RATE,
                    "turn_max": TURN_MAX,
                    "start": 0.5 if quick else 1.0,
                },
            ),
        )
    )
    return jobs


@dataclass(frozen=True)
class GazeSeries:
    """One run's gaze and face: ticks (t, face y/z, gaze point y/z, error) and frames."""

    t: F64
    face: F64
    """(N, 3) true face centre (world)."""
    gaze: F64
    """(N, 3) gazing point (world): the mean of both cameras' image-centre points."""
    error_mm: F64
    frame_t: F64
    fitness: F64
    valid: F64
    clamps: int

    @property
    def scored(self) -> NDArray[np.bool_]:
        return np.asarray(self.t > LOCK_S)

    @property
    def rms_mm(self) -> float:
        return float(np.sqrt(np.mean(self.error_mm[self.scored] ** 2)))

    @property
    def peak_mm(self) -> float:
        return float(self.error_mm[self.scored].max())

    @property
    def frames_scored(self) -> NDArray[np.bool_]:
        return np.asarray(self.frame_t > LOCK_S)


def gaze_series(rf: RunFile) -> GazeSeries:
    tk = rf.tick
    g = 0.5 * (tk["gaze_right"] + tk["gaze_left"])
    face = tk["target_true"][:, :3]
    clamps = sum(
        int(np.sum(rf.attrs.get(k, 0))) for k in ("clamps_speed", "clamps_position", "clamps_torque")
    )
    return GazeSeries(
        t=tk["t"],
        face=face,
        gaze=g,
        error_mm=np.linalg.norm(g - face, axis=1) * 1e3,
        frame_t=rf.frame["t"],
        fitness=rf.frame["fitness"],
        valid=rf.frame["valid"],
        clamps=clamps,
    )


def stops_matching(
    rf: RunFile, start: float, rate: float = TURN_RATE, turn_max: float = TURN_MAX
) -> tuple[float | None, float]:
    """(angle in degrees at which the turning face stops being matched — the first frame
    after the turn began whose estimate is invalid or more than :data:`MATCH_MM` off — None
    if it never does; the largest angle reached)."""
    fr = rf.frame
    ang = np.degrees(np.clip((fr["t"] - start) * rate, 0.0, turn_max))
    err = np.linalg.norm(fr["est"][:, :3] - fr["true"][:, :3], axis=1) * 1e3
    bad = (fr["t"] > start) & ((fr["valid"] < 0.5) | ~(err <= MATCH_MM))
    idx = np.flatnonzero(bad)
    return (float(ang[idx[0]]) if idx.size else None), float(ang.max())


def valid_but_off(rf: RunFile, start: float) -> tuple[int, int]:
    """(frames after ``start`` whose estimate is valid yet more than :data:`MATCH_MM` from the
    true face centre, frames after ``start``): a wrong lock the evidence let through."""
    fr = rf.frame
    err = np.linalg.norm(fr["est"][:, :3] - fr["true"][:, :3], axis=1) * 1e3
    after = fr["t"] > start
    bad = after & (fr["valid"] > 0.5) & (err > MATCH_MM)
    return int(bad.sum()), int(after.sum())
