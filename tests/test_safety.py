import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vergence.control.safety import SafetyLayer
from vergence.robots.limits import JointLimits
from vergence.sim.scene import build_model

LIM = JointLimits.from_model(build_model())

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


@given(st.lists(floats, min_size=10, max_size=10),
       st.lists(st.floats(-1, 1), min_size=10, max_size=10))
@settings(max_examples=200)
def test_velocity_commands_always_within_limits(cmd, frac):
    s = SafetyLayer(LIM)
    q = LIM.q_min + (np.array(frac) + 1) / 2 * (LIM.q_max - LIM.q_min)
    out = s.velocity(np.array(cmd), q)
    assert np.isfinite(out).all()
    assert np.all(np.abs(out) <= LIM.qd_max)


def test_velocity_towards_limit_is_stopped_and_counted():
    s = SafetyLayer(LIM)
    q = LIM.q_max.copy()  # every joint at its upper limit
    out = s.velocity(np.full(10, 1.0), q)
    assert np.all(out <= 0.0)
    assert s.position_clamps.sum() == 10
    # moving away from the limit is allowed
    assert np.all(s.velocity(np.full(10, -0.5), q) < 0)


@given(st.lists(floats, min_size=10, max_size=10))
def test_torques_within_limits(tau):
    s = SafetyLayer(LIM)
    out = s.torque(np.array(tau))
    assert np.isfinite(out).all()
    assert np.all(np.abs(out) <= LIM.tau_max)


def test_nan_command_counted():
    s = SafetyLayer(LIM)
    out = s.velocity(np.full(10, np.nan), np.zeros(10))
    assert np.all(out == 0.0) and s.nonfinite == 10
