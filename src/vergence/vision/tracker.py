"""The pose-tracker protocol: a stereo frame in, a pose estimate out.

A tracker sees images and the camera rig only — never ground truth. (The oracle
source, used for controller studies, is the one documented exception: it is built
with an explicit truth channel and says so in its name.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from vergence.spatial import quat_to_R
from vergence.vision.frame import StereoFrame

F64 = NDArray[np.float64]

#: Below this fitness the seeds cut visual feedback (seed 000 Sect. 4).
FITNESS_THRESHOLD = 0.1


@dataclass(frozen=True)
class PoseEstimate:
    """Estimated target pose in the frame's reference frame Σ_ref (the hand frame Σ_E).

    ``position`` in metres, ``quat`` (w, x, y, z). ``valid`` False means the
    controllers must not use it (feedback cut). ``t`` is the exposure time of the
    frame it was computed from. ``reason`` says why an estimate is invalid (e.g.
    "blue ball not seen in the right image"), "" when it is valid.
    """

    t: float
    position: F64
    quat: F64
    fitness: float
    valid: bool
    reason: str = ""

    @property
    def T_ref_target(self) -> F64:
        T = np.eye(4)
        T[:3, :3] = quat_to_R(self.quat)
        T[:3, 3] = self.position
        return T

    @staticmethod
    def invalid(t: float, reason: str = "invalid") -> PoseEstimate:
        return PoseEstimate(t, np.full(3, np.nan), np.array([1.0, 0, 0, 0]), 0.0, False, reason)


@runtime_checkable
class PoseTracker(Protocol):
    """Anything that turns stereo frames into pose estimates.

    A tracker whose ``update`` reads nothing but the frame and its own state may say so with
    a class attribute ``off_thread = True``: the closed loop then tracks on a second thread
    while it runs the control ticks (see :mod:`vergence.runner`). Without it (the oracle,
    which reads the scene's truth) the loop calls ``update`` on its own thread.
    """

    name: str

    def reset(self, seed: int | None = None) -> None:
        """Forget the past (e.g. start from a fresh random GA population)."""

    def update(self, frame: StereoFrame) -> PoseEstimate:
        """Estimate the target pose seen in ``frame``; must not raise on a bad view."""
        ...
