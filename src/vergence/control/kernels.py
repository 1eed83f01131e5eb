"""The 1 kHz control tick's arithmetic, compiled (numba), with the same floats as NumPy.

Each kernel here does what a NumPy expression of the tick does (hand PBVS, seed 000 eq. 3-5 /
seed 001 eq. 9-12; the safety layer's clamps; the velocity PI servo, seed 000 eq. 6), in one
call instead of 20-60 small NumPy calls. They give the same bits as the NumPy code they stand
for, which stays in place as the reference (and the fallback where a kernel cannot be used):

* element-wise arithmetic is the same IEEE operations in the same order (no ``fastmath``:
  no fused multiply-adds, no reassociation);
* products (``@``, ``dot``) go to BLAS as NumPy's do (numba calls SciPy's BLAS; the small
  gemv/gemm/dot kernels sum in the same order, which ``tests/test_tick.py`` checks against
  NumPy on random inputs);
* the one linear solve of the damped pseudo-inverse calls **NumPy's own LAPACK**
  (``dgesv`` of the OpenBLAS that NumPy links, found beside NumPy and bound by name), on the
  column-major copies NumPy's ``np.linalg.solve`` makes. Numba's own ``np.linalg.solve``
  (SciPy's LAPACK) differs from NumPy's in the last bits on ~17 % of 6x6 damped systems, which
  would change every run file.

:data:`AVAILABLE` is False where NumPy's LAPACK cannot be found (another NumPy build, e.g.
one linked to MKL) or ``VERGENCE_NO_TICK_KERNELS`` is set; the callers then run their NumPy
code. Joint arrays are float64, C-contiguous 1-D unless said.

The kernels release the GIL (``nogil``) while they run: the tracker's thread may take it
then. Holding it instead measured no better (``benchmarks/speed_tick.py --rtf``, 4 paired
rounds: the RM-GA loop's real-time factor 2.67x median holding it, 2.86x releasing it).
"""

from __future__ import annotations

import ctypes
import glob
import math
import os

import numpy as np
from numba import njit, types
from numpy.typing import NDArray

F64 = NDArray[np.float64]

#: the symbol the compiled code calls for ``dgesv`` (bound to NumPy's LAPACK at import)
_GESV = "vergence_numpy_dgesv"
_GESV_NAMES = ("scipy_dgesv_64_", "dgesv_64_", "scipy_dgesv_", "dgesv_")


def _numpy_lapack_dgesv() -> tuple[int, bool] | None:
    """(address, 64-bit integers) of ``dgesv`` in the LAPACK NumPy's linalg uses, or None."""
    here = os.path.dirname(np.__file__)
    libs = sorted(glob.glob(os.path.join(here, os.pardir, "numpy.libs", "*openblas*.so*")))
    libs += sorted(glob.glob(os.path.join(here, ".dylibs", "*openblas*.dylib")))
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _GESV_NAMES:
            fn = getattr(lib, name, None)
            if fn is not None:
                return ctypes.cast(fn, ctypes.c_void_p).value or 0, "64_" in name
    return None


def _bind() -> bool:
    if os.environ.get("VERGENCE_NO_TICK_KERNELS"):
        return False
    found = _numpy_lapack_dgesv()
    if found is None or not found[0] or not found[1]:
        return False
    try:
        import llvmlite.binding as llvm

        llvm.add_symbol(_GESV, found[0])
    except Exception:  # pragma: no cover - no llvmlite
        return False
    return True


AVAILABLE = _bind()

_i = types.intp
# dgesv(N, NRHS, A, LDA, IPIV, B, LDB, INFO): every argument a pointer (ILP64 integers); the
# symbol is resolved when a kernel is compiled or loaded from numba's cache, so only where
# AVAILABLE (callers check it)
_dgesv = types.ExternalFunction(_GESV, types.void(_i, _i, _i, _i, _i, _i, _i, _i))


