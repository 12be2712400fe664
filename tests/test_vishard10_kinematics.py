"""Partitioned inverse kinematics of ViSHaRD10: inverse function (4)-(6) and pseudoinverse control (7)."""

from __future__ import annotations

import dataclasses
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.models import master_model
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.rotational_ik import (
    DAMPING_ONSET,
    MAX_MANIPULABILITY,
    RotationalIK,
    handle_quaternion,
    manipulability,
    manipulability_gradient,
    rotational_jacobian,
)
from teleop.controllers.vishard10_kinematics import ViSHaRD10Kinematics
from teleop.errors import ModelError
from teleop.rt.config import load_master_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "master.toml"
URDF = ROOT / "teleop" / "models" / "vishard10.urdf"
TRANS = [0, 1, 2, 3, 5, 6]  # indices of q1, q2, q3, q4, q6, q7 in q
ROT = [4, 7, 8, 9]  # indices of q5, q8, q9, q10 in q


@pytest.fixture(scope="module")
def cfg():
    return load_master_config(CONFIG)


@pytest.fixture(scope="module")
def robot(cfg):
    return master_model(cfg)


@pytest.fixture(scope="module")
def kin(robot):
    return ViSHaRD10Kinematics(robot)


@pytest.fixture(scope="module")
def box(kin, cfg):
    return kin.workspace_bounds(cfg.workspace)


@pytest.fixture
def rng():
    return np.random.default_rng(20240607)


def _pin_handle(robot, q):
    pin.framesForwardKinematics(robot.model, robot.data, q)
    placement = robot.data.oMf[robot.frame_id("handle")]
    return placement.translation.copy(), placement.rotation.copy()


def _box_samples(box, rng, n):
    lo, hi = box
    corners = np.array([[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)])
    return np.vstack([corners, rng.uniform(lo, hi, (n - len(corners), 3))])


# --- the inverse function (4)-(6) -----------------------------------------------------------------------


def test_urdf_fk_of_the_inverse_function_is_the_handle_position_across_the_workspace(robot, kin, box, rng):
    for p in _box_samples(box, rng, 1000):
        q_rot_star = rng.uniform(-math.pi, math.pi, 4)
        q = kin.assemble(kin.inverse_function(p), q_rot_star)
        position, rotation = _pin_handle(robot, q)
        np.testing.assert_allclose(position, p, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rotation, quat.to_matrix(handle_quaternion(q_rot_star)), rtol=0, atol=1e-12)


def test_inverse_function_covers_its_whole_open_domain(robot, kin, rng):
    # beyond the workspace box, up to the singular edges
    g = kin.geometry
    half = 0.999 * np.array([2 * g.l3, 2 * g.l1, 2 * g.l6])
    for xyz in rng.uniform(-half, half, (200, 3)):
        p = xyz - np.array([0.0, 0.0, g.l5v])
        position, _ = _pin_handle(robot, kin.assemble(kin.inverse_function(p), np.zeros(4)))
        np.testing.assert_allclose(position, p, rtol=0, atol=1e-9)


