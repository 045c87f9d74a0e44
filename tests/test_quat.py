"""Quaternion maths (x, y, z, w): products, conjugates, rotation matrices both ways."""
import numpy as np
import pytest

from game.quat import matrices_to_quats, matrix_to_quat, quat_conj, quat_mul, quat_to_matrix, unit_quat


def test_quaternion_helpers():
    q = np.array([0.1, -0.4, 0.3, 0.85])
    q /= np.linalg.norm(q)
    R = quat_to_matrix(q)
    assert np.allclose(R @ R.T, np.eye(3))
    assert np.allclose(quat_to_matrix(quat_mul(q, q)), R @ R)


def test_matrices_to_quats_matches_matrix_to_quat():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(500, 4))
    M = np.concatenate([quat_to_matrix(q), np.array([np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]),
                                                     np.diag([-1.0, -1, 1])])])
    assert np.allclose(matrices_to_quats(M), np.array([matrix_to_quat(x) for x in M]), atol=1e-12)


def test_conjugate_is_the_inverse_of_a_unit_quaternion():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    assert np.allclose(quat_mul(q, quat_conj(q)), [0.0, 0.0, 0.0, 1.0], atol=1e-12)
    assert np.allclose(quat_to_matrix(quat_conj(q)), np.swapaxes(quat_to_matrix(q), 1, 2), atol=1e-12)


def test_matrix_to_quat_round_trips_up_to_sign():
    rng = np.random.default_rng(2)
    for q in rng.normal(size=(50, 4)):
        q /= np.linalg.norm(q)
        back = matrix_to_quat(quat_to_matrix(q))
        assert abs(abs(np.dot(back, q)) - 1.0) < 1e-12


def test_rotation_matrices_are_proper():
    R = quat_to_matrix(np.random.default_rng(4).normal(size=(20, 4)))   # not unit: normalised first
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)


def test_unit_quat():
    assert np.array_equal(unit_quat(None), [0.0, 0.0, 0.0, 1.0])
    assert np.linalg.norm(unit_quat([0.0, 2.0, 0.0, 2.0])) == pytest.approx(1.0)
    assert np.allclose(unit_quat((0, 0, 0, 3)), [0, 0, 0, 1])
