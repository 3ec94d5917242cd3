"""SO(3)/SE(3) conventions, checked against scipy and matrix exponentials."""

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from geoauv import se3


def random_euler(rng, n=50):
    return np.column_stack((rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n),
                            rng.uniform(-np.pi, np.pi, n)))


def test_euler_matrix_is_intrinsic_zyx_of_scipy(rng):
    for phi, theta, psi in random_euler(rng):
        expected = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
        assert np.allclose(se3.euler_to_matrix([phi, theta, psi]), expected, atol=1e-14)


def test_positive_pitch_is_bow_up():
    # s3 points down: the fore axis b1 of a vehicle pitched +30 deg has a negative z component.
    fore = se3.euler_to_matrix([0, np.radians(30), 0]) @ [1, 0, 0]
    assert np.allclose(fore, [np.cos(np.radians(30)), 0, -0.5])


def test_positive_roll_lowers_starboard():
    starboard = se3.euler_to_matrix([np.radians(90), 0, 0]) @ [0, 1, 0]
    assert np.allclose(starboard, [0, 0, 1])


def test_euler_round_trip(rng):
    for euler in random_euler(rng):
        assert np.allclose(se3.matrix_to_euler(se3.euler_to_matrix(euler)), euler, atol=1e-12)


def test_quaternions_match_scipy(rng):
    for euler in random_euler(rng):
        q = se3.euler_to_quat(euler)
        x, y, z, w = Rotation.from_euler("ZYX", euler[::-1]).as_quat()
        assert np.allclose(q, np.sign(w) * np.array([w, x, y, z]), atol=1e-12)
        assert np.allclose(se3.quat_to_matrix(q), se3.euler_to_matrix(euler), atol=1e-14)
        assert np.allclose(se3.quat_to_euler(q), euler, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-6, 0.3, 2.0, 3.1, np.pi - 5e-4, np.pi - 1e-9])
def test_exp_matches_matrix_exponential_and_log_inverts(rng, angle):
    for _ in range(10):
        axis = rng.normal(size=3)
        xi = np.concatenate((rng.normal(size=3), angle * axis / np.linalg.norm(axis)))
        g = se3.exp(xi)
        assert np.allclose(g, expm(se3.hat(xi)), atol=1e-12)
        assert np.allclose(se3.log(g), xi, atol=1e-9)


def test_log_of_a_half_turn_is_one_of_its_two_logs(rng):
    """A rotation by exactly pi (a vehicle turned over against its plan) has the logs +-pi n:
    either is returned, and exp of it is the pose again (scipy's rotation vector agrees up to
    the sign)."""
    for _ in range(10):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        g = se3.pose_matrix(rng.normal(size=3), Rotation.from_rotvec(np.pi * axis).as_matrix())
        xi = se3.log(g)
        assert np.linalg.norm(xi[3:]) == pytest.approx(np.pi, abs=1e-9)
        assert abs(xi[3:] @ axis) == pytest.approx(np.pi, abs=1e-7)
        assert np.allclose(se3.exp(xi), g, atol=1e-9)


def test_tracking_error_near_a_half_turn_recomposes_the_pose(rng):
    """e = (log(g_p^-1 g), xi - xi_p) of the compiled core: g_p expm(hat(e_pose)) = g by
    scipy's matrix exponential (an independent method), the angle |w| as built, near pi
    where the axis comes from the symmetric part of the rotation."""
    from geoauv.control.linearize import tracking_error

    for angle in (np.pi - 1e-9, np.pi - 5e-4, 2.0):
        axis = rng.normal(size=3)
        plan_rot = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        rot = plan_rot @ Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix()
        plan, pose = se3.pose_matrix(rng.normal(size=3), plan_rot), rng.normal(size=3)
        twist, plan_twist = rng.normal(size=6), rng.normal(size=6)
        e = tracking_error(plan, plan_twist, se3.pose_matrix(pose, rot), twist)
        assert np.allclose(plan @ expm(se3.hat(e[:6])), se3.pose_matrix(pose, rot), atol=1e-7)
        assert np.linalg.norm(e[3:6]) == pytest.approx(angle, abs=1e-9)
        assert np.allclose(e[6:], twist - plan_twist, atol=1e-15)


def test_hat_vee_and_bracket(rng):
    x, y = rng.normal(size=6), rng.normal(size=6)
    assert np.allclose(se3.vee(se3.hat(x)), x)
    commutator = se3.hat(x) @ se3.hat(y) - se3.hat(y) @ se3.hat(x)
    assert np.allclose(se3.ad(x) @ y, se3.vee(commutator))


def test_quaternion_derivative_matches_finite_difference(rng):
    q = se3.euler_to_quat(rng.uniform(-1, 1, 3))
    omega = rng.normal(size=3)
    h = 1e-6
    # q(t) for constant body rate: R(t) = R0 exp(t S(omega)).
    rot = lambda t: se3.quat_to_matrix(q) @ expm(t * se3.hat3(omega))  # noqa: E731
    rdot = (rot(h) - rot(-h)) / (2 * h)
    qdot = se3.quat_derivative(q, omega)
    # d/dt of quat_to_matrix along qdot, by finite differences in q.
    rdot_q = (se3.quat_to_matrix(q + h * qdot) - se3.quat_to_matrix(q - h * qdot)) / (2 * h)
    assert np.allclose(rdot_q, rdot, atol=1e-7)


def test_euler_rates_match_rotation_derivative(rng):
    for euler in random_euler(rng, 10):
        omega = rng.normal(size=3)
        h = 1e-6
        rot = se3.euler_to_matrix(euler)
        ahead = se3.matrix_to_euler(rot @ expm(h * se3.hat3(omega)))
        behind = se3.matrix_to_euler(rot @ expm(-h * se3.hat3(omega)))
        rates = np.angle(np.exp(1j * (ahead - behind))) / (2 * h)
        jac = se3.kinematics_matrix(euler)
        assert np.allclose(jac[3:, 3:] @ omega, rates, atol=1e-6)
        assert np.allclose(jac[:3, :3], rot)


def test_attitude_angle_is_the_rotation_angle_between_the_two():
    """The angle of R_p^T R: a rotation by a about any axis from any start is a (by hand),
    over leading axes, and exactly 0 for the same matrix; near pi it stays pi."""
    start = se3.euler_to_matrix([0.3, -0.2, 1.1])
    angles = np.array([0.0, 1e-6, 0.7, 3.0])
    turned = np.array([start @ se3.rot_y(a) for a in angles])
    assert se3.attitude_angle(start, start) == 0.0
    np.testing.assert_allclose(se3.attitude_angle(np.broadcast_to(start, turned.shape), turned),
                               angles, rtol=1e-9, atol=0.0)
    assert float(se3.attitude_angle(np.eye(3), se3.rot_x(np.pi))) == pytest.approx(np.pi)