def test_handle_position_and_rotational_part_agree_with_the_urdf_for_any_q(robot, kin, rng):
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    for q in rng.uniform(lo, hi, (200, 10)):
        position, rotation = _pin_handle(robot, q)
        np.testing.assert_allclose(kin.handle_position(q), position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(quat.to_matrix(handle_quaternion(kin.rotational_part(q))), rotation, atol=1e-12)


def test_split_undoes_assemble(kin, box, rng):
    for p in _box_samples(box, rng, 100):
        q_rot_star = rng.uniform(-3, 3, 4)
        p_back, q_rot_back = kin.split(kin.assemble(kin.inverse_function(p), q_rot_star))
        np.testing.assert_allclose(p_back, p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(q_rot_back, q_rot_star, rtol=0, atol=1e-12)


def test_translation_and_rotation_are_decoupled(robot, kin, box, rng):
    p = rng.uniform(*box)
    q_trans = kin.inverse_function(p)
    # the rotational joints do not move the handle centre ...
    for q_rot_star in rng.uniform(-3, 3, (20, 4)):
        np.testing.assert_allclose(_pin_handle(robot, kin.assemble(q_trans, q_rot_star))[0], p, atol=1e-12)
    # ... and the translation does not turn the handle
    q_rot_star = rng.uniform(-3, 3, 4)
    rotation = quat.to_matrix(handle_quaternion(q_rot_star))
    for p_other in rng.uniform(*box, (20, 3)):
        q = kin.assemble(kin.inverse_function(p_other), q_rot_star)
        np.testing.assert_allclose(_pin_handle(robot, q)[1], rotation, atol=1e-12)


def test_a_closed_task_space_loop_is_a_closed_joint_space_loop(kin, box):
    lo, hi = box
    centre, half = 0.5 * (lo + hi), 0.45 * (hi - lo)
    t = np.linspace(0.0, 2 * math.pi, 4000, endpoint=False)
    # a figure-eight with a vertical wobble, touching most of the box, closed on its first point
    loop = centre + half * np.stack([np.sin(t), np.sin(2 * t), np.sin(3 * t)], axis=1)
    loop = np.vstack([loop, loop[:1]])
    q_path = np.array([kin.inverse_function(p) for p in loop])
    np.testing.assert_array_equal(q_path[-1], kin.inverse_function(loop[0]))  # cyclic: back exactly
    np.testing.assert_allclose(q_path[-1], q_path[0], rtol=0, atol=1e-12)
    # continuous: no branch switch anywhere along the way
    assert np.abs(np.diff(q_path, axis=0)).max() < 0.01
    # integrating the velocity references q' = J p' (as the master does) closes the loop too
    q = q_path[0].copy()
    for p0, p1 in zip(loop[:-1], loop[1:]):
        q = q + kin.inverse_function_jacobian(0.5 * (p0 + p1)) @ (p1 - p0)
    np.testing.assert_allclose(q, q_path[0], rtol=0, atol=1e-5)


def test_inverse_function_jacobian_matches_central_differences(kin, box, rng):
    h = 1e-6
    for p in _box_samples(box, rng, 50):
        q, jac = kin.inverse_function_and_jacobian(p)
        np.testing.assert_array_equal(q, kin.inverse_function(p))
        np.testing.assert_array_equal(jac, kin.inverse_function_jacobian(p))
        fd = np.column_stack(
            [(kin.inverse_function(p + h * e) - kin.inverse_function(p - h * e)) / (2 * h) for e in np.eye(3)]
        )
        np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-7)


def test_inverse_function_jacobian_maps_handle_velocity_through_the_urdf(robot, kin, box, rng):
    # Pinocchio's linear handle Jacobian times dq/dq_trans times J_inv is the identity
    dq_dqtrans = np.column_stack([kin.assemble(e, np.zeros(4)) for e in np.eye(6)])  # (10, 6), assemble is linear
    fid = robot.frame_id("handle")
    for p in _box_samples(box, rng, 20):
        q = kin.assemble(kin.inverse_function(p), rng.uniform(-3, 3, 4))
        jac = pin.computeFrameJacobian(robot.model, robot.data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(jac[:3] @ dq_dqtrans @ kin.inverse_function_jacobian(p), np.eye(3), atol=1e-9)
        np.testing.assert_allclose(jac[3:] @ dq_dqtrans, 0.0, atol=1e-12)  # and no rotation


def test_assemble_velocity_is_the_derivative_of_assemble(kin, rng):
    q_trans, q_rot_star = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 4)
    dq_trans, dq_rot_star = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 4)
    h = 1e-6
    fd = (kin.assemble(q_trans + h * dq_trans, q_rot_star + h * dq_rot_star) - kin.assemble(q_trans, q_rot_star)) / h
    np.testing.assert_allclose(kin.assemble_velocity(dq_trans, dq_rot_star), fd, atol=1e-8)


