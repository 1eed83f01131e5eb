"""Scenarios of the RM-GA acceptance checks, shared by tests/test_rmga_closed_loop.py and
benchmarks/rmga_accuracy.py: run configs, distractor layout, and per-frame errors from run
files (measured against the recorded truth; the tracker never sees it)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from vergence.config import RunConfig, config_from_dict
from vergence.record import RunFile

#: "locked on": 3-D position error below 20 mm
LOCK_M = 0.020

#: 40 mm boxes in the marker balls' colours, 0.3 m behind the marker (world -x) and
#: 0.15-0.2 m beside, above and below it: inside both views once the head verges.
#: Rows are [x, y, z, r, g, b] (world metres, colour 0..1) as in ``scene.distractors``.
DISTRACTORS = [
    [-1.735, 0.15, 0.44, 0.85, 0.05, 0.05],
    [-1.735, -0.15, 0.44, 0.05, 0.70, 0.05],
    [-1.735, 0.0, 0.64, 0.05, 0.05, 0.85],
    [-1.735, 0.0, 0.24, 0.85, 0.05, 0.05],
]


def rmga_config(duration: float, seed: int = 0, **sections: dict[str, Any]) -> RunConfig:
    """An RM-GA closed-loop run (rendering on, no saved images) with section overrides."""
    d: dict[str, Any] = {
        "run": {"duration": duration, "seed": seed, "render": True},
        "tracker": {"kind": "rmga"},
        "record": {"save_frames": False},
    }
    for k, v in sections.items():
        d.setdefault(k, {}).update(v)
    return config_from_dict(d)


def frame_errors(rf: RunFile) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(3-D error, depth error) per vision frame in metres; NaN where the estimate is invalid.
    Depth is along the hand's z, which is world −x in the seeds' geometry."""
    est, true = rf.frame["est"][:, :3], rf.frame["true"][:, :3]
    return np.linalg.norm(est - true, axis=1), np.abs(est[:, 0] - true[:, 0])
