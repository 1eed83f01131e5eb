"""Seed 002 Sect. IV's Lyapunov function (vergence.analysis.lyapunov): exact on the proof's own
closed loop, and evaluated from the run file of a real run."""

from __future__ import annotations

import numpy as np
import pytest

from vergence.analysis.frequency import target_in_hand
from vergence.analysis.lyapunov import (
    LyapunovGains,
    LyapunovSignals,
    check,
    evaluate,
    from_run,
    group_V,
    head_desired_from_frames,
)
from vergence.config import config_from_dict
from vergence.control.eye import desired_head_angles
from vergence.record import RunFile
from vergence.runner import run_config
from vergence.spatial import skew

G = LyapunovGains(kp_pos=9.0, kd_pos=4.0, kp_ori=16.0, kd_ori=6.0, kp_cam=50.0, kd_cam=12.0)


def closed_loop(g: LyapunovGains, T: float = 3.0, dt: float = 1e-3) -> LyapunovSignals:
    """Integrate seed 002 eq. 25-27 (RK4): Δp̈ + K_Dp Δṗ + K_Pp Δp = 0; for the hand and two
    cameras Δω̇ + K_D Δω + K_P ε = 0 with η̇ = −½ εᵀΔω (eq. 31-32), ε̇ = ½ (ηI − S(ε)) Δω
    (eq. 33-34)."""

    def ori_rate(x, kp, kd):  # x = (η, ε, Δω)
        eta, eps, w = x[0], x[1:4], x[4:7]
        return np.concatenate([[-0.5 * eps @ w], 0.5 * (eta * np.eye(3) - skew(eps)) @ w, -kd * w - kp * eps])

    def rate(x):
        p, v = x[:3], x[3:6]
        out = [v, -g.kd_pos * v - g.kp_pos * p, ori_rate(x[6:13], g.kp_ori, g.kd_ori)]
        out += [ori_rate(x[13 + 7 * c:20 + 7 * c], g.kp_cam, g.kd_cam) for c in range(2)]
        return np.concatenate(out)

    def ori0(axis, angle, w):
        a = np.asarray(axis, float) / np.linalg.norm(axis)
        return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * a, w])

    x = np.concatenate([[0.08, -0.05, 0.02], [0.1, 0.0, -0.2], ori0([1, 2, 0.5], 0.6, [0.3, 0, 0]),
                        ori0([0, 1, 0], 0.4, [0, -1.0, 0]), ori0([1, 0.3, 0], -0.5, [0.5, 0.5, 0])])
    n = round(T / dt) + 1
    X = np.empty((n, len(x)))
    for i in range(n):
        X[i] = x
        k1 = rate(x)
        k2 = rate(x + dt / 2 * k1)
        k3 = rate(x + dt / 2 * k2)
        k4 = rate(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    cams = np.stack([X[:, 13 + 7 * c:20 + 7 * c] for c in range(2)], axis=1)
    return LyapunovSignals(np.arange(n) * dt, X[:, :3], X[:, 3:6], X[:, 6:10], X[:, 10:13],
                           cams[..., :4], cams[..., 4:])


def test_on_the_proofs_closed_loop_V_falls_exactly_as_eq35_says():
    s = closed_loop(G)
    tr = evaluate(s, G)
    assert np.all(tr.V >= 0) and tr.V[0] > 1.0
    inner = slice(1, -1)  # central differences
    err = np.abs(tr.Vdot[inner] - tr.Vdot_eq35[inner])
    assert err.max() < 1e-3 * np.abs(tr.Vdot_eq35).max()
    assert np.all(tr.Vdot_eq35 <= 0)
    c = check(tr.V, np.ones(len(tr.t), bool))
    assert c.nonincreasing_fraction == 1.0 and c.V_last < 1e-3 * c.V_first
    # each decoupled group falls by itself too
    for group in ("hand", "cameras"):
        assert check(group_V(tr, group), np.ones(len(tr.t), bool)).nonincreasing_fraction == 1.0


def test_negative_damping_makes_the_check_fail():
    bad = LyapunovGains(9.0, -0.5, 16.0, -0.5, 50.0, -0.5)  # every loop injects energy
    s = closed_loop(bad, T=1.0)
    tr = evaluate(s, bad)
    c = check(tr.V, np.ones(len(tr.t), bool))
    assert c.nonincreasing_fraction < 0.5 and c.V_last > c.V_first
    assert np.all(tr.Vdot_eq35 >= 0)  # eq. 35 itself says so: −2 K_Dp |Δṗ|² ≥ 0 for K_Dp < 0


def run(tmp_path, name, **sections) -> RunFile:
    cfg = config_from_dict({"name": name, "run": {"duration": 2.0, "render": False},
                            "record": {"every": 5, "save_frames": False}, **sections})
    p = tmp_path / f"{name}.h5"
    run_config(cfg, p)
    return RunFile(p)


def test_static_target_hand_terms_never_grow_once_the_servo_has_settled(tmp_path):
    rf = run(tmp_path, "static")
    terms, masks, checks = from_run(rf)
    h = checks["hand"]
    assert h.n_steps > 250  # most of the run qualifies
    assert h.nonincreasing_fraction == 1.0
    assert h.V_last < 1e-3 * h.V_first
    # the reconstructed desired head angles are the eye controller's: at the end the eyes sit
    # on them, and they point at the true marker
    q_cd = head_desired_from_frames(rf)
    assert np.allclose(q_cd[-1], rf.tick["q"][-1, 7:], atol=2e-3)
    p_E = target_in_hand(rf)[-1]
    assert np.allclose(q_cd[-1], desired_head_angles(p_E, 0.120), atol=2e-3)
    # every term is finite where its group is evaluated, and V is the sum of the terms
    assert np.isfinite(terms.V[masks["all"]]).all()
    assert np.allclose(group_V(terms, "all"), terms.V, equal_nan=True)


def test_moving_target_never_meets_the_continuous_desired_assumption(tmp_path):
    """With 30 Hz estimates of a moving target the desired pose jumps every frame: no sample
    lies 50 ms after an update, and V rises at the updates."""
    rf = run(tmp_path, "lateral", target={"trajectory": "lateral", "amplitude": 0.2, "omega": 1.5})
    terms, _masks, checks = from_run(rf)
    assert checks["hand"].n_steps == 0
    loose = from_run(rf, settle_hand_s=0.0)[2]["hand"]
    assert loose.n_steps > 100 and loose.nonincreasing_fraction < 1.0
    with pytest.raises(KeyError):
        group_V(terms, "nonsense")


def test_seed002_law_weights_V_with_its_own_gains():
    """Eq. 28's weights are the gains of the closed loop the proof is about: with
    ``control.law = "seed002"`` its acceleration-level gains, not the velocity law's."""
    from vergence.analysis.lyapunov import LyapunovGains

    ctrl = {"kp_pos": 4.0, "kv_pos": 0.3, "kp_ori": 4.0, "kv_ori": 0.1, "eye_kp": 8.0,
            "eye_kd": 0.0, "accel_kp_pos": 16.0, "accel_kd_pos": 8.0, "accel_eye_kp": 400.0,
            "accel_eye_kd": 40.0}
    g = LyapunovGains.from_config({"control": {**ctrl, "law": "seed002"}})
    assert (g.kp_pos, g.kd_pos, g.kp_ori, g.kd_ori, g.kp_cam, g.kd_cam) == (16, 8, 16, 8, 400, 40)
    v = LyapunovGains.from_config({"control": {**ctrl, "law": "velocity"}})
    assert (v.kp_pos, v.kd_pos, v.kp_cam) == (4.0, 0.3, 8.0)
