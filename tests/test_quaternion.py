"""Unit quaternion helpers: group axioms, exp/log round trips, agreement with rotation matrices."""

import numpy as np
import pytest

from teleop.controllers import quaternion as quat


def random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_product_is_associative_and_conjugate_is_inverse():
    rng = np.random.default_rng(1)
    for a, b, c in random_quats(rng, 300).reshape(100, 3, 4):
        np.testing.assert_allclose(quat.multiply(quat.multiply(a, b), c), quat.multiply(a, quat.multiply(b, c)), atol=1e-14)
        np.testing.assert_allclose(quat.positive_scalar(quat.multiply(a, quat.conjugate(a))), quat.IDENTITY, atol=1e-14)


def test_product_matches_matrix_product():
    rng = np.random.default_rng(2)
    for a, b in random_quats(rng, 200).reshape(100, 2, 4):
        np.testing.assert_allclose(quat.to_matrix(quat.multiply(a, b)), quat.to_matrix(a) @ quat.to_matrix(b), atol=1e-13)


def test_matrix_round_trip_including_half_turns():
    rng = np.random.default_rng(3)
    qs = list(random_quats(rng, 500)) + [np.array([0.0, 1, 0, 0]), np.array([0.0, 0, 1, 0]), np.array([0.0, 0, 0, 1])]
    for q in qs:
        back = quat.from_matrix(quat.to_matrix(q))
        assert back[0] >= 0
        np.testing.assert_allclose(quat.to_matrix(back), quat.to_matrix(q), atol=1e-13)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-6, 0.3, 2.0, np.pi - 1e-9])
def test_exp_log_round_trip(angle):
    rng = np.random.default_rng(4)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    rv = axis * angle
    q = quat.from_rotation_vector(rv)
    assert abs(np.linalg.norm(q) - 1) < 1e-15
    np.testing.assert_allclose(quat.to_rotation_vector(q), rv, atol=1e-12)


def test_error_vector_takes_q_onto_target():
    rng = np.random.default_rng(5)
    for a, b in random_quats(rng, 200).reshape(100, 2, 4):
        e = quat.error_vector(a, b)
        assert np.linalg.norm(e) <= np.pi + 1e-12
        moved = quat.multiply(quat.from_rotation_vector(e), b)
        np.testing.assert_allclose(quat.to_matrix(moved), quat.to_matrix(a), atol=1e-12)


def test_integration_follows_propagation_rule_12_13():
    """q' = 1/2 (0, w) q, i.e. eta' = -1/2 eps.w and eps' = 1/2 E w with E = eta I - S(eps)."""
    rng = np.random.default_rng(6)
    q = random_quats(rng, 1)[0]
    w = rng.normal(size=3)
    dt = 1e-7
    dq = (quat.integrate_world(q, w, dt) - quat.integrate_world(q, w, -dt)) / (2 * dt)
    np.testing.assert_allclose(dq[0], -0.5 * q[1:] @ w, atol=1e-8)
    np.testing.assert_allclose(dq[1:], 0.5 * quat.e_matrix(q) @ w, atol=1e-8)


def test_normalize_refuses_zero_and_nan():
    with pytest.raises(ValueError):
        quat.normalize(np.zeros(4))
    with pytest.raises(ValueError):
        quat.normalize(np.array([np.nan, 0, 0, 1.0]))


def test_fused_products_equal_their_definitions():
    rng = np.random.default_rng(8)
    for a, b in random_quats(rng, 200).reshape(100, 2, 4):
        np.testing.assert_allclose(quat.multiply_conjugate(a, b), quat.multiply(a, quat.conjugate(b)), atol=1e-15)
        np.testing.assert_allclose(quat.multiply_conjugate_left(a, b), quat.multiply(quat.conjugate(a), b), atol=1e-15)
