"""The projection / sampling kernel family every search model shares (compiled with numba).

A search model scores a pose by projecting points of its 3-D model into both images and
reading an image plane there (seed 001 eq. 1-7: ``I r_i = f(C ψ_M, M r_i)``). These are the
pieces, as small ``@njit`` functions that numba inlines into a model's own kernel:

* :func:`pose_rt` — row ``i`` of a pose array, ``(x, y, z, ε1, ε2, ε3)`` (η = sqrt(1 − |ε|²),
  |ε| clipped to 1) or ``(x, y, z, qw, qx, qy, qz)``, as a translation and a rotation matrix
  ``R = (η² − εᵀε) I + 2 ε εᵀ + 2 η S(ε)``;
* :func:`to_camera` — a point of Σ_ref in camera ``c``'s frame (OpenCV axes);
* :func:`distort` — OpenCV's radial-tangential lens model ``(k1, k2, p1, p2, k3)`` on
  normalised image coordinates; :func:`distort_affine` — the lens and its Jacobian at a
  point, to map a small patch (one ball's circles) through the lens at once;
* :func:`to_pixel` — normalised coordinates to pixels through camera ``c``'s lens and K;
* :func:`bilinear` — an image plane read at a sub-pixel point; a point whose 2x2 stencil
  leaves the image reads as "outside", so a model partly out of view neither gains nor loses
  there.

Camera arrays (:class:`CameraArrays`): ``rot`` (2, 3, 3) and ``t`` (2, 3) map Σ_ref to each
camera (0 = left, 1 = right), ``k`` (2, 4) = fx, fy, cx, cy, ``dist`` (2, 5) and
``has_dist`` (2,) the lens of each camera.

Lens distortion: the model points are distorted, the images are left as they are. Measured on
this 2-core machine, 640x480, one core, best of 40 (``benchmarks/rmga_acceptance.py``, part C):
the fitness kernel over 600 poses (a 60 x 10 frame) takes 1.0 ms without a lens and 1.1 ms
(+11 %) with each ball's circles put through the lens linearised at the ball's centre
(:func:`distort_affine`, what the marker's kernel does); every sampling point through the
exact lens model instead takes 6.2 ms; undistorting both images once per frame with
precomputed maps (``cv2.remap``, bilinear) takes 1.6 ms. Distorting the model is the cheaper
way by an order of magnitude, and it spares the sub-pixel refinement the resampling blur of
a remap; the exact per-point path (:func:`to_pixel`) is kept for the few thousand points of
that refinement.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.extending import intrinsic
from numpy.typing import NDArray

from vergence.vision.camera import StereoRig

F64 = NDArray[np.float64]
B1 = NDArray[np.bool_]


@dataclass(frozen=True)
class CameraArrays:
    """Both cameras of a :class:`StereoRig` as the contiguous arrays the kernels take."""

    rot: F64
    t: F64
    k: F64
    dist: F64
    has_dist: B1

    @classmethod
    def from_rig(cls, rig: StereoRig) -> CameraArrays:
        Tl, Tr = rig.T_left_ref, rig.T_right_ref
        return cls(
            rot=np.ascontiguousarray(np.stack([Tl[:3, :3], Tr[:3, :3]])),
            t=np.ascontiguousarray(np.stack([Tl[:3, 3], Tr[:3, 3]])),
            k=np.array([[c.fx, c.fy, c.cx, c.cy] for c in (rig.left, rig.right)]),
            dist=np.array([c.dist5 for c in (rig.left, rig.right)]),
            has_dist=np.array([any(c.dist5) for c in (rig.left, rig.right)]),
        )


@njit(cache=True, nogil=True, fastmath=True)
def eps_quat(ex: float, ey: float, ez: float) -> tuple[float, float, float, float]:  # pragma: no cover
    """(w, x, y, z) of the quaternion with vector part ε (|ε| clipped to 1, w ≥ 0), as
    :func:`vergence.spatial.eps_to_quat`."""
    e2 = ex * ex + ey * ey + ez * ez
    if e2 > 1.0:
        s = 1.0 / math.sqrt(e2)
        return 0.0, ex * s, ey * s, ez * s
    return math.sqrt(1.0 - e2), ex, ey, ez


@njit(cache=True, nogil=True, fastmath=True)
def pose_rt(poses: F64, i: int) -> tuple[float, ...]:  # pragma: no cover - compiled
    """(tx, ty, tz, r00, r01, r02, r10, r11, r12, r20, r21, r22) of pose row ``i``."""
    if poses.shape[1] == 6:
        qw, qx, qy, qz = eps_quat(poses[i, 3], poses[i, 4], poses[i, 5])
    else:
        qw = poses[i, 3]
        qx = poses[i, 4]
        qy = poses[i, 5]
        qz = poses[i, 6]
        s = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw *= s
        qx *= s
        qy *= s
        qz *= s
    return (
        poses[i, 0], poses[i, 1], poses[i, 2],
        1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy),
        2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx),
        2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy),
    )  # fmt: skip


@njit(cache=True, nogil=True, fastmath=True)
def apply_rt(
    rt: tuple[float, ...], x: float, y: float, z: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """A model point (Σ_M) in Σ_ref: ``R p + t`` with ``rt`` from :func:`pose_rt`."""
    return (
        rt[3] * x + rt[4] * y + rt[5] * z + rt[0],
        rt[6] * x + rt[7] * y + rt[8] * z + rt[1],
        rt[9] * x + rt[10] * y + rt[11] * z + rt[2],
    )


@njit(cache=True, nogil=True, fastmath=True)
def to_camera(
    rot: F64, t: F64, c: int, x: float, y: float, z: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """Point of Σ_ref in camera ``c``'s frame."""
    return (
        rot[c, 0, 0] * x + rot[c, 0, 1] * y + rot[c, 0, 2] * z + t[c, 0],
        rot[c, 1, 0] * x + rot[c, 1, 1] * y + rot[c, 1, 2] * z + t[c, 1],
        rot[c, 2, 0] * x + rot[c, 2, 1] * y + rot[c, 2, 2] * z + t[c, 2],
    )