@pytest.mark.parametrize(
    "p",
    [(0.5, 0.0, -0.71), (-0.5, 0.0, -0.71), (0.0, 0.5001, -0.71), (0.0, 0.0, -0.71 + 0.425), (0.0, 0.0, -1.2),
     (math.nan, 0.0, -0.71)],
)
def test_outside_the_open_domain_the_inverse_function_refuses(kin, p):
    with pytest.raises(ValueError, match="outside the inverse function's domain"):
        kin.inverse_function(np.array(p))
    with pytest.raises(ValueError):
        kin.inverse_function_jacobian(np.array(p))


# --- workspace and home ---------------------------------------------------------------------------------


def test_workspace_box_is_the_inverse_functions_square_cut_to_the_height(kin, box, cfg):
    lo, hi = box
    ws = cfg.workspace
    g = kin.geometry
    hz = min(ws.height_m / 2, 2 * g.l6 - ws.margin_m)
    np.testing.assert_allclose(lo, [-(2 * g.l3 - ws.margin_m), -(2 * g.l1 - ws.margin_m), -g.l5v - hz])
    np.testing.assert_allclose(hi, [2 * g.l3 - ws.margin_m, 2 * g.l1 - ws.margin_m, -g.l5v + hz])
    np.testing.assert_allclose(0.5 * (lo + hi), kin.workspace_centre())
    assert np.hypot(hi[0], hi[1]) < 0.85  # inside the 1.7 m cylinder
    with pytest.raises(ValueError, match="margin"):
        kin.workspace_bounds(dataclasses.replace(ws, margin_m=0.45))


def test_home_puts_the_handle_at_the_centre_with_the_best_manipulability(robot, kin):
    q = kin.home_q()
    np.testing.assert_allclose(_pin_handle(robot, q)[0], kin.workspace_centre(), atol=1e-12)
    assert manipulability(kin.rotational_part(q)) == pytest.approx(MAX_MANIPULABILITY)
    assert np.all(q > robot.model.lowerPositionLimit) and np.all(q < robot.model.upperPositionLimit)


def test_the_whole_workspace_is_inside_the_joint_limits(robot, kin, box, rng):
    # any heading, tilts within |q8*| <= pi/2 and |q9| <= 1.5 rad
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    margin = 0.05  # [rad]
    for p in _box_samples(box, rng, 500):
        q_rot_star = rng.uniform([-math.pi, -math.pi / 2, -1.5, -math.pi], [math.pi, math.pi / 2, 1.5, math.pi])
        q = kin.assemble(kin.inverse_function(p), q_rot_star)
        assert np.all(q > lo + margin) and np.all(q < hi - margin), (p, q)


# --- the rotational part (7) ----------------------------------------------------------------------------


def _numeric_manipulability(q_rot_star):
    j = rotational_jacobian(q_rot_star)
    return math.sqrt(max(np.linalg.det(j @ j.T), 0.0))


def test_handle_quaternion_is_the_product_of_the_four_joint_rotations(rng):
    axes = np.eye(3)[[2, 1, 0, 2]]
    for q_rot_star in rng.uniform(-4, 4, (50, 4)):
        expected = quat.IDENTITY
        for axis, angle in zip(axes, q_rot_star):
            expected = quat.multiply(expected, quat.from_rotation_vector(axis * angle))
        got = handle_quaternion(q_rot_star)
        assert abs(np.dot(got, expected)) == pytest.approx(1.0, abs=1e-12)  # same rotation (q or -q)
        assert np.linalg.norm(got) == pytest.approx(1.0, abs=1e-12)


