"""The thesis's printed rotation matrix (2.1), decoded: it is not the zyx matrix we use."""

import numpy as np

from geoauv import se3


def printed_rotation(phi, theta, psi):
    """Eq. (2.1) of the thesis, transcribed entry by entry."""
    s, c = np.sin, np.cos
    return np.array([
        [c(theta) * c(psi), c(phi) * s(psi) + s(phi) * s(theta) * c(psi),
         s(phi) * s(psi) - c(phi) * s(theta) * c(psi)],
        [-c(theta) * s(psi), c(phi) * c(psi) - s(phi) * s(theta) * s(psi),
         s(phi) * c(psi) + c(phi) * s(theta) * s(psi)],
        [s(theta), -s(phi) * c(theta), c(phi) * c(theta)],
    ])


def test_printed_rotation_is_transposed_xyz(rng):
    for phi, theta, psi in rng.uniform(-1.5, 1.5, (20, 3)):
        xyz = se3.rot_x(phi) @ se3.rot_y(theta) @ se3.rot_z(psi)
        assert np.allclose(printed_rotation(phi, theta, psi), xyz.T, atol=1e-14)
        zyx = se3.euler_to_matrix([phi, theta, psi])
        assert not np.allclose(printed_rotation(phi, theta, psi), zyx, atol=1e-3)


def test_printed_pitch_sign_is_opposite_to_zyx_for_gravity():
    # The printed (2.1) puts sin(theta) where the zyx body-frame gravity direction (used by
    # eq. 2.5) has -sin(theta): the thesis's theta = -pi/4 "towards the surface" is our +45 deg.
    theta = np.radians(30)
    assert printed_rotation(0, theta, 0)[2, 0] == -se3.euler_to_matrix([0, theta, 0])[2, 0]
