"""The master's reference limits: speed limits from the inverse function's Jacobian, braking toward a wall, and
the fraction of a joint step that fits the joint limits."""

from pathlib import Path

import numpy as np
import pytest

from teleop.controllers.models import master_model
from teleop.controllers.reference_limits import (ColumnScaledSpeedLimits, axis_speed_limits, step_scale,
                                                 wall_approach_bounds)
from teleop.controllers.vishard10_kinematics import ViSHaRD10Kinematics
from teleop.rt.config import load_master_config

CFG = load_master_config(Path(__file__).resolve().parents[1] / "config/master.toml")
MODEL = master_model(CFG)
KIN = ViSHaRD10Kinematics(MODEL)
VEL = MODEL.limits.velocity_rad_s
# q' = T q_trans' for the translation alone
T = np.stack([KIN.assemble_velocity(e, np.zeros(4)) for e in np.eye(6)], axis=1)


def random_positions(rng, n, fraction=0.97):
    """Handle positions spread over the inverse function's domain, up to `fraction` of the way to its edges."""
    g = KIN.geometry
    half = fraction * np.array((2 * g.l3, 2 * g.l1, 2 * g.l6))
    return KIN.workspace_centre() + rng.uniform(-1, 1, size=(n, 3)) * half


def test_no_handle_velocity_within_the_axis_limits_asks_a_joint_for_more_than_its_limit():
    rng = np.random.default_rng(0)
    for p in random_positions(rng, 300):
        jac10 = T @ KIN.inverse_function_jacobian(p)
        limit = axis_speed_limits(jac10, VEL)
        # the worst velocities are the corners of the box |v_i| <= limit_i
        for signs in np.array(np.meshgrid(*[[-1, 1]] * 3)).T.reshape(-1, 3):
            assert np.all(np.abs(jac10 @ (signs * limit)) <= VEL * (1 + 1e-12))
        for v in rng.uniform(-1, 1, size=(20, 3)) * limit:
            assert np.all(np.abs(jac10 @ v) <= VEL * (1 + 1e-12))


def test_each_axis_limit_is_where_some_joint_uses_up_its_share():
    """Each joint's velocity limit is shared equally among the axes that move it; at an axis's limit one joint
    uses exactly its share (nothing is given away), none more."""
    rng = np.random.default_rng(1)
    for p in random_positions(rng, 100):
        jac10 = T @ KIN.inverse_function_jacobian(p)
        limit = axis_speed_limits(jac10, VEL)
        axes_per_joint = np.count_nonzero(np.abs(jac10) > 1e-12, axis=1)
        for axis in range(3):
            used = np.abs(jac10[:, axis]) * limit[axis] * axes_per_joint / VEL
            assert used.max() == pytest.approx(1.0, rel=1e-12)


def test_the_per_cycle_form_gives_the_same_limits_as_the_general_one_everywhere():
    """Each column of the inverse function's Jacobian is a fixed vector times one scalar, so the limits taken
    once at the centre and rescaled by one entry per column are those of the full computation."""
    limits = ColumnScaledSpeedLimits(KIN.inverse_function_jacobian(KIN.workspace_centre()), T, VEL)
    for p in random_positions(np.random.default_rng(3), 300, fraction=0.999):
        jac = KIN.inverse_function_jacobian(p)
        np.testing.assert_allclose(limits(jac), axis_speed_limits(T @ jac, VEL), rtol=1e-12)


def test_the_axis_limits_fall_to_zero_toward_the_singular_edges():
    g = KIN.geometry
    c = KIN.workspace_centre()
    speeds = []
    for frac in (0.0, 0.9, 0.99, 0.9999):
        p = c + np.array((frac * 2 * g.l3, 0.0, 0.0))
        speeds.append(axis_speed_limits(T @ KIN.inverse_function_jacobian(p), VEL)[0])
    assert speeds == sorted(speeds, reverse=True) and speeds[-1] < 0.02 * speeds[0]
    # at the centre, x: q4 = -2 acos(x / 2 l3), |dq4/dx| = 1 / l3 = 4 rad/m, its 3 rad/s give 0.75 m/s
    assert speeds[0] == pytest.approx(VEL[3] * g.l3, rel=1e-12)


