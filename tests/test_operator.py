"""The operator at the master's handle: minimum-jerk intent through the waypoints, the arm impedance's wrench,
and a push force that stays bounded when the handle is blocked."""

import math

import numpy as np
import pytest

from teleop.controllers import quaternion
from teleop.errors import ConfigError
from teleop.schema import build
from teleop.sim_hw.operator import ArmImpedance, HandOnPlant, Operator, OperatorParams, Waypoint

HOME = (0.0, 0.0, -0.71)


def q_of(rotation_vector):
    return tuple(quaternion.from_rotation_vector(np.array(rotation_vector, dtype=float)).tolist())


WAYPOINTS = (
    Waypoint(time_s=0.5, position_m=HOME),
    Waypoint(time_s=1.5, position_m=(0.10, -0.05, -0.75), orientation_wxyz=q_of([0.3, -0.2, 0.5])),
    Waypoint(time_s=2.0, position_m=(0.10, -0.05, -0.75), orientation_wxyz=q_of([0.3, -0.2, 0.5])),
    Waypoint(time_s=3.2, position_m=(-0.05, 0.02, -0.60), orientation_wxyz=q_of([-0.4, 0.1, -0.9])),
)
OPERATOR = Operator(OperatorParams(waypoints=WAYPOINTS))


def test_minimum_jerk_intent_hits_every_waypoint_at_rest():
    for wp in WAYPOINTS:
        p, q, v, w = OPERATOR.intent(wp.time_s)
        np.testing.assert_allclose(p, wp.position_m, atol=1e-15)
        assert abs(abs(q @ np.array(wp.orientation_wxyz)) - 1.0) < 1e-12  # the same rotation
        np.testing.assert_array_equal(v, 0.0)
        np.testing.assert_array_equal(w, 0.0)
    for t in (0.0, 0.2, 3.5, 10.0):  # holding still before the first and after the last
        p, q, v, w = OPERATOR.intent(t)
        np.testing.assert_allclose(p, (WAYPOINTS[0] if t < 1 else WAYPOINTS[-1]).position_m)
        assert not v.any() and not w.any()


def test_minimum_jerk_profile_is_symmetric_with_its_peak_speed_midway():
    p_mid, _, v_mid, _ = OPERATOR.intent(1.0)
    np.testing.assert_allclose(p_mid, 0.5 * (np.array(HOME) + WAYPOINTS[1].position_m), atol=1e-15)
    # peak speed of minimum jerk: 15/8 * distance / duration
    np.testing.assert_allclose(v_mid, 1.875 * (np.array(WAYPOINTS[1].position_m) - HOME) / 1.0, rtol=1e-12)


