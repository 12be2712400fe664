"""The elbow swivel angle psi: its definition, invariances, closed-form gradient and singularity distances."""

import math

import numpy as np
import pytest

from teleop.controllers.swivel import swivel_angle, swivel_terms, wrap_angle


def rotation(axis, angle):
    """Rodrigues' rotation matrix (test helper)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def random_regular_triple(rng):
    """(d, w, v) well away from both swivel singularities."""
    while True:
        d, w, v = rng.normal(size=(3, 3)) * [[0.4], [0.6], [1.0]]
        t = swivel_terms(tuple(d), tuple(w), tuple(v))
        if t.singular_distance_m > 0.05 and np.linalg.norm(w) > 0.1:
            return d, w, v


def psi_of(d, w, v):
    return swivel_terms(tuple(d), tuple(w), tuple(v)).psi


def test_psi_is_zero_in_the_reference_plane_and_pi_opposite():
    w = np.array([0.3, 0.1, -0.6])
    v = np.array([0.0, 0.0, 1.0])
    v_perp = v - (v @ w) / (w @ w) * w  # v's component normal to w
    for along in (-0.3, 0.0, 0.4):
        assert psi_of(along * w + 0.2 * v_perp, w, v) == pytest.approx(0.0, abs=1e-12)
        assert psi_of(along * w - 0.2 * v_perp, w, v) == pytest.approx(math.pi, abs=1e-12)


def test_rotating_the_elbow_about_w_adds_the_angle():
    rng = np.random.default_rng(10)
    for _ in range(200):
        d, w, v = random_regular_triple(rng)
        angle = rng.uniform(-3.0, 3.0)
        rotated = rotation(w, angle) @ d
        assert wrap_angle(psi_of(rotated, w, v) - psi_of(d, w, v) - angle) == pytest.approx(0.0, abs=1e-10)


def test_psi_depends_on_the_planes_only():
    rng = np.random.default_rng(11)
    for _ in range(200):
        d, w, v = random_regular_triple(rng)
        psi = psi_of(d, w, v)
        a, b, c = rng.uniform(0.1, 5.0, size=3)
        assert psi_of(d + rng.normal() * w, w, v) == pytest.approx(psi, abs=1e-10)  # elbow moved along S-W
        assert psi_of(d, w, a * v) == pytest.approx(psi, abs=1e-12)  # scale of v
        assert psi_of(b * d, c * w, v) == pytest.approx(psi, abs=1e-10)  # size of the arm
        R = rotation(rng.normal(size=3), rng.uniform(0, math.pi))
        assert wrap_angle(psi_of(R @ d, R @ w, R @ v) - psi) == pytest.approx(0.0, abs=1e-10)  # frame-free


def test_swivel_angle_of_points_equals_terms_of_differences():
    rng = np.random.default_rng(12)
    for _ in range(50):
        s, e, w, v = rng.normal(size=(4, 3))
        assert swivel_angle(tuple(s), tuple(e), tuple(w), tuple(v)) == psi_of(e - s, w - s, v)


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(13)
    h = 1e-6
    for _ in range(300):
        d, w, v = random_regular_triple(rng)
        t = swivel_terms(tuple(d), tuple(w), tuple(v))
        fd_d = np.empty(3)
        fd_w = np.empty(3)
        for i in range(3):
            step = np.zeros(3)
            step[i] = h
            fd_d[i] = wrap_angle(psi_of(d + step, w, v) - psi_of(d - step, w, v)) / (2 * h)
            fd_w[i] = wrap_angle(psi_of(d, w + step, v) - psi_of(d, w - step, v)) / (2 * h)
        scale = max(1.0, np.abs(fd_d).max(), np.abs(fd_w).max())
        np.testing.assert_allclose(t.grad_d, fd_d, atol=1e-7 * scale)
        np.testing.assert_allclose(t.grad_w, fd_w, atol=1e-7 * scale)


def test_singularity_distances_are_the_geometric_ones():
    rng = np.random.default_rng(14)
    for _ in range(200):
        d, w, v = rng.normal(size=(3, 3))
        t = swivel_terms(tuple(d), tuple(w), tuple(v))
        w_hat = w / np.linalg.norm(w)
        v_hat = v / np.linalg.norm(v)
        assert t.elbow_offset_m == pytest.approx(np.linalg.norm(np.cross(d, w_hat)), rel=1e-9, abs=1e-12)
        assert t.wrist_offset_m == pytest.approx(np.linalg.norm(np.cross(w, v_hat)), rel=1e-9, abs=1e-12)
        assert t.singular_distance_m == min(t.elbow_offset_m, t.wrist_offset_m)


@pytest.mark.parametrize("offset", [1e-6, 1e-10, 1e-14])
def test_singularity_distances_stay_accurate_near_zero(offset):
    t = swivel_terms((offset, 0.0, 0.4), (0.0, 0.0, 0.79), (0.0, offset, 1.0))
    assert t.elbow_offset_m == pytest.approx(offset, rel=1e-9)
    assert t.wrist_offset_m == pytest.approx(0.79 * offset / math.hypot(1.0, offset), rel=1e-9)


def test_gradient_grows_like_one_over_the_distance_near_a_singularity():
    w = np.array([0.0, 0.0, 0.7])
    v = np.array([1.0, 0.0, 0.0])
    norms = []
    for offset in (1e-2, 1e-3, 1e-4):
        t = swivel_terms((0.0, offset, 0.35), tuple(w), tuple(v))  # elbow `offset` from the line S-W
        assert t.elbow_offset_m == pytest.approx(offset)
        norms.append(np.linalg.norm(t.grad_d))
    np.testing.assert_allclose(np.array(norms) * [1e-2, 1e-3, 1e-4], norms[0] * 1e-2, rtol=1e-9)


@pytest.mark.parametrize(
    "d, w",
    [
        ((0.0, 0.0, 0.4), (0.0, 0.0, 0.79)),  # stretched: E on S-W
        ((0.0, 0.0, 0.4), (0.0, 0.0, 0.0)),  # W on S
        ((0.3, 0.2, 0.1), (0.0, 0.0, 0.5)),  # S-W parallel to v
        ((0.3, 0.2, 0.1), (0.0, 0.0, -0.5)),  # S-W anti-parallel to v
    ],
)
def test_exact_singularities_give_finite_values_and_a_zero_gradient(d, w):
    t = swivel_terms(d, w, (0.0, 0.0, 1.0))
    assert all(math.isfinite(x) for x in (t.psi, *t.grad_d, *t.grad_w, t.elbow_offset_m, t.wrist_offset_m))
    assert t.grad_d == (0.0, 0.0, 0.0) and t.grad_w == (0.0, 0.0, 0.0)
    assert t.singular_distance_m == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize(
    "angle, wrapped",
    [(0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi), (-3 * math.pi, math.pi),
     (2 * math.pi + 0.5, 0.5), (-2 * math.pi - 0.5, -0.5), (7.0, 7.0 - 2 * math.pi)],
)
def test_wrap_angle_maps_onto_minus_pi_exclusive_to_pi(angle, wrapped):
    assert wrap_angle(angle) == pytest.approx(wrapped, abs=1e-12)
    assert -math.pi < wrap_angle(angle) <= math.pi


def test_psi_lies_in_minus_pi_exclusive_to_pi():
    rng = np.random.default_rng(15)
    for d, w, v in rng.normal(size=(500, 3, 3)):
        assert -math.pi < psi_of(d, w, v) <= math.pi
    assert psi_of((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)) == math.pi  # atan2(+-0, -1) edge
    assert psi_of((0.0, -1.0, -0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)) == math.pi


def test_psi_alone_equals_psi_of_the_full_terms():
    from teleop.controllers.swivel import swivel_psi, swivel_terms

    rng = np.random.default_rng(11)
    for _ in range(500):
        d, w, v = rng.normal(size=(3, 3))
        assert swivel_psi(d, w, v) == pytest.approx(swivel_terms(d, w, v).psi, abs=1e-14)


def test_psi_and_distance_without_the_gradient_agree_with_swivel_terms():
    from teleop.controllers.swivel import swivel_psi_distance

    rng = np.random.default_rng(12)
    for _ in range(300):
        d, w, v = rng.normal(size=(3, 3))
        t = swivel_terms(tuple(d), tuple(w), tuple(v))
        psi, distance = swivel_psi_distance(tuple(d), tuple(w), tuple(v))
        assert psi == t.psi and distance == pytest.approx(t.singular_distance_m, rel=1e-12, abs=1e-15)
    assert swivel_psi_distance((0.0, 0.0, 0.3), (0.0, 0.0, 0.6), (0.0, 0.0, 1.0)) == (0.0, 0.0)  # both singular