@njit(cache=True, nogil=True)
def solve_like_numpy(A, B):  # type: ignore[no-untyped-def]
    """``np.linalg.solve(A, B)`` for an (n, n) ``A`` and (n, m) ``B`` (C-contiguous): the
    same ``dgesv`` call on the same column-major copies. Returns (X, info); info > 0: A is
    singular (X is then garbage; the caller raises as NumPy would)."""
    n, m = B.shape
    a = np.empty((n, n))
    b = np.empty((m, n))
    for i in range(n):
        for j in range(n):
            a[j, i] = A[i, j]  # a in C order = A in Fortran order
        for j in range(m):
            b[j, i] = B[i, j]
    ints = np.empty(5, np.int64)
    ints[0] = n
    ints[1] = m
    ints[2] = n
    ints[3] = n
    ints[4] = 0
    ipiv = np.empty(max(n, 1), np.int64)
    _dgesv(ints[0:].ctypes.data, ints[1:].ctypes.data, a.ctypes.data,  # type: ignore[call-overload]
           ints[2:].ctypes.data, ipiv.ctypes.data, b.ctypes.data, ints[3:].ctypes.data,
           ints[4:].ctypes.data)
    X = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            X[i, j] = b[j, i]
    return X, ints[4]


@njit(cache=True, nogil=True)
def damped_solve(J, lam2):  # type: ignore[no-untyped-def]
    """``(J Jᵀ + λ² I)⁻¹ J`` (n, m) as :func:`vergence.control.hand.damped_pinv` computes it
    before its transpose; (X, info). info −2: J or λ² not finite (not solved: the caller
    runs NumPy's code, which decides what that gives)."""
    if not math.isfinite(lam2):
        return np.empty(J.shape), np.int64(-2)
    for v in J.flat:
        if not math.isfinite(v):
            return np.empty(J.shape), np.int64(-2)
    A = J @ J.T
    for i in range(A.shape[0]):
        A[i, i] += lam2
    return solve_like_numpy(A, J)


@njit(cache=True, nogil=True)
def _quat_error(Rc, Rd):  # type: ignore[no-untyped-def]
    """:func:`vergence.spatial.quat_error`: vector part of the quaternion of ``Rcᵀ Rd``
    (:func:`_quat`: Shepperd's method, then :func:`~vergence.spatial.quat_canonical`); and
    that quaternion's norm before normalising."""
    q, n = _quat(Rc.T @ Rd)
    return q[1:].copy(), n


@njit(cache=True, nogil=True)
def pbvs_command(T_W_E, T_W_Ed, J, qd, v_d, kp_pos, kv_pos, kp_ori, kv_ori, lam2):  # type: ignore[no-untyped-def]
    """:meth:`vergence.control.hand.HandPBVS.command` without the optional IK term:
    ``q̇_d = J⁺ [K_Pp e_p + K_Vp (ṙ_d − J_p q̇); K_Po W R_E Δε + K_Vo (ω_d − J_o q̇)]``
    (seed 000 eq. 3-5). Returns (q̇_d, info of the solve)."""
    R_E = T_W_E[:3, :3].copy()
    R_d = T_W_Ed[:3, :3].copy()
    deps, n = _quat_error(R_E, R_d)
    if not (n >= 1e-12 and math.isfinite(n)):  # quat_canonical would raise: let NumPy do it
        return np.zeros(J.shape[1]), np.int64(-1)
    e_o = R_E @ deps
    v_hand = J @ qd
    v = np.empty(6)
    for i in range(3):
        e_p = T_W_Ed[i, 3] - T_W_E[i, 3]
        v[i] = kp_pos * e_p + kv_pos * (v_d[i] - v_hand[i])
        v[3 + i] = kp_ori * e_o[i] + kv_ori * (v_d[3 + i] - v_hand[3 + i])
    X, info = damped_solve(J, lam2)
    return X.T @ v, info


