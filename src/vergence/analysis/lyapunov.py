"""Seed 002 Sect. IV numerically: its Lyapunov function along a recorded run.

Seed 002 proves the decoupled hand & eye-vergence loop stable with (eq. 28, scalar gains)::

    V = Δp_dEᵀ K_Pp Δp_dE + Δṗ_dEᵀ Δṗ_dE + K_Po ((η_dE − 1)² + ε_dEᵀ ε_dE) + ½ Δω_dEᵀ Δω_dE
        + Σ_c [ K_Pc ((η_dc − 1)² + ε_dcᵀ ε_dc) + ½ Δω_dcᵀ Δω_dc ]                    ≥ 0

and, along its closed loop (eq. 25-27: ``Δp̈ + K_Dp Δṗ + K_Pp Δp = 0`` and the like for the
hand's and the cameras' orientation, obtained with computed torque and acceleration-level
control, eq. 21-24)::

    V̇ = −2 K_Dp Δṗ_dEᵀ Δṗ_dE − K_Do Δω_dEᵀ Δω_dE − K_Dc Δω_dcᵀ Δω_dc  ≤ 0      (eq. 35)

Here ``Δp_dE = p_Ed − p_E`` (desired minus actual hand position), ``(η_dE, ε_dE)`` the
quaternion from the actual to the desired hand orientation (E ε_dE), ``Δω_dE = ω_Ed − ω_E``;
for each camera ``(η_dc, ε_dc)`` from its actual to its desired orientation (from the head
angles ``q_c`` and ``q_cd``, eq. 45) and ``Δω_dc`` the difference of their angular velocities.
The seed writes one camera term; the head has two cameras (common tilt), so both are summed.

:func:`evaluate` computes every term, ``V``, its numerical derivative and eq. 35's value from
plain signals; :func:`signals_from_run` builds the signals from a run file; :func:`check`
says whether ``V`` is non-increasing on the samples where the proof's assumptions hold.

Recording artefact found on the way (schemas 1-2): ``tick/hand`` is MuJoCo's site pose, which
``mj_step`` computes *before* integrating, so it lags ``tick/q`` by one physics step except at
frame ticks, where the loop's ``mj_forward`` refreshes it; differences across a frame tick are
therefore excluded.

What the proof assumes and a recorded run may break: (i) the desired pose is continuous —
ours comes from 30 Hz estimates and is held between frames, so ``V`` jumps at each new
estimate of a moving target; (ii) the closed loop is eq. 25-27 — today's hand law is
velocity-level (seed 000 eq. 3), whose servo injects the velocity error ``Δṗ`` in the first
~10-20 ms after the desired pose changes, so ``V`` rises briefly there; eq. 35's value holds
only for seed 002's acceleration-level controller; (iii) no saturation and no lost feedback.
:func:`proof_masks` keeps the samples where (i)-(iii) hold: valid feedback, no safety clamp,
and a settle time after the last change of the desired hand pose (for the hand's terms) or
head angles (for the cameras'). Eq. 25-27 are decoupled, so the proof makes each group
(hand; cameras) non-increasing by itself, and :func:`from_run` checks each.

From today's run files (schema 2):

* ``Δp_dE``, ``(η_dE, ε_dE)``: exact, from ``tick/hand_desired`` and ``tick/hand``;
* ``Δṗ_dE``, ``Δω_dE``: the actual hand velocity by central differences of ``tick/hand``; the
  desired pose's velocity as the recorded (held) desired pose's, i.e. zero between frames —
  the controller's own feed-forward velocity is not recorded;
* ``q_cd`` (desired head angles): reconstructed from ``frame/est_ref`` as the eye controller
  computes them (seed 001 eq. 15-17) from the estimate delivered ``tracker.latency_frames``
  frames later — not recorded;
* ``(η_dc, ε_dc)``, ``Δω_dc``: from ``tick/q``, ``tick/qd`` and ``q_cd`` with the head's
  kinematics (tilt about −x_E, pans about the tilted y, assets/pa10_head.xml).

To compute every term exactly the run file needs, per tick: the desired hand velocity the
controller uses (``hand_desired_velocity``, 6: linear, angular, world), the hand velocity
``J q̇`` (``hand_velocity``, 6), the desired head angles and their rate (``head_desired``,
``head_desired_rate``, 3 each), and for seed 002's controller the commanded accelerations.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from vergence.control.eye import desired_head_angles
from vergence.record import RunFile
from vergence.spatial import R_to_quat, quat_conj, quat_mul, quat_to_R, rot_x, rot_y

F64 = NDArray[np.float64]
B = NDArray[np.bool_]

#: A desired pose/angle that moves by less than this (m, rad, quaternion units) between two
#: samples counts as unchanged (rounding in the chain of transforms).
CHANGE_TOL = 1e-9


@dataclass(frozen=True)
class LyapunovGains:
    """Seed 002's scalar gains (eq. 25-28): K_Pp, K_Dp (position), K_Po, K_Do (hand
    orientation), K_Pc, K_Dc (cameras)."""

    kp_pos: float
    kd_pos: float
    kp_ori: float
    kd_ori: float
    kp_cam: float
    kd_cam: float

    @classmethod
    def from_config(cls, cfg: dict[str, object]) -> LyapunovGains:
        """From a run's ``[control]`` table. With seed 002's own law (``law = "seed002"``,
        eq. 25-27, the one the proof is about) its gains: K_Pp = K_Po ← accel_kp_pos,
        K_Dp = K_Do ← accel_kd_pos, K_Pc ← accel_eye_kp, K_Dc ← accel_eye_kd
        (:mod:`vergence.control.seed002` uses one pair for position and orientation). With
        the velocity-level laws (seeds 000/001): K_Pp ← kp_pos, K_Dp ← kv_pos, K_Po ← kp_ori,
        K_Do ← kv_ori, K_Pc ← eye_kp, K_Dc ← eye_kd; this mapping only names the weights of
        ``V`` (their units differ from seed 002's)."""
        c = cfg["control"]
        assert isinstance(c, dict)
        if c.get("law") == "seed002":
            kp, kd = float(c["accel_kp_pos"]), float(c["accel_kd_pos"])
            return cls(kp, kd, kp, kd, float(c["accel_eye_kp"]), float(c["accel_eye_kd"]))
        return cls(float(c["kp_pos"]), float(c["kv_pos"]), float(c["kp_ori"]), float(c["kv_ori"]),
                   float(c["eye_kp"]), float(c["eye_kd"]))


@dataclass(frozen=True)
class LyapunovSignals:
    """The error signals of eq. 28 at N samples (SI units). ``cam_*`` carry C cameras.
    Rows may be NaN (e.g. before the first estimate)."""

    t: F64
    dp: F64
    """(N, 3) Δp_dE = p_Ed − p_E."""
    dv: F64
    """(N, 3) Δṗ_dE."""
    q_err: F64
    """(N, 4) (η_dE, ε_dE): actual → desired hand orientation."""
    dw: F64
    """(N, 3) Δω_dE."""
    cam_q_err: F64
    """(N, C, 4) (η_dc, ε_dc) of each camera."""
    cam_dw: F64
    """(N, C, 3) Δω_dc of each camera."""
    hand_changed: B = field(default_factory=lambda: np.zeros(0, bool))
    """(N,) True where the desired hand pose moved since the previous sample."""
    head_changed: B = field(default_factory=lambda: np.zeros(0, bool))
    """(N,) True where the desired head angles moved since the previous sample."""
    hand_unreliable: B = field(default_factory=lambda: np.zeros(0, bool))
    """(N,) True where the hand velocity by differences is not a velocity (see
    :func:`signals_from_run`)."""


@dataclass(frozen=True)
class LyapunovTerms:
    t: F64
    terms: dict[str, F64]
    """``pos_p`` Δpᵀ K_Pp Δp, ``pos_v`` |Δṗ|², ``ori_p`` K_Po((η−1)²+|ε|²), ``ori_v`` ½|Δω|²,
    ``cam_p``, ``cam_v`` (summed over the cameras)."""
    V: F64
    Vdot: F64
    """dV/dt by central differences."""
    Vdot_eq35: F64
    """Eq. 35's right-hand side."""


def evaluate(s: LyapunovSignals, g: LyapunovGains) -> LyapunovTerms:
    """Eq. 28's terms, ``V``, ``dV/dt`` and eq. 35 along the signals."""
    def sq(a: F64) -> F64:
        return np.sum(a * a, axis=-1)

    ori = (s.q_err[:, 0] - 1.0) ** 2 + sq(s.q_err[:, 1:])
    cam = ((s.cam_q_err[..., 0] - 1.0) ** 2 + sq(s.cam_q_err[..., 1:])).sum(axis=1)
    terms = {
        "pos_p": g.kp_pos * sq(s.dp),
        "pos_v": sq(s.dv),
        "ori_p": g.kp_ori * ori,
        "ori_v": 0.5 * sq(s.dw),
        "cam_p": g.kp_cam * cam,
        "cam_v": 0.5 * sq(s.cam_dw).sum(axis=1),
    }
    V = sum(terms.values(), np.zeros_like(s.t))
    Vdot = np.gradient(V, s.t) if len(s.t) > 1 else np.zeros_like(V)
    eq35 = -2 * g.kd_pos * sq(s.dv) - g.kd_ori * sq(s.dw) - g.kd_cam * sq(s.cam_dw).sum(axis=1)
    return LyapunovTerms(s.t, terms, V, Vdot, eq35)


#: The groups of eq. 28 and eq. 35: each group's derivative is its own term of eq. 35
#: (eq. 25, 26, 27 are decoupled), so the proof makes each non-increasing by itself.
GROUPS = {"hand": ("pos_p", "pos_v", "ori_p", "ori_v"), "cameras": ("cam_p", "cam_v")}


def group_V(terms: LyapunovTerms, group: str) -> F64:
    """The sum of one group's terms (``"hand"``, ``"cameras"``) or all (``"all"``)."""
    keys = tuple(terms.terms) if group == "all" else GROUPS[group]
    return sum((terms.terms[k] for k in keys), np.zeros_like(terms.t))


@dataclass(frozen=True)
class Check:
    """V (or one group of it) along the samples where the proof's assumptions hold."""

    n_steps: int
    """Consecutive sample pairs inside the mask."""
    nonincreasing_fraction: float
    max_rel_increase: float
    """Largest ``(V[i+1] − V[i]) / V[i]`` over those pairs (≤ 0 when V never grows)."""
    V_first: float
    V_last: float


def check(V: F64, mask: B, rel_tol: float = 1e-6, abs_tol: float = 1e-12) -> Check:
    """Is ``V`` non-increasing between consecutive samples that are both in ``mask``?
    A step counts as non-increasing when ``V[i+1] ≤ V[i] (1 + rel_tol) + abs_tol``."""
    ok = mask & np.isfinite(V)
    pair = ok[:-1] & ok[1:]
    a, b = V[:-1][pair], V[1:][pair]
    if len(a) == 0:
        return Check(0, math.nan, math.nan, math.nan, math.nan)
    inc = (b - a) / np.maximum(a, abs_tol)
    nonincr = b <= a * (1 + rel_tol) + abs_tol
    idx = np.nonzero(ok)[0]
    return Check(len(a), float(nonincr.mean()), float(inc.max()), float(V[idx[0]]), float(V[idx[-1]]))


# --- from a run file --------------------------------------------------------------------------
def _head_rotation(tilt: F64, pan: F64) -> F64:
    """(N, 3, 3) orientation of a camera in the hand frame: tilt about −x_E, then pan about
    the tilted y (assets/pa10_head.xml); the camera's fixed axes conjugate it away."""
    return np.array([rot_x(-a) @ rot_y(b) for a, b in zip(tilt, pan, strict=True)])


def _head_omega(tilt: F64, dtilt: F64, dpan: F64) -> F64:
    """(N, 3) angular velocity of a camera in the hand frame: −x q̇8 + Rx(−q8) y q̇_pan."""
    y_tilted = np.stack([np.zeros_like(tilt), np.cos(tilt), -np.sin(tilt)], axis=1)
    return np.stack([-dtilt, np.zeros_like(tilt), np.zeros_like(tilt)], axis=1) + y_tilted * dpan[:, None]


def _rel_quat(Ra: F64, Rb: F64) -> F64:
    """(N, 4) quaternions of Raᵀ Rb (from a to b, in a's frame); NaN rows stay NaN."""
    out = np.full((len(Ra), 4), np.nan)
    for i, (a, b) in enumerate(zip(Ra, Rb, strict=True)):
        if np.isfinite(a).all() and np.isfinite(b).all():
            out[i] = R_to_quat(a.T @ b)
    return out


def _angular_velocity(t: F64, quats: F64) -> F64:
    """(N, 3) world angular velocity from sampled (w, x, y, z) quaternions by central
    differences: ω = 2 vec(q̇ q*)."""
    q = np.array([qq / np.linalg.norm(qq) if np.isfinite(qq).all() else qq for qq in quats])
    for i in range(1, len(q)):  # keep one hemisphere so differences are small
        if np.isfinite(q[i]).all() and np.isfinite(q[i - 1]).all() and q[i] @ q[i - 1] < 0:
            q[i] = -q[i]
    dq = np.gradient(q, t, axis=0)
    return np.array([2.0 * quat_mul(d, quat_conj(qq))[1:] if np.isfinite(d).all() else np.full(3, np.nan)
                     for d, qq in zip(dq, q, strict=True)])


def head_desired_from_frames(rf: RunFile) -> F64:
    """(N, 3) desired head angles q_8d, q_9d, q_10d at each recorded tick, as the eye
    controller computes them (seed 001 eq. 15-17) from the estimate it was delivered: at frame
    k the estimate of frame ``k − latency_frames`` (``frame/est_ref``), if valid with a fitness
    above the threshold, else the previous angles; zeros for the fixed head. NaN before the
    first delivered estimate. (Until the run file records ``head_desired``.)"""
    cfg = tomllib.loads(rf.config_toml)
    t = np.asarray(rf.tick["t"], dtype=np.float64)
    if cfg["robot"]["head"] == "fixed":
        return np.zeros((len(t), 3))
    lat = int(cfg["tracker"]["latency_frames"])
    l8 = float(cfg["scene"]["camera_half_baseline"])
    thr = float(cfg["control"]["fitness_threshold"])
    ft = np.asarray(rf.frame["t"], dtype=np.float64)
    est = np.asarray(rf.frame["est_ref"], dtype=np.float64)
    ok = (rf.frame["valid"] > 0.5) & (rf.frame["fitness"] >= thr) & np.isfinite(est).all(axis=1)
    per_frame = np.full((len(ft), 3), np.nan)
    cur = np.full(3, np.nan)
    for k in range(len(ft)):
        j = k - lat
        if j >= 0 and ok[j]:
            cur = desired_head_angles(est[j, :3], l8)
        per_frame[k] = cur
    k_of_tick = np.searchsorted(ft, t + 1e-9, side="right") - 1
    out = np.full((len(t), 3), np.nan)
    has = k_of_tick >= 0
    out[has] = per_frame[k_of_tick[has]]
    return out


def signals_from_run(rf: RunFile) -> LyapunovSignals:
    """The signals of eq. 28 from a run file (schema 2; see the module docstring for what is
    exact and what is reconstructed)."""
    t = np.asarray(rf.tick["t"], dtype=np.float64)
    hand = np.asarray(rf.tick["hand"], dtype=np.float64)
    des = np.asarray(rf.tick["hand_desired"], dtype=np.float64)
    dp = des[:, :3] - hand[:, :3]
    v_hand = np.gradient(hand[:, :3], t, axis=0)
    w_hand = _angular_velocity(t, hand[:, 3:])
    R_E = np.array([quat_to_R(q) for q in hand[:, 3:]])
    R_d = np.array([quat_to_R(q) if np.isfinite(q).all() else np.full((3, 3), np.nan) for q in des[:, 3:]])
    q_err = _rel_quat(R_E, R_d)
    valid_des: B = np.asarray(np.isfinite(des).all(axis=1))
    # the desired pose is held between estimates: its recorded velocity is zero there
    dv = np.where(valid_des[:, None], -v_hand, np.nan)
    dw = np.where(valid_des[:, None], -w_hand, np.nan)

    q = rf.joint_columns("q", "head")  # tilt, right pan, left pan
    qd = rf.joint_columns("qd", "head")
    q_cd = head_desired_from_frames(rf)
    cam_q, cam_w = [], []
    for pan in (1, 2):  # right camera (q9), left camera (q10)
        Ra = _head_rotation(q[:, 0], q[:, pan])
        Rd = _head_rotation(np.nan_to_num(q_cd[:, 0]), np.nan_to_num(q_cd[:, pan]))
        qe = _rel_quat(Ra, Rd)
        qe[~np.isfinite(q_cd).all(axis=1)] = np.nan
        cam_q.append(qe)
        w = -_head_omega(q[:, 0], qd[:, 0], qd[:, pan])  # desired angles held: q̇_cd = 0
        w[~np.isfinite(q_cd).all(axis=1)] = np.nan
        cam_w.append(w)
    hand_changed = np.zeros(len(t), bool)
    head_changed = np.zeros(len(t), bool)
    hand_changed[1:] = ~(np.abs(np.diff(des, axis=0)) <= CHANGE_TOL).all(axis=1)
    head_changed[1:] = ~(np.abs(np.diff(q_cd, axis=0)) <= CHANGE_TOL).all(axis=1)
    # the recorded hand pose is refreshed at frame ticks only (elsewhere it is the pose of the
    # physics step before): a difference across a frame tick is not a velocity
    ft = np.asarray(rf.frame["t"], dtype=np.float64)
    j = np.clip(np.searchsorted(ft, t), 0, max(len(ft) - 1, 0))
    at_frame = np.zeros(len(t), bool) if len(ft) == 0 else np.abs(ft[j] - t) < 1e-6
    unreliable = at_frame.copy()
    unreliable[1:] |= at_frame[:-1]
    unreliable[:-1] |= at_frame[1:]
    return LyapunovSignals(t, dp, dv, q_err, dw, np.stack(cam_q, axis=1), np.stack(cam_w, axis=1),
                           hand_changed, head_changed, unreliable)


def _since(t: F64, changed: B) -> F64:
    """Seconds since the last True in ``changed`` (inf before the first)."""
    last = np.where(changed, t, -np.inf)
    return t - np.maximum.accumulate(last)


def proof_masks(rf: RunFile, s: LyapunovSignals, settle_hand_s: float = 0.05,
                settle_eye_s: float = 0.01) -> dict[str, B]:
    """Samples where the proof's assumptions hold, per group and for all of ``V``: the group
    is defined, the feedback valid, the safety layer clamped nothing since the previous
    sample, and the group's desired (hand pose; head angles) has not moved for its settle
    time — an update's jump and the servo's acceleration transient after it lie outside the
    proof's continuous closed loop. 50 ms covers the arm's velocity-servo transient (measured:
    ~40 ms from rest), 10 ms the eyes'."""
    base = (rf.tick["valid"] > 0.5) & (rf.tick["clamps"] == 0)
    hand = (base & np.isfinite(s.dp).all(axis=1) & np.isfinite(s.q_err).all(axis=1)
            & np.isfinite(s.dv).all(axis=1) & ~s.hand_unreliable
            & (_since(s.t, s.hand_changed) >= settle_hand_s))
    cams = (base & np.isfinite(s.cam_q_err).all(axis=(1, 2)) & np.isfinite(s.cam_dw).all(axis=(1, 2))
            & (_since(s.t, s.head_changed) >= settle_eye_s))
    return {"hand": hand, "cameras": cams, "all": hand & cams}


def from_run(rf: RunFile, gains: LyapunovGains | None = None, settle_hand_s: float = 0.05,
             settle_eye_s: float = 0.01) -> tuple[LyapunovTerms, dict[str, B], dict[str, Check]]:
    """Eq. 28 along a run, the proof's masks and the checks of ``V`` non-increasing on them
    (per group, ``"hand"`` and ``"cameras"``, and ``"all"``)."""
    s = signals_from_run(rf)
    g = gains or LyapunovGains.from_config(tomllib.loads(rf.config_toml))
    terms = evaluate(s, g)
    masks = proof_masks(rf, s, settle_hand_s, settle_eye_s)
    return terms, masks, {k: check(group_V(terms, k), m) for k, m in masks.items()}