@pytest.mark.parametrize("t", [0.6, 0.93, 1.31, 2.2, 2.7, 3.15])
def test_intent_velocities_are_the_derivatives_of_the_intent_pose(t):
    h = 1e-6
    p1, q1, _, _ = OPERATOR.intent(t - h)
    p2, q2, _, _ = OPERATOR.intent(t + h)
    _, q, v, w = OPERATOR.intent(t)
    np.testing.assert_allclose(v, (p2 - p1) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(w, quaternion.error_vector(q2, q1) / (2 * h), atol=1e-7)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12


def test_orientation_turns_the_shorter_way():
    q = np.array(q_of([0.0, 0.0, 3.0]))
    op = Operator(OperatorParams(waypoints=(
        Waypoint(time_s=0.0, position_m=HOME, orientation_wxyz=tuple(q.tolist())),
        Waypoint(time_s=1.0, position_m=HOME, orientation_wxyz=tuple((-q).tolist())),  # the same rotation
        Waypoint(time_s=2.0, position_m=HOME, orientation_wxyz=q_of([0.0, 0.0, -3.0])),  # 0.28 rad further
    )))
    _, _, _, w = op.intent(0.5)
    np.testing.assert_allclose(w, 0.0, atol=1e-12)
    _, _, _, w = op.intent(1.5)
    assert w[2] > 0 and abs(w[2]) == pytest.approx(1.875 * (2 * math.pi - 6.0), rel=1e-9)


def random_handle_state(rng, t):
    p_i, q_i, v_i, w_i = OPERATOR.intent(t)
    p = p_i + rng.normal(0, 0.01, 3)
    R = quaternion.to_matrix(quaternion.multiply(quaternion.from_rotation_vector(rng.normal(0, 0.1, 3)), q_i))
    return p, R, v_i + rng.normal(0, 0.1, 3), w_i + rng.normal(0, 0.3, 3), rng.normal(0, 2.0, 6)


def test_free_motion_wrench_is_the_arm_impedance_minus_the_hand_inertia():
    arm = ArmImpedance()
    rng = np.random.default_rng(4)
    for t in rng.uniform(0.0, 3.5, 200):
        p, R, v, w, a = random_handle_state(rng, t)
        p_i, q_i, v_i, w_i = OPERATOR.intent(t)
        e = quaternion.error_vector(q_i, quaternion.from_matrix(R))
        force = arm.stiffness_n_per_m * (p_i - p) + arm.damping_n_s_per_m * (v_i - v) - arm.mass_kg * a[:3]
        torque = (arm.stiffness_n_m_per_rad * e + arm.damping_n_m_s_per_rad * (w_i - w)
                  - arm.inertia_kg_m2 * a[3:])
        wrench = OPERATOR.wrench_on_handle(t, p, R, v, w, a)
        np.testing.assert_allclose(wrench, np.concatenate((force, torque)), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(OPERATOR.wrench_on_handle(t, p, R, v, w, a[:3])[:3], force, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(OPERATOR.spring_damper_wrench(t, p, R, v, w), wrench + np.concatenate(
            (arm.mass_kg * a[:3], arm.inertia_kg_m2 * a[3:])), rtol=1e-9, atol=1e-9)


def test_push_force_stays_below_the_waypoint_maximum_when_the_handle_is_blocked():
    surface_z = -0.75
    op = Operator(OperatorParams(waypoints=(
        Waypoint(time_s=0.0, position_m=HOME),
        Waypoint(time_s=1.0, position_m=(0.0, 0.0, surface_z - 0.05), max_push_force_n=8.0),  # 5 cm into it
        Waypoint(time_s=3.0, position_m=(0.0, 0.0, surface_z - 0.05), max_push_force_n=8.0),
        Waypoint(time_s=4.0, position_m=HOME),
    )))
    arm = op.params.arm
    # a 3 kg handle carrying the hand's mass, on a stiff surface (1e5 N/m), 10 kHz semi-implicit Euler
    dt, mass = 1e-4, 3.0 + arm.mass_kg
    p, v = np.array(HOME), np.zeros(3)
    push, measured, speed, contact = [], [], [], []
    for i in range(50000):
        t = i * dt
        hand = op.spring_damper_wrench(t, p, np.eye(3), v, np.zeros(3))[:3]
        depth = surface_z - p[2]
        wall = max(0.0, 1e5 * depth - 50.0 * v[2]) if depth > 0 else 0.0
        a = (hand + np.array([0.0, 0.0, wall])) / mass
        measured.append(op.wrench_on_handle(t, p, np.eye(3), v, np.zeros(3), a)[:3])  # what the JR3 sees
        push.append(np.linalg.norm(hand))
        speed.append(np.linalg.norm(v))
        contact.append(depth > 0)
        v = v + dt * a
        p = p + dt * v
    push, speed, contact, measured = np.array(push), np.array(speed), np.array(contact), np.array(measured)
    assert contact[18000:30000].all()  # 1.8 s .. 3 s: the handle has stopped bouncing and rests on the surface
    rest = slice(25000, 30000)
    assert push[rest].max() <= 8.0 + 1e-2 and push[rest].mean() == pytest.approx(8.0, abs=1e-3)
    assert np.linalg.norm(measured[rest], axis=1).max() <= 8.0 + 1e-2
    # on the way in, the hold and the way out only the arm's passive damping adds to the limit
    assert np.all(push <= 8.0 + arm.damping_n_s_per_m * speed + 1e-9)
    assert not contact[-5000:].any()  # and letting go when the intent turns back


def test_static_blocked_handle_feels_exactly_the_limit():
    op = Operator(OperatorParams(waypoints=(
        Waypoint(time_s=0.0, position_m=HOME),
        Waypoint(time_s=1.0, position_m=(0.0, 0.3, -0.71), max_push_force_n=12.0),
    )))
    for t in np.linspace(0.0, 2.0, 81):
        f = op.wrench_on_handle(t, np.array(HOME), np.eye(3), np.zeros(3), np.zeros(3), np.zeros(6))
        k_dx = op.params.arm.stiffness_n_per_m * (op.intent(t)[0] - HOME)
        assert np.linalg.norm(f[:3]) <= 12.0 + 1e-12
        if t >= 1.0:
            np.testing.assert_allclose(f[:3], [0.0, 12.0, 0.0], atol=1e-12)
        if np.linalg.norm(k_dx + op.params.arm.damping_n_s_per_m * op.intent(t)[2]) < 12.0:
            np.testing.assert_allclose(f[:3], k_dx + op.params.arm.damping_n_s_per_m * op.intent(t)[2], atol=1e-12)


def test_without_a_waypoint_limit_the_arm_pushes_at_most_its_max_force():
    op = Operator(OperatorParams(waypoints=(Waypoint(time_s=0.0, position_m=HOME),)))
    f = op.wrench_on_handle(1.0, np.array([0.0, 0.0, 0.5]), np.eye(3), np.zeros(3), np.zeros(3), np.zeros(6))
    np.testing.assert_allclose(f[:3], [0.0, 0.0, -op.params.arm.max_force_n])
    R = quaternion.to_matrix(np.array(q_of([0.0, 2.0, 0.0])))
    f = op.wrench_on_handle(1.0, np.array(HOME), R, np.zeros(3), np.zeros(3), np.zeros(6))
    np.testing.assert_allclose(f[3:], [0.0, -op.params.arm.max_torque_nm, 0.0], atol=1e-12)


def test_operator_script_from_toml_tables_is_checked():
    table = {
        "arm": {"mass_kg": 1.5, "stiffness_n_per_m": 300.0},
        "waypoints": [
            {"time_s": 0.0, "position_m": [0.0, 0.0, -0.71]},
            {"time_s": 2.0, "position_m": [0.1, 0.0, -0.71], "orientation_wxyz": [0.0, 1.0, 0.0, 0.0],
             "max_push_force_n": 5.0},
        ],
    }
    params = build(OperatorParams, table, "scenario.toml", "operator")
    assert params.arm.mass_kg == 1.5 and params.waypoints[1].max_push_force_n == 5.0
    assert Operator(params).push_limit_n(1.0) == 5.0
    with pytest.raises(ConfigError, match=r"operator.arm.damping_n_s_per_m = 40.0: allowed >= 5 and <= 25"):
        build(OperatorParams, {**table, "arm": {"damping_n_s_per_m": 40.0}}, "scenario.toml", "operator")
    late_first = {**table, "waypoints": [table["waypoints"][1], table["waypoints"][0]]}
    with pytest.raises(ConfigError, match=r"waypoints\[1\].time_s"):
        build(OperatorParams, late_first, "scenario.toml", "operator")
    with pytest.raises(ValueError, match="orientation_wxyz"):
        Waypoint(time_s=0.0, position_m=HOME, orientation_wxyz=(0.0, 0.0, 0.0, 0.0))


def test_hand_on_plant_evaluates_the_intent_at_the_start_of_each_sub_step():
    hand = HandOnPlant(OPERATOR, start_time_s=1.0)
    p, R, v, w = np.array(HOME), np.eye(3), np.zeros(3), np.zeros(3)
    for k in range(5):
        np.testing.assert_allclose(hand(p, R, v, w, 1e-4), OPERATOR.spring_damper_wrench(1.0 + k * 1e-4, p, R, v, w),
                                   rtol=1e-9, atol=1e-12)
    assert hand.time_s == pytest.approx(1.0005, abs=1e-15)