@njit(cache=True, nogil=True, fastmath=True)
def distort_affine(
    d: F64, c: int, x: float, y: float
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    """:func:`distort` at (x, y) and its Jacobian: ``(xd, yd, j00, j01, j10, j11)``. A
    model samples a small patch (one ball) through ``xd + J (dx, dy)``: exact at the
    patch centre, second-order error ``~ ½ |∂²D| r²`` (≈ 0.3 px at the corner of a 640x480
    image with k1 = −0.27 for a 28 px ball, ≈ 0 near the centre)."""
    k1 = d[c, 0]
    k2 = d[c, 1]
    p1 = d[c, 2]
    p2 = d[c, 3]
    k3 = d[c, 4]
    r2 = x * x + y * y
    rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    drad = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3)
    xd = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    cross = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
    return (
        xd, yd,
        rad + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x, cross,
        cross, rad + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x,
    )  # fmt: skip


@njit(cache=True, nogil=True, fastmath=True)
def distort(d: F64, c: int, x: float, y: float) -> tuple[float, float]:  # pragma: no cover
    """OpenCV lens model on normalised coordinates (camera ``c``'s ``k1, k2, p1, p2, k3``)."""
    r = distort_affine(d, c, x, y)
    return r[0], r[1]


@njit(cache=True, nogil=True, fastmath=True)
def to_pixel(
    k: F64, d: F64, has_dist: B1, c: int, x: float, y: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Normalised (undistorted) coordinates → pixels of camera ``c``."""
    if has_dist[c]:
        x, y = distort(d, c, x, y)
    return k[c, 0] * x + k[c, 2], k[c, 1] * y + k[c, 3]


@njit(cache=True, nogil=True, fastmath=True)
def bilinear(img: NDArray[np.float32], u: float, v: float) -> tuple[bool, float]:  # pragma: no cover
    """``(inside, value)`` of ``img`` at the sub-pixel point (u, v) (pixel centres at
    integers); ``inside`` is False (value 0) where the 2x2 stencil leaves the image. (No NaN
    sentinel: the kernels are compiled with fastmath, which assumes there are none.)"""
    x0f = math.floor(u)
    y0f = math.floor(v)
    if not (x0f >= 0.0 and y0f >= 0.0 and x0f <= img.shape[1] - 2 and y0f <= img.shape[0] - 2):
        return False, 0.0
    x0 = int(x0f)
    y0 = int(y0f)
    ax = u - x0f
    ay = v - y0f
    top = img[y0, x0] + ax * (img[y0, x0 + 1] - img[y0, x0])
    bot = img[y0 + 1, x0] + ax * (img[y0 + 1, x0 + 1] - img[y0 + 1, x0])
    return True, top + ay * (bot - top)


if sys.byteorder != "little":  # pragma: no cover - every supported platform is
    raise ImportError("vergence's sampling kernels assume a little-endian CPU (pair_at)")


@intrinsic
def _pair_at(typingctx: Any, arr: Any, idx: Any) -> Any:  # pragma: no cover - compiled
    """``(arr[idx], arr[idx + 1])`` of a 1-D float32 array as ONE 8-byte load (any 4-byte
    alignment). In a vectorised loop this becomes one 64-bit gather for two neighbouring
    pixels of a bilinear stencil where two 32-bit gathers would be needed (the fitness
    kernel's second pass: two gathers per four samples and stencil row instead of four).
    No bounds check: the caller guarantees ``idx + 1 < arr.size`` (the padded score buffer of
    :class:`~vergence.vision.hue.fitness.FitnessContext`). The same float32 values as two
    plain reads (little-endian: the low half is ``arr[idx]``)."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.float32 and arr.ndim == 1
            and isinstance(idx, types.Integer)):
        return None
    sig = types.UniTuple(types.float32, 2)(arr, idx)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = builder.gep(ary.data, [args[1]], inbounds=True)
        i32, i64 = ir.IntType(32), ir.IntType(64)
        v = builder.load(builder.bitcast(ptr, i64.as_pointer()), align=4)
        lo = builder.bitcast(builder.trunc(v, i32), ir.FloatType())
        hi = builder.bitcast(builder.trunc(builder.lshr(v, ir.Constant(i64, 32)), i32),
                             ir.FloatType())
        return context.make_tuple(builder, signature.return_type, [lo, hi])

    return sig, codegen


pair_at: Callable[[NDArray[np.float32], Any], tuple[float, float]] = _pair_at  # type: ignore[assignment]
"""``(arr[idx], arr[idx + 1])`` in one 8-byte load, inside compiled code (:func:`_pair_at`)."""
