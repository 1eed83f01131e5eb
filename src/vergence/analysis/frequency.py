"""Frequency response and trackability of recorded runs (seed 002 Sect. III and V, seed 001 Sect. 4).

The seeds test the servo loop against a sinusoidal target:

* lateral: ``M0 x_M(t) = 0.2 sin(ωt)`` (seed 002 eq. 48), which is world ``y`` with the
  seeds' rotation :data:`vergence.sim.motion.R_SEED`;
* longitudinal: ``M0 z_M(t) = A − A cos(ωt)`` (seed 001 eq. 23), world ``−x``.

The end-effector position and the gaze points of the cameras (seed 002 eq. 50-52, recorded as
``tick/gaze_right``/``gaze_left``) are approximated as ``A sin(ωt + φ) + c`` (seed 002
Sect. V); the amplitude ratio ``20 log10(A_signal / A_target)`` and the phase ``φ`` give the
amplitude- and phase-frequency curves of seed 002 Fig. 9-10, and the phase as a time lag
gives the "phase delay" of seed 001's longitudinal table (Sect. 4).

Trackability (seed 002 eq. 15) is the time-averaged angle, as ``tan``, between a camera's
optical axis and the ray to the target:
``η = (1/T) ∫ sqrt((x/z)² + (y/z)²) dt`` with ``(x, y, z)`` the target in the camera frame.
It is 0 when the target stays on the optical axis; smaller is better.

Everything here is computed from the truth recorded in the run file (``tick/target_true``,
``tick/target_in_*``), never from what the tracker reported, except the ``"estimate"`` signal
and the estimate error, which are about the tracker.

Conventions: phases are in radians, wrapped to ``(−π, π]``; a negative phase difference
(signal minus target) is a lag, and :func:`phase_delay_s` turns it into a positive delay in
seconds. A phase only determines a delay modulo one period ``2π/ω``; the wrap picks the delay
in ``[−T/2, T/2)``.

Transients: the fits start at :func:`steady_state_start`, after ``discard_periods`` whole
periods of the target; :class:`FrequencyResponse` keeps ``discard_periods`` and ``t_start``
so that any table or figure made from it can (and should) state how many periods were
discarded.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vergence.analysis.metrics import T_of
from vergence.record import RunFile
from vergence.spatial import inv_T, quat_to_R

F64 = NDArray[np.float64]

Signal = Literal["hand", "gaze_right", "gaze_left", "estimate", "target"]
Axis = int | Literal["x", "y", "z"]

#: Recorded dataset (``tick/<name>``) and columns holding each signal's world position.
SIGNALS: dict[str, str] = {
    "hand": "hand",
    "gaze_right": "gaze_right",
    "gaze_left": "gaze_left",
    "estimate": "target_est",
    "target": "target_true",
}


def wrap_phase(phi: float) -> float:
    """Wrap an angle to ``(−π, π]``."""
    w = phi - 2.0 * math.pi * math.ceil((phi - math.pi) / (2.0 * math.pi))
    # guard the boundary against rounding (e.g. -π + 1e-16 must not become ≈ -π)
    return math.pi if w <= -math.pi else w


def _axis_index(axis: Axis) -> int:
    if isinstance(axis, str):
        if axis not in ("x", "y", "z"):
            raise ValueError(f"axis must be 0, 1, 2 or 'x', 'y', 'z', got {axis!r}")
        return "xyz".index(axis)
    if axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0, 1, 2 or 'x', 'y', 'z', got {axis!r}")
    return int(axis)


@dataclass(frozen=True)
class SineFit:
    """``y ≈ amplitude · sin(ωt + phase) + offset`` (seed 002 Sect. V).

    ``rms_residual``: RMS of the fit residual (same unit as ``y``); ``n_samples``: finite
    samples used; ``periods_used``: length of the fitted window in periods of ``ω``.
    """

    amplitude: float
    phase: float
    offset: float
    rms_residual: float
    n_samples: int
    periods_used: float


def fit_sinusoid(t: ArrayLike, y: ArrayLike, omega: float, t_start: float = 0.0) -> SineFit:
    """Least-squares fit of ``y ≈ a sin(ωt) + b cos(ωt) + c`` on the samples with
    ``t >= t_start`` (non-finite samples dropped); the seeds' ``sin(ωt + φ)`` form of seed 002
    Sect. V with ``A = hypot(a, b)`` and ``φ = atan2(b, a)`` wrapped to ``(−π, π]``.

    ``ω`` is known (the target's), so the fit is linear. Raises ``ValueError`` for ``ω <= 0``,
    mismatched shapes or fewer than 3 usable samples.
    """
    tt = np.asarray(t, dtype=np.float64).ravel()
    yy = np.asarray(y, dtype=np.float64).ravel()
    if tt.shape != yy.shape:
        raise ValueError(f"t and y need the same length, got {tt.shape} and {yy.shape}")
    if not (np.isfinite(omega) and omega > 0):
        raise ValueError(f"omega must be a positive angular frequency (rad/s), got {omega}")
    keep = (tt >= t_start) & np.isfinite(tt) & np.isfinite(yy)
    tt, yy = tt[keep], yy[keep]
    if len(tt) < 3:
        raise ValueError(f"need at least 3 finite samples at t >= {t_start}, got {len(tt)}")
    X = np.column_stack([np.sin(omega * tt), np.cos(omega * tt), np.ones_like(tt)])
    (a, b, c), *_ = np.linalg.lstsq(X, yy, rcond=None)
    resid = yy - X @ np.array([a, b, c])
    return SineFit(
        amplitude=float(math.hypot(a, b)),
        phase=wrap_phase(float(math.atan2(b, a))),
        offset=float(c),
        rms_residual=float(np.sqrt(np.mean(resid**2))),
        n_samples=len(tt),
        periods_used=float((tt[-1] - tt[0]) * omega / (2.0 * math.pi)),
    )


def steady_state_start(omega: float, duration: float, discard_periods: float = 1) -> float:
    """Start time of the steady-state fit window: ``discard_periods`` periods ``2π/ω`` are
    dropped as transient (seed 002 Fig. 9-10 and seed 001 Sect. 4 report steady-state
    amplitude and phase). Reports made from the fit should state ``discard_periods``.

    Raises ``ValueError`` if fewer than half a period of ``duration`` would remain, which is
    too little to separate amplitude from offset reliably.
    """
    if not (np.isfinite(omega) and omega > 0):
        raise ValueError(f"omega must be positive, got {omega}")
    if discard_periods < 0:
        raise ValueError(f"discard_periods must be >= 0, got {discard_periods}")
    period = 2.0 * math.pi / omega
    start = float(discard_periods) * period
    if duration - start < 0.5 * period:
        raise ValueError(
            f"a {duration:g} s run at ω = {omega:g} rad/s (period {period:.3g} s) leaves "
            f"{max(duration - start, 0.0):.3g} s after discarding {discard_periods:g} periods; "
            "run longer or discard fewer periods"
        )
    return start


def phase_delay_s(t: ArrayLike, target: ArrayLike, signal: ArrayLike, omega: float,
                  t_start: float = 0.0) -> float:
    """Time lag (s) of ``signal`` behind ``target`` from their fitted phases:
    ``−(φ_signal − φ_target) / ω`` with the phase difference wrapped to ``(−π, π]``, so a
    delayed copy gives a positive delay (the "phase delay" of seed 001 Sect. 4's
    longitudinal table). Only defined modulo one period ``2π/ω``."""
    ft = fit_sinusoid(t, target, omega, t_start)
    fs = fit_sinusoid(t, signal, omega, t_start)
    return -wrap_phase(fs.phase - ft.phase) / omega


@dataclass(frozen=True)
class FrequencyResponse:
    """Response of one recorded signal to the target along one world axis.

    ``gain = A_signal / A_target`` and ``gain_db = 20 log10(gain)`` (seed 002 Fig. 9);
    ``phase = φ_signal − φ_target`` in ``(−π, π]`` rad, negative = lag (seed 002 Fig. 10);
    ``delay_s = −phase / ω``. The fits use ``t >= t_start``, after ``discard_periods``
    periods of transient.
    """

    signal: str
    axis: int
    omega: float
    gain: float
    gain_db: float
    phase: float
    delay_s: float
    t_start: float
    discard_periods: float
    signal_fit: SineFit
    target_fit: SineFit


def _positions(rf: RunFile, signal: str) -> F64:
    if signal not in SIGNALS:
        raise ValueError(f"unknown signal {signal!r}; use one of {', '.join(SIGNALS)}")
    return np.asarray(rf.tick[SIGNALS[signal]][:, :3], dtype=np.float64)


def response(rf: RunFile, signal: Signal, axis: Axis, omega: float,
             discard_periods: float = 1) -> FrequencyResponse:
    """Gain and phase of ``signal`` against the true target along world ``axis``
    (seed 002 Sect. V, Fig. 9-10; seed 001 Sect. 4).

    ``signal``: ``"hand"`` (``tick/hand`` position), ``"gaze_right"``/``"gaze_left"``
    (gaze points, seed 002 eq. 50-52), ``"estimate"`` (``tick/target_est``, NaN rows of
    invalid estimates dropped) or ``"target"`` (``tick/target_true``; gain 1, phase 0).
    Positions are compared as recorded: the fitted offset absorbs constant separations such
    as the hand's 545 mm stand-off from the marker.
    """
    ax = _axis_index(axis)
    t = np.asarray(rf.tick["t"], dtype=np.float64)
    duration = float(t[-1])
    t0 = steady_state_start(omega, duration, discard_periods)
    ft = fit_sinusoid(t, _positions(rf, "target")[:, ax], omega, t0)
    fs = fit_sinusoid(t, _positions(rf, signal)[:, ax], omega, t0)
    if ft.amplitude <= 0:
        raise ValueError(f"the target does not move along axis {ax} at ω = {omega:g} rad/s")
    gain = fs.amplitude / ft.amplitude
    phase = wrap_phase(fs.phase - ft.phase)
    return FrequencyResponse(
        signal=signal, axis=ax, omega=float(omega), gain=gain,
        gain_db=20.0 * math.log10(gain) if gain > 0 else -math.inf,
        phase=phase, delay_s=-phase / omega, t_start=t0,
        discard_periods=float(discard_periods), signal_fit=fs, target_fit=ft,
    )


def trackability_from_points(t: ArrayLike, p: ArrayLike, t_start: float | None = None) -> float:
    """Seed 002 eq. 15: ``η = (1/T) ∫ sqrt((x/z)² + (y/z)²) dt`` for target positions ``p``
    (N, 3) in a frame whose ``z`` is the viewing direction, sampled at times ``t`` (N,).

    The integral is trapezoidal over the samples with ``t >= t_start`` (all if ``None``) and
    ``T`` is the time they span. Non-finite rows are dropped. A target at or behind the
    image plane (``z <= 0``) cannot be observed and makes ``η = inf``.
    """
    tt = np.asarray(t, dtype=np.float64).ravel()
    P = np.asarray(p, dtype=np.float64)
    if P.shape != (len(tt), 3):
        raise ValueError(f"p must be (N, 3) for N = {len(tt)} times, got {P.shape}")
    keep = np.isfinite(tt) & np.isfinite(P).all(axis=1)
    if t_start is not None:
        keep &= tt >= t_start
    tt, P = tt[keep], P[keep]
    if len(tt) < 2 or tt[-1] <= tt[0]:
        raise ValueError("need at least two finite samples spanning a positive time")
    z = P[:, 2]
    if np.any(z <= 0):
        return math.inf
    f = np.hypot(P[:, 0] / z, P[:, 1] / z)
    integral = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(tt)))
    return integral / float(tt[-1] - tt[0])


def target_in_hand(rf: RunFile) -> F64:
    """True marker origin in the end-effector frame Σ_E, ``E p_M = (W T_E)^-1 W p_M``
    (N, 3); NaN rows where the hand or target pose is not finite."""
    hand = np.asarray(rf.tick["hand"], dtype=np.float64)
    tgt = np.asarray(rf.tick["target_true"], dtype=np.float64)
    out = np.full((len(hand), 3), np.nan)
    for i, (h, m) in enumerate(zip(hand, tgt, strict=True)):
        if np.isfinite(h).all() and np.isfinite(m[:3]).all():
            R = quat_to_R(h[3:])
            out[i] = R.T @ (m[:3] - h[:3])
    return out


def trackability(rf: RunFile, which: Literal["right", "left", "hand"],
                 t_start: float | None = None) -> float:
    """Trackability η (seed 002 eq. 15) of the right or left camera (true marker origin in
    that camera's OpenCV frame, ``tick/target_in_right``/``left``) or of the end-effector
    (``which="hand"``: the marker in Σ_E, whose ``z`` is the hand's viewing direction; this is
    also the fixed-camera system's value in seed 002 Fig. 8). Smaller is better.

    For the hand, the desired relation's lateral offset (``Ed y_M = −100 mm`` at 545 mm by
    default) is part of ``η``: with perfect servoing it stays near ``0.1 / 0.545``.
    """
    t = np.asarray(rf.tick["t"], dtype=np.float64)
    if which in ("right", "left"):
        p = np.asarray(rf.tick[f"target_in_{which}"], dtype=np.float64)
    elif which == "hand":
        p = target_in_hand(rf)
    else:
        raise ValueError(f"which must be 'right', 'left' or 'hand', got {which!r}")
    return trackability_from_points(t, p, t_start)


def tracking_errors(rf: RunFile, axis: Axis, t_start: float = 0.0) -> dict[str, float]:
    """RMS and peak (max |·|) errors along world ``axis`` from ``t_start`` on (metres):

    * ``estimate_rms``/``estimate_peak``: ``W p_M(estimate) − W p_M(true)``, over the rows
      with a valid estimate (``estimate_valid_fraction`` says how many those are);
    * ``hand_rms``/``hand_peak``: ``W x_E − W x_Ed`` with ``W T_Ed = W T_M(true) (Ed T_M)^-1``
      (seed 000 eq. 15), i.e. where the hand is against where the desired relation
      (``control.desired_relation`` of the run's config) puts it for the TRUE target;
    * ``hand_dist_rms``/``hand_dist_peak``: the same as a 3-D distance.
    """
    from vergence.sim.motion import pose_from_vector

    ax = _axis_index(axis)
    t = np.asarray(rf.tick["t"], dtype=np.float64)
    sel = t >= t_start
    if not sel.any():
        raise ValueError(f"no recorded ticks at t >= {t_start}")
    true7 = np.asarray(rf.tick["target_true"], dtype=np.float64)[sel]
    est = np.asarray(rf.tick["target_est"], dtype=np.float64)[sel, :3]
    hand = np.asarray(rf.tick["hand"], dtype=np.float64)[sel, :3]

    e_est = est[:, ax] - true7[:, ax]
    e_est = e_est[np.isfinite(e_est)]

    T_Ed_M = pose_from_vector(tomllib.loads(rf.config_toml)["control"]["desired_relation"])
    T_M_Ed = inv_T(T_Ed_M)
    want = np.array([(T_of(m) @ T_M_Ed)[:3, 3] for m in true7])
    d = hand - want

    def rms(x: F64) -> float:
        return float(np.sqrt(np.mean(x**2))) if len(x) else math.nan

    def peak(x: F64) -> float:
        return float(np.max(np.abs(x))) if len(x) else math.nan

    dist = np.linalg.norm(d, axis=1)
    return {
        "estimate_rms": rms(e_est), "estimate_peak": peak(e_est),
        "estimate_valid_fraction": float(len(e_est) / len(true7)),
        "hand_rms": rms(d[:, ax]), "hand_peak": peak(d[:, ax]),
        "hand_dist_rms": rms(dist), "hand_dist_peak": peak(dist),
    }
