"""RM-GA against the full search of the fitness on recorded frames (seed 000 Sect. 4-5).

For every snapshot a run file kept (``record.snapshots``), the stereo frame is rebuilt from
the stored images and rig, and the fitness F is computed over an ``E x`` × ``E z`` grid in
the hand frame at exposure, the other pose parameters fixed at their actual values (seed 000:
"with other pose parameters and θ1, θ2 fixed at actual values"). The table row then holds the
RM-GA's fitness and position (what the tracker output for that frame), the map's maximum
and where it lies — seed 000 Tables 1 and 2, columns (1)-(4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vergence.analysis.metrics import T_of
from vergence.record import RunFile
from vergence.spatial import R_to_quat, inv_T
from vergence.vision.camera import CameraIntrinsics, StereoRig
from vergence.vision.frame import StereoFrame
from vergence.vision.fullsearch import FullSearchMap, full_search

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class SnapshotRow:
    t: float
    ga_fitness: float
    max_fitness: float
    ga_position: F64
    """RM-GA position in the hand frame at exposure (m)."""
    peak_position: F64
    """Position of the full-search maximum (x, y fixed at the true y, z), hand frame (m)."""
    true_position: F64
    fmap: FullSearchMap


def snapshot_frame(rf: RunFile, k: int) -> StereoFrame:
    """The k-th snapshot as a StereoFrame with its rig at exposure."""
    left, right = rf.images[f"snap{k}_left"], rf.images[f"snap{k}_right"]
    al, ar = rf.image_attrs[f"snap{k}_left"], rf.image_attrs[f"snap{k}_right"]
    T_wr = np.asarray(al["T_world_ref"])
    cams = []
    for img, at in ((left, al), (right, ar)):
        K = np.asarray(at["K"])
        cams.append(CameraIntrinsics(img.shape[1], img.shape[0], K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
    rig = StereoRig(
        cams[0],
        cams[1],
        inv_T(T_wr) @ np.asarray(al["T_world_cam"]),
        inv_T(T_wr) @ np.asarray(ar["T_world_cam"]),
        T_wr,
    )
    return StereoFrame(float(al["t"]), left, right, rig, k)


def n_snapshots(rf: RunFile) -> int:
    return sum(1 for k in rf.images if k.startswith("snap") and k.endswith("_left"))


def analyse_snapshot(rf: RunFile, k: int, n: int = 301, half_range: float = 0.15) -> SnapshotRow:
    frame = snapshot_frame(rf, k)
    at = rf.image_attrs[f"snap{k}_left"]
    T_ref_M = inv_T(frame.rig.T_world_ref) @ T_of(np.asarray(at["true"]))
    true_p = T_ref_M[:3, 3]
    eps = R_to_quat(T_ref_M[:3, :3])[1:]  # ε of the true orientation in Σ_ref (w >= 0)
    base = np.concatenate([true_p, eps])
    ranges = [
        (true_p[0] - half_range, true_p[0] + half_range),
        (true_p[2] - half_range, true_p[2] + half_range),
    ]
    fmap = full_search(frame, ("x", "z"), ranges, n, base)
    est_ref = np.asarray(at["est_ref"])
    return SnapshotRow(
        t=frame.t,
        ga_fitness=float(at["fitness"]),
        max_fitness=fmap.peak_fitness,
        ga_position=est_ref[:3],
        peak_position=np.array([fmap.peak[0], true_p[1], fmap.peak[1]]),
        true_position=true_p,
        fmap=fmap,
    )


def analyse_run(rf: RunFile, n: int = 301) -> list[SnapshotRow]:
    return [analyse_snapshot(rf, k, n) for k in range(n_snapshots(rf))]
