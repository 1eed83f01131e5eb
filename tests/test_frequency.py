"""Frequency response and trackability (seed 002 eq. 15, Sect. V Fig. 9-10; seed 001 Sect. 4)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vergence.analysis.frequency import (
    fit_sinusoid,
    phase_delay_s,
    response,
    steady_state_start,
    trackability,
    trackability_from_points,
    tracking_errors,
    wrap_phase,
)
from vergence.config import config_from_dict
from vergence.record import RunFile
from vergence.runner import run_config


@settings(max_examples=60, deadline=None)
@given(
    amp=st.floats(0.01, 2.0),
    phase=st.floats(-math.pi + 1e-3, math.pi),
    omega=st.floats(0.3, 20.0),
    offset=st.floats(-1.0, 1.0),
    seed=st.integers(0, 2**16),
)
def test_fit_sinusoid_recovers_amplitude_phase_offset(
    amp: float, phase: float, omega: float, offset: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    # three periods after a one-period discard, 200 Hz like the run files
    T = 2 * math.pi / omega
    t = np.arange(0.0, 4 * T, 0.005)
    noise = 0.01 * amp
    y = amp * np.sin(omega * t + phase) + offset + rng.normal(0.0, noise, t.shape)
    y[::37] = np.nan  # dropped samples (invalid estimates)
    t0 = steady_state_start(omega, float(t[-1]))
    f = fit_sinusoid(t, y, omega, t0)
    assert f.amplitude == pytest.approx(amp, rel=0.01)
    assert abs(wrap_phase(f.phase - phase)) < 0.01
    assert f.offset == pytest.approx(offset, abs=0.01 * amp + 1e-9)
    assert f.rms_residual == pytest.approx(noise, rel=0.25)
    assert f.n_samples == int(np.sum((t >= t0) & np.isfinite(y)))
    kept = t[(t >= t0) & np.isfinite(y)]
    assert f.periods_used == pytest.approx((kept[-1] - kept[0]) * omega / (2 * math.pi))
    assert 2.9 < f.periods_used <= 3.0  # three periods less the samples lost at the ends
    assert -math.pi < f.phase <= math.pi


def test_wrap_phase_interval() -> None:
    assert wrap_phase(math.pi) == pytest.approx(math.pi)
    assert wrap_phase(-math.pi) == pytest.approx(math.pi)
    assert wrap_phase(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_phase(-5 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_delayed_copy_lags_with_positive_delay() -> None:
    omega, delay = 2.0, 0.25
    t = np.arange(0.0, 10.0, 0.005)
    target = 0.2 * np.sin(omega * t)
    signal = 0.1 + 0.2 * np.sin(omega * (t - delay))
    ft, fs = fit_sinusoid(t, target, omega), fit_sinusoid(t, signal, omega)
    assert wrap_phase(fs.phase - ft.phase) == pytest.approx(-omega * delay, abs=1e-6)
    assert phase_delay_s(t, target, signal, omega) == pytest.approx(delay, abs=1e-6)
    assert phase_delay_s(t, signal, target, omega) == pytest.approx(-delay, abs=1e-6)


def test_steady_state_start_rejects_too_short_runs() -> None:
    assert steady_state_start(2.0, 10.0, 2) == pytest.approx(2 * math.pi)
    with pytest.raises(ValueError, match="discarding"):
        steady_state_start(0.5, 14.0, 1)  # 1.4 s left of a 12.6 s period
    with pytest.raises(ValueError):
        fit_sinusoid([0.0, 1.0], [0.0, 1.0], 1.0)


def test_trackability_synthetic() -> None:
    t = np.linspace(0.0, 5.0, 1001)
    on_axis = np.column_stack([np.zeros_like(t), np.zeros_like(t), 0.5 + 0.1 * np.sin(t)])
    assert trackability_from_points(t, on_axis) == 0.0
    const = np.tile([0.03, -0.04, 0.5], (len(t), 1))  # |(x, y)| / z = 0.05 / 0.5
    assert trackability_from_points(t, const) == pytest.approx(0.1)
    # the mean over time: half the time on axis, half at 0.1 → 0.05 (trapezoid on a step)
    step = on_axis.copy()
    step[t >= 2.5] = [0.03, -0.04, 0.5]
    assert trackability_from_points(t, step) == pytest.approx(0.05, abs=1e-3)
    assert trackability_from_points(t, step, t_start=2.5) == pytest.approx(0.1)
    behind = const.copy()
    behind[10, 2] = -0.1
    assert trackability_from_points(t, behind) == math.inf


def _lateral(tmp: Path, head: str, omega: float, duration: float) -> RunFile:
    cfg = config_from_dict({
        "run": {"duration": duration, "render": False},
        "robot": {"head": head},
        "target": {"trajectory": "lateral", "amplitude": 0.2, "omega": omega},
        "tracker": {"kind": "oracle"},
    })
    path = tmp / f"{head}.h5"
    run_config(cfg, path)
    return RunFile(path)


@pytest.fixture(scope="module")
def vergence_run(tmp_path_factory: pytest.TempPathFactory) -> RunFile:
    return _lateral(tmp_path_factory.mktemp("freq"), "eye_vergence", 2.0, 6.0)


@pytest.fixture(scope="module")
def fixed_run(tmp_path_factory: pytest.TempPathFactory) -> RunFile:
    # at ω = 2 the fixed head loses the marker; ω = 0.5 holds it (seed 002: lost above ~0.44)
    return _lateral(tmp_path_factory.mktemp("freq"), "fixed", 0.5, 14.0)


def test_target_against_itself(vergence_run: RunFile) -> None:
    r = response(vergence_run, "target", "y", 2.0)
    assert r.gain == pytest.approx(1.0, abs=1e-9)
    assert r.gain_db == pytest.approx(0.0, abs=1e-7)
    assert r.phase == pytest.approx(0.0, abs=1e-9)
    assert r.target_fit.amplitude == pytest.approx(0.2, rel=1e-6)
    assert r.discard_periods == 1 and r.t_start == pytest.approx(math.pi)


def test_eye_vergence_lateral_response(vergence_run: RunFile) -> None:
    rf = vergence_run
    for side in ("gaze_right", "gaze_left"):
        g = response(rf, side, "y", 2.0)  # type: ignore[arg-type]
        assert g.gain == pytest.approx(1.0, rel=0.15)
    hand = response(rf, "hand", "y", 2.0)
    assert hand.phase < 0 and hand.delay_s > 0
    # the cameras lag less than the hand (seed 002 Fig. 10)
    assert response(rf, "gaze_right", "y", 2.0).phase > hand.phase
    est = response(rf, "estimate", "y", 2.0)
    assert 0 < est.delay_s < 0.1  # vision latency: one 30 Hz frame and a bit
    t0 = hand.t_start
    eta_hand = trackability(rf, "hand", t0)
    for side in ("right", "left"):
        assert trackability(rf, side, t0) < eta_hand  # type: ignore[arg-type]
    errs = tracking_errors(rf, "y", t0)
    assert errs["estimate_valid_fraction"] == 1.0
    # the hand follows with gain < 1 and a lag: its error is about |1 - G e^{jφ}| · A
    expect = abs(1 - hand.gain * np.exp(1j * hand.phase)) * 0.2
    assert errs["hand_peak"] == pytest.approx(expect, rel=0.3)
    assert errs["estimate_rms"] < errs["hand_rms"]


def test_fixed_head_lateral_response(fixed_run: RunFile, vergence_run: RunFile) -> None:
    rf = fixed_run
    t = rf.tick["t"]
    assert rf.tick["in_view"].all()
    hand = response(rf, "hand", "y", 0.5, discard_periods=0.1)
    assert hand.phase < 0 and hand.gain == pytest.approx(1.0, rel=0.1)
    # cameras rigid on the hand: the gaze points follow the hand, not the target
    gaze = response(rf, "gaze_right", "y", 0.5, discard_periods=0.1)
    assert gaze.phase == pytest.approx(hand.phase, abs=0.05)
    assert phase_delay_s(t, rf.tick["target_true"][:, 1], rf.tick["hand"][:, 1], 0.5,
                         hand.t_start) == pytest.approx(hand.delay_s)
    # the verged eyes track better than the fixed cameras
    assert trackability(vergence_run, "right") < trackability(rf, "right")
