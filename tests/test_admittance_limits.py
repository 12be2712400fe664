"""The admittance's two limits: velocity bounds per axis, and taking back part of the last step."""

import numpy as np
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.admittance import Admittance
from teleop.controllers.master_params import AdmittanceParams, WorkspaceParams

DT = 1e-3
LO, HI = np.array([-0.45, -0.45, -0.3]), np.array([0.45, 0.45, 0.3])


def make():
    a = Admittance(AdmittanceParams(), WorkspaceParams(), LO, HI, DT)
    a.reset(np.zeros(3), quat.IDENTITY)
    return a


def test_the_reference_never_leaves_its_velocity_bounds_and_moves_no_further_than_they_allow():
    rng = np.random.default_rng(0)
    a = make()
    v_min, v_max = np.array([-0.2, -0.05, -1.0]), np.array([0.1, 0.3, 1.0])
    for _ in range(3000):
        p0 = a.p_ref
        a.step(np.concatenate((rng.normal(0, 20, 3), np.zeros(3))), v_min, v_max)
        assert np.all(a.v_ref >= v_min) and np.all(a.v_ref <= v_max)
        dp = a.p_ref - p0
        assert np.all(dp >= v_min * DT - 1e-15) and np.all(dp <= v_max * DT + 1e-15)


def test_bounds_that_are_not_reached_change_nothing():
    free, bounded = make(), make()
    w = np.array([3.0, -2.0, 1.0, 0.1, 0.0, -0.1])
    for _ in range(500):
        free.step(w)
        bounded.step(w, np.full(3, -10.0), np.full(3, 10.0))
    np.testing.assert_array_equal(free.p_ref, bounded.p_ref)
    np.testing.assert_array_equal(free.v_ref, bounded.v_ref)


def test_a_push_against_a_bound_moves_at_the_bound_and_away_from_it_freely():
    a = make()
    v_min, v_max = np.array([-1.0, -1.0, -1.0]), np.array([0.05, 1.0, 1.0])
    for _ in range(1000):
        a.step(np.array([10.0, 0, 0, 0, 0, 0]), v_min, v_max)
    assert a.v_ref[0] == pytest.approx(0.05)
    x = a.p_ref[0]
    a.step(np.array([-300.0, 0, 0, 0, 0, 0]), v_min, v_max)
    assert a.v_ref[0] < 0.0 and a.p_ref[0] < x  # the bound toward +x does not hold back a pull toward -x


def stepped(seed=1):
    a = make()
    rng = np.random.default_rng(seed)
    for _ in range(200):
        a.step(np.concatenate((rng.normal(0, 5, 3), rng.normal(0, 0.2, 3))))
    before = (a.p_ref.copy(), a.v_ref.copy(), a.quat_ref.copy(), a.omega_ref.copy())
    a.step(np.array([8.0, -3.0, 2.0, 0.3, -0.2, 0.4]))
    return a, before


def test_taking_all_of_the_step_changes_nothing_and_none_of_it_restores_the_start_at_rest():
    a, _ = stepped()
    after = (a.p_ref.copy(), a.v_ref.copy(), a.quat_ref.copy(), a.omega_ref.copy())
    a.scale_last_step(1.0)
    for x, y in zip(after, (a.p_ref, a.v_ref, a.quat_ref, a.omega_ref)):
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-15)
    b, (p0, _, q0, _) = stepped()
    b.scale_last_step(0.0)
    np.testing.assert_array_equal(b.p_ref, p0)
    np.testing.assert_allclose(b.quat_ref, q0, atol=1e-15)
    assert not b.v_ref.any() and not b.omega_ref.any()


def test_a_fraction_of_the_step_moves_that_fraction_of_the_way_about_the_same_axis():
    a, (p0, _, q0, _) = stepped()
    full_p, full_v, full_q, full_w = a.p_ref.copy(), a.v_ref.copy(), a.quat_ref.copy(), a.omega_ref.copy()
    s = 0.3
    a.scale_last_step(s)
    np.testing.assert_allclose(a.p_ref - p0, s * (full_p - p0), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a.v_ref, s * full_v, rtol=1e-12)
    np.testing.assert_allclose(a.omega_ref, s * full_w, rtol=1e-12)
    rot_full = quat.to_rotation_vector(quat.multiply(full_q, quat.conjugate(q0)))
    rot = quat.to_rotation_vector(quat.multiply(a.quat_ref, quat.conjugate(q0)))
    np.testing.assert_allclose(rot, s * rot_full, rtol=1e-9, atol=1e-15)


def test_two_fractions_compose_to_their_product():
    a, _ = stepped()
    b, _ = stepped()
    a.scale_last_step(0.5)
    a.scale_last_step(0.4)
    b.scale_last_step(0.2)
    for x, y in ((a.p_ref, b.p_ref), (a.v_ref, b.v_ref), (a.quat_ref, b.quat_ref), (a.omega_ref, b.omega_ref)):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("s", [-0.1, 1.5, float("nan")])
def test_a_fraction_outside_zero_to_one_is_refused_naming_it(s):
    a, _ = stepped()
    with pytest.raises(ValueError, match=r"step fraction s = .*allowed 0 <= s <= 1"):
        a.scale_last_step(s)