@njit(cache=True, nogil=True)
def clamp_velocity_finite(cmd, q, q_lo, q_hi, qd_max, brake_gain, speed_clamps, position_clamps):  # type: ignore[no-untyped-def]
    """:meth:`vergence.control.safety.SafetyLayer.velocity` for finite ``cmd`` and ``q``:
    returns (the clamped command, number of entries changed), the per-joint counters
    incremented in place; (−, −1) and nothing counted if an entry of ``cmd`` or ``q`` is not
    finite (the caller's NumPy code handles those)."""
    n = cmd.shape[0]
    out = np.empty(n)
    for i in range(n):
        if not (math.isfinite(cmd[i]) and math.isfinite(q[i])):
            return out, -1
    changed = 0
    for i in range(n):
        hi = brake_gain * (q_hi[i] - q[i])
        hi = hi if hi > 0.0 else 0.0
        hi = hi if hi < qd_max[i] else qd_max[i]
        lo = brake_gain * (q[i] - q_lo[i])
        lo = lo if lo > 0.0 else 0.0
        lo = -(lo if lo < qd_max[i] else qd_max[i])
        c = cmd[i]
        o = c if c > lo else lo
        o = o if o < hi else hi
        out[i] = o
        if o != c:
            changed += 1
            if hi < qd_max[i] or lo > -qd_max[i]:
                position_clamps[i] += 1
            else:
                speed_clamps[i] += 1
    return out, changed


@njit(cache=True, nogil=True)
def pi_servo(qd_cmd, qd, integral, ksp, ksi, dt, tau_max):  # type: ignore[no-untyped-def]
    """:meth:`vergence.control.servo.VelocityPIServo.torque` with anti-windup:
    ``τ = K_SP e + K_SI (∫ e dt + e dt)``, integrating where |τ| < τ_max (seed 000 eq. 6).
    Returns (τ, the new integral)."""
    n = qd_cmd.shape[0]
    tau = np.empty(n)
    new = np.empty(n)
    for i in range(n):
        e = qd_cmd[i] - qd[i]
        t = ksp[i] * e + ksi[i] * (integral[i] + e * dt)
        tau[i] = t
        new[i] = integral[i] + (e * dt if abs(t) < tau_max[i] else 0.0)
    return tau, new


@njit(cache=True, nogil=True)
def clamp_torque(tau, tau_max, torque_clamps):  # type: ignore[no-untyped-def]
    """:meth:`vergence.control.safety.SafetyLayer.torque`: non-finite entries to 0, the rest
    within ±τ_max; returns (τ, non-finite count, clamped count); counters in place."""
    n = tau.shape[0]
    out = np.empty(n)
    bad = 0
    hit = 0
    for i in range(n):
        t = tau[i]
        if not math.isfinite(t):
            bad += 1
            t = 0.0
        m = tau_max[i]
        if t > m or t < -m:
            hit += 1
            torque_clamps[i] += 1
            t = t if t > -m else -m
            t = t if t < m else m
        out[i] = t
    return out, bad, hit


# --- the recorder's per-tick truth (vergence.recorder.Recorder.tick) --------------------------

