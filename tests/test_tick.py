"""The compiled 1 kHz tick (vergence.control.kernels) gives the same floats as its NumPy code.

Run files must not change when the tick is compiled, so every kernel is checked bit for bit
against the NumPy code it stands for, on random inputs of the shapes and memory layouts the
loop passes (a site Jacobian's arm columns come in Fortran order), and a whole closed loop
with the kernels switched off writes the same run file as with them on.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from vergence.control import kernels
from vergence.control.hand import HandGains, HandPBVS, _damped_pinv_numpy, damped_pinv
from vergence.control.safety import SafetyLayer
from vergence.control.servo import VelocityPIServo
from vergence.robots.limits import JointLimits
from vergence.robots.protocols import JointCommand, JointState
from vergence.spatial import make_T, quat_to_R

needs_kernels = pytest.mark.skipif(not kernels.AVAILABLE,
                                   reason="NumPy's LAPACK not found: the tick runs NumPy only")


def _rot(rng: np.random.Generator) -> np.ndarray:
    return quat_to_R(rng.normal(size=4))


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal to the bit, signed zeros apart (NaN where both are NaN)."""
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))


@needs_kernels
@pytest.mark.parametrize("order", ["C", "F"])
def test_damped_pinv_is_numpys(order: str) -> None:
    rng = np.random.default_rng(0)
    for k in range(400):
        J = np.array(rng.normal(size=(6, 7)) * rng.uniform(0.05, 1.0), order=order)
        lam2 = 0.0 if k % 2 else float(rng.uniform(0.0, 0.0064))
        assert _same(damped_pinv(J, 0.05, 0.08, lam2), _damped_pinv_numpy(J, lam2))


def test_damped_pinv_singular_raises_as_numpy() -> None:
    J = np.zeros((6, 7))
    with pytest.raises(np.linalg.LinAlgError):
        damped_pinv(J, 0.05, 0.08, 0.0)
    assert np.isnan(damped_pinv(np.full((6, 7), np.nan), 0.05, 0.08, 0.0)).all()


@needs_kernels
@pytest.mark.parametrize("order", ["C", "F"])
def test_hand_pbvs_command_is_numpys(order: str) -> None:
    rng = np.random.default_rng(1)
    hand = HandPBVS(make_T(np.eye(3), [0.0, -0.1, 0.545]), HandGains())
    for k in range(400):
        T_E = make_T(_rot(rng), rng.normal(size=3))
        T_M = make_T(_rot(rng), rng.normal(size=3))
        hand.set_estimate(0.033 * k, True, T_E, T_M)
        hand.v_d = rng.normal(size=6) * 0.1
        hand._lam2 = 0.0 if k % 3 else float(rng.uniform(0.0, 0.0064))
        hand._ticks = 1  # keep λ² as set (it is refreshed every 10th tick)
        J = np.array(rng.normal(size=(6, 7)) * 0.5, order=order)
        qd = rng.normal(size=7)
        got = hand.command(T_E, J, np.zeros(7), qd)
        assert _same(got, hand._command_numpy(T_E, J, qd))


def _limits(n: int = 10) -> JointLimits:
    q = np.linspace(1.0, 3.0, n)
    return JointLimits(q_min=-q, q_max=q, qd_max=np.linspace(1.0, 6.0, n),
                       tau_max=np.linspace(10.0, 100.0, n))


@needs_kernels
def test_safety_clamps_are_numpys() -> None:
    """Command, counters and totals of the compiled clamps equal the NumPy code's, with
    joints near and beyond their limits, fast commands and non-finite entries."""
    rng = np.random.default_rng(2)
    lim = _limits()
    fast, ref = SafetyLayer(lim), SafetyLayer(lim)
    for k in range(600):
        q = rng.uniform(-1.1, 1.1, 10) * lim.q_max
        cmd = rng.normal(size=10) * 4.0
        tau = rng.normal(size=10) * 80.0
        if k % 7 == 0:
            cmd[k % 10] = (np.nan, np.inf, -np.inf)[k % 3]
        if k % 11 == 0:
            q[(k + 3) % 10] = np.nan
        if k % 5 == 0:
            tau[k % 10] = (np.nan, np.inf)[k % 2]
        assert _same(fast.velocity(cmd, q), ref._velocity_numpy(cmd, q))
        assert _same(fast.torque(tau), ref._torque_numpy(tau))
        for key, v in fast.counts().items():
            assert np.array_equal(v, ref.counts()[key]), key
        assert fast.total == ref.total
    assert ref.total > 100 and ref.nonfinite > 50  # every kind of clamp was exercised


