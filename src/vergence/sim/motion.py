"""Target trajectories: the pose of the marker Σ_M in the world as a function of time.

Every trajectory is an offset of the marker from its initial pose Σ_M0, expressed in Σ_M0
(so "along the cameras' depth" is the marker's z axis when it faces the cameras):

* ``static``;
* ``longitudinal``: ``M0 z_M(t) = A − A cos(ωt)`` (seed 001 eq. 23, A = 150 mm) or, with
  ``sign = -1``, ``−A + A cos(ωt)`` (seed 000 eq. 17);
* ``lateral``: ``M0 x_M(t) = A sin(ωt)`` (seed 002 eq. 48, A = 200 mm);
* ``path``: a user-given sampled path (times, offsets), linearly interpolated, held at the ends.

A ``hide`` window moves the marker far out of every view (used to test losing the target).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vergence.spatial import make_T

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class TargetMotion:
    """``T0``: ``W T_M0``; ``kind``: static | longitudinal | lateral | path."""

    T0: F64
    kind: str = "static"
    amplitude: float = 0.150
    omega: float = 0.628
    sign: float = 1.0
    path_t: F64 | None = None
    path_xyz: F64 | None = None
    hide: tuple[float, float] | None = None
    hide_offset: tuple[float, float, float] = (0.0, -3.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in ("static", "longitudinal", "lateral", "path"):
            raise ValueError(
                f"unknown trajectory kind {self.kind!r}; use static, longitudinal, lateral or path"
            )
        if self.kind == "path":
            if self.path_t is None or self.path_xyz is None:
                raise ValueError("a 'path' trajectory needs path_t (N,) and path_xyz (N, 3)")
            t = np.asarray(self.path_t, dtype=np.float64)
            p = np.asarray(self.path_xyz, dtype=np.float64)
            if t.ndim != 1 or p.shape != (len(t), 3) or len(t) < 2:
                raise ValueError(f"path needs N>=2 times and (N, 3) offsets, got {t.shape}, {p.shape}")
            if not (np.all(np.diff(t) > 0) and np.isfinite(p).all()):
                raise ValueError("path times must increase strictly and offsets must be finite")

    def offset(self, t: float) -> F64:
        """Offset of Σ_M from Σ_M0 in Σ_M0 coordinates (metres)."""
        o = np.zeros(3)
        w, a = self.omega, self.amplitude
        if self.kind == "longitudinal":
            o[2] = self.sign * (a - a * np.cos(w * t))
        elif self.kind == "lateral":
            o[0] = a * np.sin(w * t)
        elif self.kind == "path":
            assert self.path_t is not None and self.path_xyz is not None
            for k in range(3):
                o[k] = np.interp(t, self.path_t, self.path_xyz[:, k])
        if self.hide is not None and self.hide[0] <= t < self.hide[1]:
            o = o + np.asarray(self.hide_offset)
        return o

    def pose(self, t: float) -> F64:
        """``W T_M(t)``."""
        T = self.T0.copy()
        T[:3, 3] = self.T0[:3, 3] + self.T0[:3, :3] @ self.offset(t)
        return T

    def hidden(self, t: float) -> bool:
        return self.hide is not None and self.hide[0] <= t < self.hide[1]


# --- the seeds' experiment geometry ------------------------------------------------------

#: Rotation shared by W T_E0 and W T_M0 in seed 001 eq. 21-22 (hand and marker z along −x_W).
R_SEED = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def seed_T_E0(z: float = 0.440) -> F64:
    """``W T_E0`` of seed 001 eq. 21 (z = 440 mm; seed 000 eq. 14 uses 450 mm)."""
    return make_T(R_SEED, [-0.890, 0.0, z])


def seed_T_M0(z: float = 0.440) -> F64:
    """``W T_M0`` of seed 001 eq. 22."""
    return make_T(R_SEED, [-1.435, 0.0, z])


def pose_from_vector(v: ArrayLike) -> F64:
    """``[x, y, z, ε1, ε2, ε3]`` (m, quaternion vector part) to a 4x4 transform."""
    from vergence.spatial import eps_to_quat, quat_to_R

    a = np.asarray(v, dtype=np.float64)
    if a.shape != (6,) or not np.isfinite(a).all():
        raise ValueError(f"pose vector must be 6 finite numbers [x, y, z, e1, e2, e3], got {a}")
    return make_T(quat_to_R(eps_to_quat(a[3:])), a[:3])