def test_rotational_jacobian_matches_central_differences_of_the_orientation(rng):
    h = 1e-6
    for q_rot_star in rng.uniform(-3, 3, (50, 4)):
        # the world-frame rotation from q - h e to q + h e, over 2 h
        fd = np.column_stack(
            [
                quat.error_vector(handle_quaternion(q_rot_star + h * e), handle_quaternion(q_rot_star - h * e))
                for e in np.eye(4)
            ]
        ) / (2 * h)
        np.testing.assert_allclose(rotational_jacobian(q_rot_star), fd, atol=1e-8)


def test_rotational_jacobian_is_pinocchios_angular_jacobian_through_q_rot_star(robot, kin, box, rng):
    fid = robot.frame_id("handle")
    for p in _box_samples(box, rng, 20):
        q_rot_star = rng.uniform(-3, 3, 4)
        q = kin.assemble(kin.inverse_function(p), q_rot_star)
        jac = pin.computeFrameJacobian(robot.model, robot.data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        # dq/dq_rot_star picks q5, q8, q9, q10 with unit weight (q5 = q5* - ..., q8 = q8* - ...)
        np.testing.assert_allclose(rotational_jacobian(q_rot_star), jac[3:, ROT], atol=1e-12)
        np.testing.assert_allclose(jac[:3, ROT], 0.0, atol=1e-12)  # the handle centre stays put


def test_manipulability_is_sqrt_det_and_its_gradient_matches_central_differences(rng):
    h = 1e-6
    samples = np.vstack([rng.uniform(-3, 3, (100, 4)), [[0.3, 1.2, 1.4, -0.2], [0.0, 1.5, 1.5, 0.0]]])
    for q_rot_star in samples:
        m = manipulability(q_rot_star)
        assert m == pytest.approx(_numeric_manipulability(q_rot_star), abs=1e-12)
        assert 0.0 <= m <= MAX_MANIPULABILITY + 1e-15
        fd = np.array(
            [
                (_numeric_manipulability(q_rot_star + h * e) - _numeric_manipulability(q_rot_star - h * e)) / (2 * h)
                for e in np.eye(4)
            ]
        )
        np.testing.assert_allclose(manipulability_gradient(q_rot_star), fd, atol=1e-7)


def test_rates_realise_the_angular_velocity_and_the_null_space_term_raises_m(cfg, rng):
    ik = RotationalIK(cfg.inverse_kinematics)
    alpha = cfg.inverse_kinematics.nullspace_gain
    for q_rot_star in rng.uniform(-1.4, 1.4, (100, 4)):
        if manipulability(q_rot_star) < DAMPING_ONSET:
            continue
        j = rotational_jacobian(q_rot_star)
        omega = rng.normal(size=3)
        rates = ik.rates(q_rot_star, omega)
        np.testing.assert_allclose(j @ rates, omega, atol=1e-12)
        # the homogeneous part: no handle motion, m does not decrease
        self_motion = ik.rates(q_rot_star, np.zeros(3))
        np.testing.assert_allclose(j @ self_motion, 0.0, atol=1e-12)
        assert manipulability_gradient(q_rot_star) @ self_motion >= 0.0
        # and it is the (I - J^# J) projection of alpha grad m, with J^# the Moore-Penrose inverse
        pinv = np.linalg.pinv(j)
        expected = pinv @ omega + (np.eye(4) - pinv @ j) @ (alpha * manipulability_gradient(q_rot_star))
        np.testing.assert_allclose(rates, expected, atol=1e-10)


def test_rates_stay_bounded_at_the_singular_configuration(cfg):
    ik = RotationalIK(cfg.inverse_kinematics)
    singular = np.array([0.4, math.pi / 2, math.pi / 2, -0.3])
    assert manipulability(singular) < 1e-12
    for omega in np.eye(3):
        rates = ik.rates(singular, omega)
        assert np.all(np.isfinite(rates))
        # damped: |J^# w| <= |w| / (2 lambda) with lambda = sqrt(manipulability_damping)
        assert np.linalg.norm(rates) <= 1.0 / (2.0 * math.sqrt(cfg.inverse_kinematics.manipulability_damping)) + 1e-9


def test_step_integrates_the_rates_with_the_orientation_correction(cfg, rng):
    ik = RotationalIK(cfg.inverse_kinematics)
    k_o = cfg.inverse_kinematics.orientation_gain_per_s
    q_rot_star = rng.uniform(-1, 1, 4)
    target = quat.integrate_world(handle_quaternion(q_rot_star), np.array([0.01, -0.02, 0.015]), 1.0)
    omega_ref = np.array([0.3, -0.1, 0.2])
    dt = 1e-3
    q_next, rates = ik.step(q_rot_star, target, omega_ref, dt)
    w = omega_ref + k_o * quat.error_vector(target, handle_quaternion(q_rot_star))
    np.testing.assert_allclose(rates, ik.rates(q_rot_star, w), atol=1e-14)
    np.testing.assert_allclose(q_next, q_rot_star + dt * rates, atol=1e-15)


def test_step_pulls_a_wrong_orientation_back_to_the_reference(cfg):
    ik = RotationalIK(cfg.inverse_kinematics)
    target = handle_quaternion(np.array([0.5, 0.3, -0.2, 0.1]))
    q_rot_star = np.zeros(4)
    for _ in range(500):  # 0.5 s, 15 time constants at K_o = 30/s
        q_rot_star, _ = ik.step(q_rot_star, target, np.zeros(3), 1e-3)
    assert np.linalg.norm(quat.error_vector(target, handle_quaternion(q_rot_star))) < 1e-5


# Smooth orientation paths: R(t) = Rz(a) Rx(b) Ry(c) Rz(d), each angle a sum of two sinusoids of random amplitude,
# sign and frequency (0.3-1.5 rad/s), zero at t = 0. Peaks: pi for a and d (the handle turns through up to 2 pi),
# 1.4 rad for b and c (handle tilts up to ~85 deg, where m could be as low as sqrt(2) cos(85 deg) = 0.12).
PATH_AMPLITUDE = np.array([math.pi, 1.4, 1.4, math.pi])
PATH_AXES = np.eye(3)[[2, 0, 1, 2]]
DT = 1e-3
PATH_STEPS = 4000
# Observed over 30 such paths with the config's gains (nullspace_gain = 2): m >= 0.61, tracking error
# <= 1.7e-4 rad, |q9| <= 1.45 rad. The bounds leave margin; RotationalIK's docstring states the same.
MANIPULABILITY_BOUND = 0.45
TRACKING_BOUND_RAD = 1e-3


def _orientation_path(rng):
    amp = rng.uniform(0.3, 1.0, (4, 2))
    amp *= (PATH_AMPLITUDE / amp.sum(axis=1))[:, None] * rng.choice([-1.0, 1.0], (4, 2))
    freq = rng.uniform(0.3, 1.5, (4, 2))
    t = np.arange(PATH_STEPS)[:, None, None] * DT
    angles = (amp * np.sin(freq * t)).sum(axis=2)
    rates = (amp * freq * np.cos(freq * t)).sum(axis=2)
    path = []
    for ang, dang in zip(angles, rates):
        q, omega = quat.IDENTITY, np.zeros(3)
        for axis, angle, rate in zip(PATH_AXES, ang, dang):
            omega = omega + rate * (quat.to_matrix(q) @ axis)  # each rotation's axis in the world, times its rate
            q = quat.multiply(q, quat.from_rotation_vector(axis * angle))
        path.append((q, omega))
    return path


def _track(ik, path):
    q_rot_star = np.zeros(4)  # the paths start at the identity
    worst_m, worst_error, worst_q9 = math.inf, 0.0, 0.0
    for q_ref, omega_ref in path:
        error = np.linalg.norm(quat.error_vector(q_ref, handle_quaternion(q_rot_star)))
        worst_error = max(worst_error, error)
        worst_m = min(worst_m, manipulability(q_rot_star))
        worst_q9 = max(worst_q9, abs(q_rot_star[2]))
        q_rot_star, _ = ik.step(q_rot_star, q_ref, omega_ref, DT)
    return worst_m, worst_error, worst_q9


def test_orientation_paths_with_large_rotations_are_tracked_with_manipulability_kept_up(cfg):
    rng = np.random.default_rng(7)
    ik = RotationalIK(cfg.inverse_kinematics)
    q9_limit = cfg.robot.joints[8].position_max_rad
    for _ in range(6):
        m, error, q9 = _track(ik, _orientation_path(rng))
        assert m >= MANIPULABILITY_BOUND
        assert error <= TRACKING_BOUND_RAD
        assert q9 < q9_limit


@pytest.mark.parametrize("nullspace_gain", [0.0, 2.0])
def test_holding_an_orientation_the_null_space_term_climbs_to_the_best_manipulability(cfg, nullspace_gain):
    ik = RotationalIK(dataclasses.replace(cfg.inverse_kinematics, nullspace_gain=nullspace_gain))
    # the handle tilted ~73 deg, shared unequally between q8* and q9 (on q8* = +-q9 exactly the gradient has no
    # component along the self-motion: m is at a minimum there, and the climb starts only once off it)
    q_rot_star = np.array([0.3, 1.15, 0.8, -0.4])
    target = handle_quaternion(q_rot_star)
    m0 = manipulability(q_rot_star)
    for _ in range(3000):  # 3 s
        q_rot_star, _ = ik.step(q_rot_star, target, np.zeros(3), DT)
        assert np.linalg.norm(quat.error_vector(target, handle_quaternion(q_rot_star))) < 1e-5  # the handle holds
    if nullspace_gain == 0.0:
        assert manipulability(q_rot_star) == pytest.approx(m0, abs=1e-9)  # no self-motion without the gradient
    else:
        assert m0 < 1.1 and manipulability(q_rot_star) > 0.99 * MAX_MANIPULABILITY


# --- structure checks -----------------------------------------------------------------------------------


def _edit(root: ET.Element, joint: str, attribute: str, value: str, element: str = "origin"):
    node = root.find(f"joint[@name='{joint}']/{element}")
    node.set(attribute, value)


@pytest.mark.parametrize(
    "joint, element, attribute, value, message",
    [
        ("q9", "origin", "xyz", "0 -0.48 0", r"l8 = 0\.48 m must equal l5h = 0\.47"),
        ("q3", "origin", "xyz", "0.26 0 0", r"l2 = 0\.26 m must equal l1 = 0\.25"),
        ("q5", "origin", "xyz", "0.24 0 0", r"l4 = 0\.24 m must equal l3 = 0\.25"),
        ("q8", "origin", "xyz", "0 0 0.2", r"l7 = 0\.2 m must equal l6 = 0\.212"),
        ("q1", "origin", "xyz", "0.1 0 0", r"joint q1 .*base origin"),
        ("q7", "origin", "xyz", "0.01 0 0.212", r"joint q7 .*link 6 along z"),
        ("q9", "axis", "xyz", "0 1 0", r"joint q9 .*about \+x"),
        ("q6", "origin", "rpy", "0 0 0.1", r"joint q6's frame is rotated"),
        ("handle_joint", "origin", "xyz", "0 0 0.01", r"handle frame 'handle' is offset"),
    ],
)
def test_a_urdf_of_another_structure_is_refused_naming_what_differs(
    cfg, tmp_path, joint, element, attribute, value, message
):
    tree = ET.parse(URDF)
    _edit(tree.getroot(), joint, attribute, value, element)
    path = tmp_path / "changed.urdf"
    tree.write(path)
    robot = RobotModel(path, cfg.robot.joints, {"handle": "handle", "sensor": "jr3"})
    with pytest.raises(ModelError, match=message) as info:
        ViSHaRD10Kinematics(robot)
    assert str(path) in str(info.value)
    assert re.search("ViSHaRD10 structure", str(info.value))
