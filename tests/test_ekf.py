"""The humanoid's stereo points (seed 004 eq. 5-9) and the gripper EKF (eq. 10-14)."""

from __future__ import annotations

import numpy as np
import pytest

from vergence.spatial import rot_x, rot_y, rotation_angle
from vergence.vision.ekf import GripperEKF, _euler_dR, euler_from_R, euler_R, pose_matrix
from vergence.vision.points import H_CB, StereoModel, project, triangulate, triangulation_cov

SM = StereoModel(b=0.1, f=400.0, cx=159.5, cy=119.5)
#: a 7-point model like the gripper's (m, gripper frame)
G = np.array(
    [
        [0, 0.0215, -0.08],
        [0, -0.0215, -0.08],
        [0.0415, 0, -0.083],
        [-0.0415, 0, -0.083],
        [0.024, 0.0215, -0.059],
        [0.0455, 0, -0.015],
        [-0.0455, 0, -0.015],
    ]
)


def test_triangulation_inverts_projection_eq5_8() -> None:
    rng = np.random.default_rng(1)
    P = np.column_stack([rng.uniform(-0.2, 0.2, 50), rng.uniform(-0.15, 0.15, 50), rng.uniform(0.3, 1.0, 50)])
    ul, ur = project(SM, P)
    back = np.array([triangulate(SM, tuple(a), tuple(b)) for a, b in zip(ul, ur, strict=True)])
    np.testing.assert_allclose(back, P, atol=1e-12)
    assert np.isnan(triangulate(SM, (100.0, 50.0), (120.0, 50.0))).all()  # negative disparity


def test_triangulation_covariance_matches_monte_carlo() -> None:
    p = np.array([0.05, -0.03, 0.5])
    ul, ur = project(SM, p[None])
    rng = np.random.default_rng(2)
    s = 0.3
    samples = np.array(
        [
            triangulate(SM, tuple(ul[0] + rng.normal(0, s, 2)), tuple(ur[0] + rng.normal(0, s, 2)))
            for _ in range(4000)
        ]
    )
    C = triangulation_cov(SM, tuple(ul[0]), tuple(ur[0]), s)
    np.testing.assert_allclose(np.cov(samples.T), C, rtol=0.15, atol=1e-10)
    assert C[2, 2] > 10 * C[0, 0]  # depth much less certain than lateral position


def test_head_rotation_is_eq9() -> None:
    a, b = 0.4, -0.7
    np.testing.assert_allclose(H_CB(a, b), rot_y(a) @ rot_x(b), atol=1e-15)


def test_euler_rotation_round_trip_and_derivatives() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        ang = rng.uniform([-3, -1.4, -3], [3, 1.4, 3])
        np.testing.assert_allclose(euler_from_R(euler_R(*ang)), ang, atol=1e-10)
        dR = _euler_dR(*ang)
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1e-6
            num = (euler_R(*(ang + e)) - euler_R(*(ang - e))) / 2e-6
            np.testing.assert_allclose(dR[k], num, atol=1e-8)


