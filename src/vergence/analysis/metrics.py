"""Metrics computed from run files (never from the tracker's own view)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vergence.record import RunFile
from vergence.spatial import inv_T, make_T, quat_to_R
from vergence.vision.camera import CameraIntrinsics

F64 = NDArray[np.float64]


def T_of(p7: F64) -> F64:
    return make_T(quat_to_R(p7[3:]), p7[:3])


def hand_error(rf: RunFile, i: int = -1) -> tuple[float, float]:
    """(position error m, angle error rad) of the hand against the desired relation, using the
    true target pose: ``E T_M(true)`` vs ``Ed T_M`` at tick ``i``."""
    import tomllib

    from vergence.sim.motion import pose_from_vector

    cfg = tomllib.loads(rf.config_toml)
    T_Ed_M = pose_from_vector(cfg["control"]["desired_relation"])
    T_E_M = inv_T(T_of(rf.tick["hand"][i])) @ T_of(rf.tick["target_true"][i])
    D = T_E_M @ inv_T(T_Ed_M)
    ang = float(np.arccos(np.clip((np.trace(D[:3, :3]) - 1) / 2, -1, 1)))
    return float(np.linalg.norm(T_E_M[:3, 3] - T_Ed_M[:3, 3])), ang


def intrinsics_of(rf: RunFile) -> CameraIntrinsics:
    import tomllib

    sc = tomllib.loads(rf.config_toml)["scene"]
    return CameraIntrinsics.from_fov(int(sc["width"]), int(sc["height"]), float(sc["hfov_deg"]))


def pixel_offsets(rf: RunFile, i: int = -1) -> tuple[F64, F64]:
    """Image offset (px) of the true marker origin from each image centre (left, right) at
    recorded tick ``i``."""
    intr = intrinsics_of(rf)
    c = np.array([intr.cx, intr.cy])
    return tuple(intr.project(rf.tick[f"target_in_{s}"][i][None, :])[0] - c  # type: ignore[return-value]
                 for s in ("left", "right"))