def test_an_axis_that_moves_no_joint_is_not_limited():
    jac = np.array([[2.0, 0.0], [1.0, 0.0]])
    np.testing.assert_array_equal(axis_speed_limits(jac, np.array([4.0, 1.0])), [1.0, np.inf])  # min(4 / 2, 1 / 1)


def test_toward_a_wall_the_speed_allows_stopping_at_the_deceleration():
    lo, hi = np.array([-0.4, -0.4, -1.0]), np.array([0.4, 0.4, -0.4])
    a, v_e = 5.0, 0.1
    for d in (0.0, 0.001, 0.01, 0.1):
        p = np.array([hi[0] - d, lo[1] + d, 0.5 * (lo[2] + hi[2])])
        v_min, v_max = wall_approach_bounds(p, lo, hi, a, v_e)
        # v^2 = v_e^2 + 2 a d: from that speed, braking at a reaches the wall's plane at v_e
        assert v_max[0] ** 2 == pytest.approx(v_e**2 + 2 * a * d) and v_min[1] ** 2 == pytest.approx(v_e**2 + 2 * a * d)
        # away from the wall the bound is that of the far wall, 0.8 m away
        assert -v_min[0] == pytest.approx(np.sqrt(v_e**2 + 2 * a * (p[0] - lo[0])))
    # beyond a wall: deeper only at the entry speed
    v_min, v_max = wall_approach_bounds(hi + 0.01, lo, hi, a, v_e)
    np.testing.assert_allclose(v_max, v_e)


def test_a_reference_braking_at_the_bound_reaches_the_wall_at_the_entry_speed():
    """Driven at the bound from far away, the reference decelerates at no more than a (plus one sample's
    discretisation) and crosses the wall's plane at no more than v_e."""
    lo, hi = np.full(3, -1.0), np.array([0.3, 1.0, 1.0])
    a, v_e, dt = 5.0, 0.1, 1e-3
    p, v = np.zeros(3), 0.0
    speeds = []
    while p[0] <= hi[0]:
        v = wall_approach_bounds(p, lo, hi, a, v_e)[1][0]
        speeds.append(v)
        p[0] += v * dt
    decel = -np.diff(speeds) / dt
    assert decel.max() <= a * (1 + a * dt / v_e)  # explicit steps: the speed falls by a dt / v more per step
    assert speeds[-1] <= v_e + a * dt


def test_step_scale_keeps_every_joint_within_its_limits_and_is_the_largest_that_does():
    rng = np.random.default_rng(2)
    n = 10
    q_min, q_max = -np.ones(n), np.ones(n)
    max_step = rng.uniform(0.01, 0.1, n)
    for _ in range(500):
        q_prev = rng.uniform(-1, 1, n)
        q_next = q_prev + rng.normal(0, 0.06, n)
        s, joint = step_scale(q_prev, q_next, max_step, q_min, q_max)
        q = q_prev + s * (q_next - q_prev)
        assert 0.0 <= s <= 1.0
        assert np.all(np.abs(q - q_prev) <= max_step * (1 + 1e-12))
        assert np.all((q >= q_min - 1e-12) & (q <= q_max + 1e-12))
        if s < 1.0:  # a little more would break the limit of the joint it names
            q_more = q_prev + (s * (1 + 1e-6)) * (q_next - q_prev)
            too_fast = abs(q_more[joint] - q_prev[joint]) > max_step[joint]
            assert too_fast or not q_min[joint] <= q_more[joint] <= q_max[joint]
        else:
            assert joint == -1


def test_a_joint_outside_its_limits_may_come_back_but_not_go_further():
    q_min, q_max, big = np.array([0.0, 0.0]), np.array([1.0, 1.0]), np.array([1.0, 1.0])
    q_prev = np.array([1.1, 0.5])  # joint 0 beyond its upper limit
    assert step_scale(q_prev, np.array([1.2, 0.6]), big, q_min, q_max) == (0.0, 0)
    assert step_scale(q_prev, np.array([1.0, 0.6]), big, q_min, q_max) == (1.0, -1)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_step_is_not_taken(bad):
    q_prev = np.zeros(3)
    q_next = np.array([0.01, bad, 0.0])
    s, joint = step_scale(q_prev, q_next, np.full(3, 0.1), -np.ones(3), np.ones(3))
    assert s == 0.0 and joint == 1