def _meas(rho: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    T = pose_matrix(rho)
    return G @ T[:3, :3].T + T[:3, 3] + rng.normal(0, sigma, G.shape)


def test_start_up_from_zero_angles_reaches_a_turned_gripper() -> None:
    """Sect. 2.3: translation at one measured point, angles 0; the iterated update fits."""
    rng = np.random.default_rng(4)
    rho = np.array([0.1, 0.05, 0.45, -1.2, 0.5, 1.9])
    z = _meas(rho, 0.0003, rng)
    ekf = GripperEKF()
    ekf.initialize(0.0, z[0])
    ekf.update(G, z, [np.eye(3) * 0.0003**2] * 7, iterations=15)
    assert np.linalg.norm(ekf.x[:3] - rho[:3]) < 1e-3
    assert rotation_angle(euler_R(*ekf.x[3:6]), euler_R(*rho[3:])) < 0.01


def test_constant_velocity_tracking_and_occlusion_by_inflated_R() -> None:
    """Eq. 12: a screw at constant rates is tracked; an occluded point (huge R) with a
    garbage measurement does not move the estimate."""
    rng = np.random.default_rng(5)
    ekf = GripperEKF()
    rho0 = np.array([0.0, 0.1, 0.5, 0.2, 0.3, -0.4])
    rate = np.array([0.045, 0, 0, 0, 0.35, 0])
    ekf.initialize(0.0, rho0[:3])
    ekf.x[3:6] = rho0[3:]
    errs = []
    for k in range(1, 100):
        t = k * 0.04
        rho = rho0 + rate * t
        z = _meas(rho, 0.0005, rng)
        covs: list[np.ndarray | None] = [np.eye(3) * 0.0005**2] * 7
        if k % 3 == 0:  # two points occluded; their "measurements" are junk
            z[1] += 0.5
            z[4] -= 0.3
            covs[1] = covs[4] = None
        ekf.predict(t)
        ekf.update(G, z, covs)
        errs.append(np.linalg.norm(ekf.x[:3] - rho[:3]))
    assert np.sqrt(np.mean(np.square(errs[20:]))) < 1e-3
    np.testing.assert_allclose(ekf.x[6:9], rate[:3], atol=0.01)
    np.testing.assert_allclose(ekf.x[9:12], rate[3:], atol=0.1)


def test_fewer_than_three_points_leave_pose_unobservable_but_finite() -> None:
    ekf = GripperEKF()
    ekf.initialize(0.0, np.array([0.0, 0.0, 0.5]))
    z = np.zeros((7, 3))
    z[0] = [0.0, 0.0, 0.5]
    res = ekf.update(G, z, [np.eye(3) * 1e-6] + [None] * 6)
    assert np.isfinite(ekf.x).all()
    assert np.isnan(res[1:]).all()


@pytest.mark.parametrize("diag", [False, True])
def test_seed_diagonal_R_option(diag: bool) -> None:
    rng = np.random.default_rng(6)
    rho = np.array([0.05, 0.0, 0.6, 0.1, -0.2, 0.3])
    ekf = GripperEKF(diagonal_R=diag)
    ekf.initialize(0.0, rho[:3])
    C = triangulation_cov(SM, (200.0, 120.0), (140.0, 120.0), 0.3)
    ekf.update(G, _meas(rho, 0.0002, rng), [C] * 7, iterations=10)
    assert np.linalg.norm(ekf.x[:3] - rho[:3]) < 2e-3


def test_scale_jacobian_matches_finite_differences() -> None:
    ekf = GripperEKF(camera_scale=True)
    ekf.R_BC = H_CB(0.3, -0.8)
    x = np.concatenate([[0.05, 0.1, 0.5, 0.4, -0.3, 1.2], np.zeros(6), [0.95, 0.9]])
    _, H = ekf.measure_full(x, G)
    for k in (0, 1, 2, 3, 4, 5, 12, 13):
        e = np.zeros(14)
        e[k] = 1e-7
        num = (ekf.measure_full(x + e, G)[0] - ekf.measure_full(x - e, G)[0]).ravel() / 2e-7
        np.testing.assert_allclose(H[:, k], num, atol=1e-6)


def test_stereo_scales_self_calibrate_from_the_led_shape() -> None:
    """A 5 % wrong baseline and focal length squash every reconstructed point by S (module
    docstring); the filter with camera_scale recovers S from the LEDs' known shape, its pose is
    metric, and a block point measured through the same wrong model is corrected by it."""
    rng = np.random.default_rng(7)
    true = StereoModel(b=0.105, f=420.0, cx=159.5, cy=119.5)  # the cameras as they are
    R_BC = H_CB(0.1, -0.8)

    def through_model(p_B: np.ndarray) -> np.ndarray:
        """Pixels of the true cameras (0.3 px noise), triangulated with the nominal model SM."""
        p_C = p_B @ R_BC
        ul, ur = project(true, p_C)
        ul, ur = ul + rng.normal(0, 0.3, ul.shape), ur + rng.normal(0, 0.3, ur.shape)
        back = np.array([triangulate(SM, tuple(a), tuple(b)) for a, b in zip(ul, ur, strict=True)])
        return back @ R_BC.T

    plain, scaled = GripperEKF(), GripperEKF(camera_scale=True)
    for ekf in (plain, scaled):
        ekf.R_BC = R_BC
    rho0 = np.array([0.02, 0.25, 0.45, 0.3, 0.2, -0.4])
    C = triangulation_cov(SM, (180.0, 130.0), (120.0, 130.0), 0.3)
    for k in range(200):
        t = 0.04 * k
        rho = rho0 + np.array([0, 0, 0, 0.6 * np.sin(0.5 * t), 0.4 * np.sin(0.3 * t), 0.5 * np.sin(0.4 * t)])
        T = pose_matrix(rho)
        z = through_model(G @ T[:3, :3].T + T[:3, 3])
        for ekf in (plain, scaled):
            if k == 0:
                ekf.initialize(t, z[0])
                ekf.update(G, z, [C] * 7, iterations=15)
            else:
                ekf.predict(t)
                ekf.update(G, z, [C] * 7)
    np.testing.assert_allclose(scaled.scales(), [0.1 / 0.105, 0.1 * 400 / (0.105 * 420)], atol=0.005)
    assert np.linalg.norm(scaled.x[:3] - rho[:3]) < 3e-3
    assert np.linalg.norm(plain.x[:3] - rho[:3]) > 10e-3  # the uncorrected pose is centimetres off
    spot = np.array([0.05, 0.30, 0.50])  # a block's spot seen in the same frame
    assert np.linalg.norm(scaled.correct(through_model(spot[None])[0]) - spot) < 3e-3
    np.testing.assert_allclose(plain.correct(spot), spot)


def test_considered_scales_are_not_learnt_but_keep_the_covariance_valid() -> None:
    """fit_scale=False (a fast-moving gripper): the pose is fitted, the stereo scales stay, P
    stays symmetric positive definite; frames that may teach them then do."""
    rng = np.random.default_rng(8)
    ekf = GripperEKF(camera_scale=True)
    rho = np.array([0.05, 0.1, 0.5, 0.2, -0.1, 0.4])
    T = pose_matrix(rho)
    z = 0.9 * (G @ T[:3, :3].T + T[:3, 3]) + rng.normal(0, 2e-4, G.shape)  # squashed
    ekf.initialize(0.0, z[0])
    ekf.update(G, z, [np.eye(3) * 3e-4**2] * 7, iterations=10, fit_scale=False)
    np.testing.assert_allclose(ekf.scales(), [1.0, 1.0])
    assert np.allclose(ekf.P, ekf.P.T) and np.linalg.eigvalsh(ekf.P).min() > 0
    for k in range(1, 60):
        ekf.predict(0.04 * k)
        zk = 0.9 * (G @ T[:3, :3].T + T[:3, 3]) + rng.normal(0, 2e-4, G.shape)
        ekf.update(G, zk, [np.eye(3) * 3e-4**2] * 7)
    np.testing.assert_allclose(ekf.scales(), [0.9, 0.9], atol=0.01)  # learnt once allowed
