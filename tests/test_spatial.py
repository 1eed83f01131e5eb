import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vergence.spatial import (
    R_to_quat,
    eps_to_quat,
    inv_T,
    make_T,
    quat_error,
    quat_mul,
    quat_to_R,
    rotation_angle,
)

unit = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 0.1)


@given(unit)
def test_quaternion_rotation_round_trip(q):
    q = np.array(q) / np.linalg.norm(q)
    R = quat_to_R(q)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(quat_to_R(R_to_quat(R)), R, atol=1e-9)


@given(unit, unit)
@settings(max_examples=50)
def test_product_matches_matrix_product(a, b):
    a = np.array(a) / np.linalg.norm(a)
    b = np.array(b) / np.linalg.norm(b)
    assert np.allclose(quat_to_R(quat_mul(a, b)), quat_to_R(a) @ quat_to_R(b), atol=1e-9)


@given(st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3))
def test_quaternion_error_is_half_angle_axis(axis_angle):
    v = np.array(axis_angle)
    th = np.linalg.norm(v)
    Rd = quat_to_R(np.concatenate([[np.cos(th / 2)], np.sin(th / 2) * v / max(th, 1e-12)]))
    de = quat_error(np.eye(3), Rd)
    assert np.isclose(2 * np.arcsin(min(1, np.linalg.norm(de))), th, atol=1e-9)
    assert np.isclose(rotation_angle(np.eye(3), Rd), th, atol=1e-7)


def test_inverse_transform():
    T = make_T(quat_to_R(eps_to_quat([0.1, -0.2, 0.3])), [0.1, 2.0, -3.0])
    assert np.allclose(inv_T(T) @ T, np.eye(4), atol=1e-12)