@njit(cache=True, nogil=True)
def _quat(R):  # type: ignore[no-untyped-def]
    """:func:`vergence.spatial.R_to_quat` of a 3x3 (Shepperd's method, canonical w ≥ 0);
    (quaternion, its norm before normalising)."""
    m00, m01, m02 = R[0, 0], R[0, 1], R[0, 2]
    m10, m11, m12 = R[1, 0], R[1, 1], R[1, 2]
    m20, m21, m22 = R[2, 0], R[2, 1], R[2, 2]
    q = np.empty(4)
    tr = m00 + m11 + m22
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q[0] = 0.25 * s
        q[1] = (m21 - m12) / s
        q[2] = (m02 - m20) / s
        q[3] = (m10 - m01) / s
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q[0] = (m21 - m12) / s
        q[1] = 0.25 * s
        q[2] = (m01 + m10) / s
        q[3] = (m02 + m20) / s
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q[0] = (m02 - m20) / s
        q[1] = (m01 + m10) / s
        q[2] = 0.25 * s
        q[3] = (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q[0] = (m10 - m01) / s
        q[1] = (m02 + m20) / s
        q[2] = (m12 + m21) / s
        q[3] = 0.25 * s
    n = math.sqrt(np.dot(q, q))
    out = np.empty(4)
    neg = q[0] / n < 0
    for i in range(4):
        v = q[i] / n
        out[i] = -v if neg else v
    return out, n


@njit(cache=True, nogil=True)
def pose7_into(T, out):  # type: ignore[no-untyped-def]
    """:func:`vergence.recorder.pose7` of a 4x4 into ``out`` (7,); False if its rotation has
    no valid quaternion (the caller's NumPy code raises then)."""
    R = T[:3, :3].copy()
    q, n = _quat(R)
    if not (math.isfinite(n) and n >= 1e-12):
        return False
    for i in range(3):
        out[i] = T[i, 3]
    for i in range(4):
        out[3 + i] = q[i]
    return True


@njit(cache=True, nogil=True)
def _to_cam(T_wc, P):  # type: ignore[no-untyped-def]
    """:func:`vergence.spatial.transform_points` (``inv_T(T_wc)``, P) and ``inv_T``'s
    translation, in NumPy's memory layouts: (points in the camera, R_cw, t_cw)."""
    R = T_wc[:3, :3].copy()
    p = T_wc[:3, 3].copy()
    t_cw = R.T @ p  # inv_T's −Rᵀ p (Rᵀ in Fortran order as in NumPy; the sign is exact)
    for j in range(3):
        t_cw[j] = -t_cw[j]
    R_cw = R.T.copy()  # inv_T's out[:3, :3], C order inside a 4x4
    pts = P @ R_cw.T
    for i in range(pts.shape[0]):
        for j in range(3):
            pts[i, j] += t_cw[j]
    return pts, R_cw, t_cw


@njit(cache=True, nogil=True)
def _in_image(P, cam):  # type: ignore[no-untyped-def]
    """:meth:`CameraIntrinsics.project` then ``in_image(uv).all()``; ``cam``: fx, fy, cx, cy,
    width, height, k1, k2, p1, p2, k3, has_lens."""
    fx, fy, cx, cy, w, h = cam[0], cam[1], cam[2], cam[3], cam[4], cam[5]
    k1, k2, p1, p2, k3 = cam[6], cam[7], cam[8], cam[9], cam[10]
    for i in range(P.shape[0]):
        z = P[i, 2]
        if z <= 1e-3:  # behind the camera: NaN, not in the image
            return False
        x = P[i, 0] / z
        y = P[i, 1] / z
        if cam[11] != 0.0:
            r2 = x * x + y * y
            radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x, y = xd, yd
        u = fx * x + cx
        v = fy * y + cy
        if not (math.isfinite(u) and math.isfinite(v)):
            return False
        if not (u >= -0.5 and u <= w - 0.5 and v >= -0.5 and v <= h - 0.5):
            return False
    return True


@njit(cache=True, nogil=True)
def record_truth(T_M, points, normal, T_wc_r, T_wc_l, cam_r, cam_l, out):  # type: ignore[no-untyped-def]
    """The recorder's truth per tick (:meth:`vergence.recorder.Recorder.tick`): into ``out``
    (13,) the gaze points right, left (seed 002 eq. 50-52: each optical axis meets the plane
    through the target normal to ``normal``), the target origin in the right and left camera
    frames, and whether every model point is inside both images (1.0 / 0.0)."""
    Rm = T_M[:3, :3].copy()
    pm = T_M[:3, 3].copy()
    pts_w = points @ Rm.T
    for i in range(pts_w.shape[0]):
        for j in range(3):
            pts_w[i, j] += pm[j]
    nrm = normal.copy()
    seen = True
    for k in range(2):
        T_wc = T_wc_r if k == 0 else T_wc_l
        cam = cam_r if k == 0 else cam_l
        c = T_wc[:3, 3].copy()
        d = T_wc[:3, 2].copy()
        denom = np.dot(d, nrm)
        s = np.nan
        if abs(denom) > 1e-9:
            s = np.dot(pm - c, nrm) / denom
        pts_c, R_cw, t_cw = _to_cam(T_wc, pts_w)
        in_cam = R_cw @ pm
        for j in range(3):
            out[3 * k + j] = c[j] + s * d[j]
            out[6 + 3 * k + j] = in_cam[j] + t_cw[j]
        if seen:
            seen = _in_image(pts_c, cam)
    out[12] = 1.0 if seen else 0.0
