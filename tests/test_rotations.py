"""The rotation maths: hand-worked rotations, an independent quaternion matrix, round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest

from neurovla_host.rotations import (
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    matrix_to_quat_wxyz,
    quat_wxyz_about_z,
    quat_wxyz_to_axis_angle,
    rot_z,
)

HALF = math.sqrt(0.5)
#: (matrix, quaternion (w, x, y, z), axis * angle), each worked by hand.
KNOWN = {
    "identity": (np.eye(3), [1, 0, 0, 0], [0, 0, 0]),
    "z 90": ([[0, -1, 0], [1, 0, 0], [0, 0, 1]], [HALF, 0, 0, HALF], [0, 0, math.pi / 2]),
    "y 90": ([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], [HALF, 0, HALF, 0], [0, math.pi / 2, 0]),
    "x -90": ([[1, 0, 0], [0, 0, 1], [0, -1, 0]], [HALF, -HALF, 0, 0],
              [-math.pi / 2, 0, 0]),
    # trace -1: Shepperd's branch on each diagonal term
    "x 180": (np.diag([1.0, -1, -1]), [0, 1, 0, 0], [math.pi, 0, 0]),
    "y 180": (np.diag([-1.0, 1, -1]), [0, 0, 1, 0], [0, math.pi, 0]),
    "z 180": (np.diag([-1.0, -1, 1]), [0, 0, 0, 1], [0, 0, math.pi]),
    # 120 degrees about (1, 1, 1): the cyclic permutation x -> y -> z -> x
    "xyz 120": ([[0, 0, 1], [1, 0, 0], [0, 1, 0]], [0.5, 0.5, 0.5, 0.5],
                [2 * math.pi / 3 / math.sqrt(3)] * 3),
}


def _matrix_of_quat(q) -> np.ndarray:
    """The textbook rotation matrix of a unit quaternion (w, x, y, z), written apart from the
    module's conversions."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_known_rotations_in_every_form(name):
    r, q, v = (np.asarray(x, dtype=np.float64) for x in KNOWN[name])
    np.testing.assert_allclose(_matrix_of_quat(q), r, atol=1e-15)  # the table itself
    np.testing.assert_allclose(matrix_to_quat_wxyz(r), q, atol=1e-15)
    np.testing.assert_allclose(matrix_to_axis_angle(r), v, atol=1e-15)
    np.testing.assert_allclose(quat_wxyz_to_axis_angle(q), v, atol=1e-15)
    np.testing.assert_allclose(axis_angle_to_matrix(v), r, atol=1e-15)


def test_quaternion_to_axis_angle_on_known_rotations():
    q = np.array([[1, 0, 0, 0], [HALF, 0, 0, HALF], [-HALF, 0, 0, -HALF], [0, 1, 0, 0]])
    expected = [[0, 0, 0], [0, 0, np.pi / 2], [0, 0, np.pi / 2], [np.pi, 0, 0]]
    np.testing.assert_allclose(quat_wxyz_to_axis_angle(q), expected, atol=1e-7)


def test_a_quaternion_is_normalised_and_its_sign_does_not_matter():
    v = quat_wxyz_to_axis_angle([HALF, 0, 0, HALF])
    np.testing.assert_array_equal(quat_wxyz_to_axis_angle([3.0, 0, 0, 3.0]), v)
    np.testing.assert_array_equal(quat_wxyz_to_axis_angle([-HALF, 0, 0, -HALF]), v)


def test_quaternions_convert_in_any_batch_shape_as_one_by_one():
    q = np.random.default_rng(0).normal(size=(2, 3, 4))
    out = quat_wxyz_to_axis_angle(q)
    assert out.shape == (2, 3, 3) and out.dtype == np.float64
    for i in range(2):
        for j in range(3):
            np.testing.assert_array_equal(out[i, j], quat_wxyz_to_axis_angle(q[i, j]))
    assert quat_wxyz_to_axis_angle(np.zeros((0, 4))).shape == (0, 3)


def test_random_quaternions_against_the_textbook_matrix():
    rng = np.random.default_rng(1)
    for q in rng.normal(size=(200, 4)):
        q /= np.linalg.norm(q)
        v = quat_wxyz_to_axis_angle(q)
        assert np.linalg.norm(v) <= math.pi + 1e-12
        np.testing.assert_allclose(axis_angle_to_matrix(v), _matrix_of_quat(q), atol=1e-12)
        np.testing.assert_allclose(_matrix_of_quat(matrix_to_quat_wxyz(_matrix_of_quat(q))),
                                   _matrix_of_quat(q), atol=1e-12)
        assert matrix_to_quat_wxyz(_matrix_of_quat(q))[0] >= 0


def test_rotation_helpers_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        v = rng.normal(size=3)
        v *= rng.uniform(0.0, np.pi - 1e-3) / np.linalg.norm(v)
        r = axis_angle_to_matrix(v)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(matrix_to_axis_angle(r), v, atol=1e-9)
        q = matrix_to_quat_wxyz(r)
        assert q[0] >= 0
        np.testing.assert_allclose(quat_wxyz_to_axis_angle(q), v, atol=1e-9)


def test_small_angles_keep_their_digits_and_rounding_noise_is_the_identity():
    # 2 atan2(|xyz|, w), not 2 arccos(w): a 1e-9 rad increment survives to ~1e-16 relative
    v = np.array([3e-10, -4e-10, 1.2e-9])
    np.testing.assert_allclose(matrix_to_axis_angle(axis_angle_to_matrix(v)), v, rtol=1e-6)
    r = axis_angle_to_matrix([0.3, -1.1, 2.0])
    assert not np.array_equal(r @ r.T, np.eye(3))  # rounding noise of order 1e-16
    np.testing.assert_array_equal(matrix_to_axis_angle(r @ r.T), np.zeros(3))
    np.testing.assert_array_equal(axis_angle_to_matrix(np.zeros(3)), np.eye(3))


@pytest.mark.parametrize("angle", [-math.pi, -2.0, -0.5, 0.0, 0.3, 1.0, math.pi / 2, 3.0])
def test_a_yaw_as_matrix_quaternion_and_axis_angle(angle):
    c, s = math.cos(angle), math.sin(angle)
    np.testing.assert_array_equal(rot_z(angle), [[c, -s, 0], [s, c, 0], [0, 0, 1]])
    q = quat_wxyz_about_z(angle)
    assert q[0] >= 0 and q[1] == q[2] == 0
    np.testing.assert_allclose(_matrix_of_quat(q), rot_z(angle), atol=1e-15)
    if abs(angle) < math.pi:  # at pi the axis may point either way
        np.testing.assert_allclose(matrix_to_axis_angle(rot_z(angle)), [0, 0, angle],
                                   atol=1e-14)