@needs_kernels
def test_pi_servo_is_numpys() -> None:
    rng = np.random.default_rng(3)
    lim = _limits()
    kw = dict(M_diag=rng.uniform(0.01, 2.0, 10), tau_gravity=rng.normal(size=10) * 20,
              dt=0.001, tau_max=lim.tau_max)
    fast, ref = VelocityPIServo(**kw), VelocityPIServo(**kw)  # type: ignore[arg-type]
    saturated = 0
    for k in range(500):
        st = JointState(0.001 * k, rng.normal(size=10), rng.normal(size=10))
        cmd = JointCommand(rng.normal(size=10) * (5.0 if k % 4 == 0 else 0.5))
        tau_f = fast.torque(cmd, st)
        tau_r = ref._torque_numpy(cmd, st)
        assert _same(tau_f, tau_r)
        assert _same(fast.integral, ref.integral)
        saturated += int((np.abs(tau_r) >= lim.tau_max).sum())
    assert saturated > 0  # anti-windup was exercised


@needs_kernels
def test_loop_without_kernels_writes_the_same_run_file(tmp_path: object) -> None:
    """A closed loop (oracle with noise, lateral target) with the kernels off
    (``VERGENCE_NO_TICK_KERNELS``) writes the same ticks as with them on."""
    code = (
        "import sys\n"
        "from vergence.config import config_from_dict\n"
        "from vergence.runner import run_config\n"
        "cfg = config_from_dict({'name': 't', 'run': {'duration': 0.4, 'seed': 5},"
        " 'record': {'every': 1}, 'target': {'trajectory': 'lateral'},"
        " 'tracker': {'oracle_pos_noise': 0.002, 'oracle_ori_noise': 0.01}})\n"
        "run_config(cfg, sys.argv[1])\n"
    )
    from pathlib import Path

    from vergence.record import RunFile

    out = Path(str(tmp_path))
    for name, off in (("on", False), ("off", True)):
        env = dict(os.environ)
        env.pop("VERGENCE_NO_TICK_KERNELS", None)
        if off:
            env["VERGENCE_NO_TICK_KERNELS"] = "1"
        subprocess.run([sys.executable, "-c", code, str(out / f"{name}.h5")], check=True,
                       env=env, timeout=300)
    on, off_ = RunFile(out / "on.h5"), RunFile(out / "off.h5")
    assert set(on.tick) == set(off_.tick)
    for k in on.tick:
        assert _same(on.tick[k], off_.tick[k]), k
    for k in ("est", "est_ref", "true", "fitness", "valid"):
        assert _same(on.frame[k], off_.frame[k]), k


@needs_kernels
@pytest.mark.parametrize("lens", [False, True])
def test_recorder_truth_is_numpys(lens: bool) -> None:
    """Gaze points, target in each camera, in-view flag and the 7-vector poses of a
    recorded tick: compiled = NumPy, on random rigs around a target (some of them looking
    away from it, some with the target beyond the image edge)."""
    from vergence.recorder import _cam_params, pose7, truth_geometry
    from vergence.spatial import look_at
    from vergence.vision.camera import CameraIntrinsics

    rng = np.random.default_rng(4)
    intr = CameraIntrinsics.from_fov(640, 480, 46.0)
    if lens:
        intr = CameraIntrinsics(640, 480, intr.fx, intr.fy, intr.cx, intr.cy,
                                (-0.2, 0.05, 0.001, -0.002, 0.01))
    cam = _cam_params(intr)
    points = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0]])
    seen = 0
    for k in range(300):
        T_M = make_T(_rot(rng), rng.normal(size=3) * 0.2 + [0.0, 0.0, 1.0])
        aim = T_M[:3, 3] + rng.normal(size=3) * (0.05 if k % 3 else 0.6)
        T_r = look_at(rng.normal(size=3) * 0.1 + [0.06, 0, 0], aim)
        T_l = look_at(rng.normal(size=3) * 0.1 - [0.06, 0, 0], aim if k % 7 else -aim)
        T_ref = make_T(_rot(rng), rng.normal(size=3))
        ref = truth_geometry(T_M, points, T_ref, T_r, T_l, intr, intr)
        v = np.empty(13)
        kernels.record_truth(T_M, points, T_ref[:3, 2], T_r, T_l, cam, cam, v)
        for a, b in zip(ref[:4], (v[0:3], v[3:6], v[6:9], v[9:12]), strict=True):
            assert _same(a, b)
        assert float(ref[4]) == v[12]
        seen += int(ref[4])
        p = np.empty(7)
        assert kernels.pose7_into(T_M, p) and _same(p, pose7(T_M))
    assert 20 < seen < 280  # both outcomes of the in-view test were exercised
