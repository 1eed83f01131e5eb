"""Joint position, speed and torque limits of the PA-10 + head (10 joints).

Position and torque limits are read from the MJCF model (single source of truth); speed
limits are the PA-10's published figures (about 1, 1, 2, 2, 2, 2π, 2π rad/s) and, for the
head, an assumed 2π rad/s for the block-camera pan/tilt motors.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.sim.scene import ALL_JOINTS

F64 = NDArray[np.float64]

PA10_SPEED_LIMITS = (1.0, 1.0, 2.0, 2.0, 2.0, 2 * np.pi, 2 * np.pi)
HEAD_SPEED_LIMITS = (2 * np.pi, 2 * np.pi, 2 * np.pi)


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, arrays of length 10 in vergence's joint order."""

    q_min: F64
    q_max: F64
    qd_max: F64
    tau_max: F64

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> JointLimits:
        qmin, qmax, tmax = [], [], []
        for i, name in enumerate(ALL_JOINTS):
            j = model.joint(name)
            qmin.append(float(j.range[0]))
            qmax.append(float(j.range[1]))
            tmax.append(float(model.actuator(f"m{i + 1}").ctrlrange[1]))
        return cls(
            np.array(qmin),
            np.array(qmax),
            np.array(PA10_SPEED_LIMITS + HEAD_SPEED_LIMITS, dtype=np.float64),
            np.array(tmax),
        )
