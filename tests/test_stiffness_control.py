"""Salisbury's stiffness controller (16)-(17) and the master's computed torque, on both kinds of model."""

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.computed_torque import ComputedTorque
from teleop.controllers.models import master_model, slave_model
from teleop.controllers.slave_kinematics import SlaveKinematics
from teleop.controllers.stiffness_control import StiffnessController, joint_stiffness_matrix
from teleop.controllers.swivel import wrap_angle
from teleop.rt.config import load_master_config, load_slave_config

ROOT = Path(__file__).resolve().parents[1]
SLAVES = {"srs7": ROOT / "config/slave.toml", "iiwa_like7": ROOT / "tests/models/iiwa_like7.toml"}


@pytest.fixture(scope="module", params=sorted(SLAVES))
def slave(request):
    cfg = load_slave_config(SLAVES[request.param])
    # the law's structure without the friction feedforward (tested on its own below)
    cfg = dataclasses.replace(cfg, stiffness_control=dataclasses.replace(cfg.stiffness_control, friction_compensation=0.0))
    model = slave_model(cfg)
    return cfg, model, SlaveKinematics(model, cfg.swivel)


def task_displacement(kin, q_from, q_to):
    """x_E(q_to) - x_E(q_from) from forward kinematics: [dp, rotation vector, dpsi]."""
    p0, r0, psi0 = kin.forward(q_from)
    p1, r1, psi1 = kin.forward(q_to)
    return np.concatenate([p1 - p0, quat.error_vector(r1, r0), [wrap_angle(psi1 - psi0)]])


def test_small_displacement_torque_is_J_transpose_K_dx(slave):
    cfg, model, kin = slave
    ctrl = StiffnessController(cfg.stiffness_control, model)
    rng = np.random.default_rng(0)
    home = np.array(cfg.robot.home_q_rad)
    zero = np.zeros(7)
    for _ in range(20):
        q = home + rng.uniform(-0.3, 0.3, 7)
        delta = rng.normal(size=7)
        delta *= 1e-6 / np.linalg.norm(delta)  # the law is linear in it up to O(|delta|) relative
        J = kin.evaluate(q).jacobian
        tau = ctrl.torque(J, q, zero, q + delta, zero, zero) - model.gravity_torque(q)
        expected = J.T @ (np.array(cfg.stiffness_control.stiffness) * task_displacement(kin, q, q + delta))
        np.testing.assert_allclose(tau, expected, rtol=2e-4, atol=1e-9 * np.abs(expected).max())


def test_joint_stiffness_matrix_is_J_transpose_K_J_symmetric_positive_definite(slave):
    cfg, model, kin = slave
    J = kin.evaluate(np.array(cfg.robot.home_q_rad)).jacobian
    K = np.array(cfg.stiffness_control.stiffness)
    Kj = joint_stiffness_matrix(J, K)
    np.testing.assert_allclose(Kj, J.T @ np.diag(K) @ J, rtol=1e-12)
    np.testing.assert_allclose(Kj, Kj.T, rtol=1e-12)
    assert np.linalg.eigvalsh(Kj).min() > 0


def test_damping_term_is_J_transpose_D_J_velocity_error(slave):
    cfg, model, kin = slave
    ctrl = StiffnessController(cfg.stiffness_control, model)
    q = np.array(cfg.robot.home_q_rad)
    J = kin.evaluate(q).jacobian
    v = np.random.default_rng(1).normal(size=7) * 0.1
    zero = np.zeros(7)
    # same velocity error, dynamics cancelled by comparing two calls at the same measured state
    tau = ctrl.torque(J, q, zero, q, v, zero) - ctrl.torque(J, q, zero, q, zero, zero)
    np.testing.assert_allclose(tau, J.T @ (np.array(cfg.stiffness_control.damping) * (J @ v)), rtol=1e-12)


def test_dynamics_term_is_M_qdd_plus_coriolis_plus_gravity(slave):
    cfg, model, kin = slave
    ctrl = StiffnessController(cfg.stiffness_control, model)
    rng = np.random.default_rng(2)
    q = np.array(cfg.robot.home_q_rad)
    dq, ddq = rng.normal(size=7), rng.normal(size=7)
    J = kin.evaluate(q).jacobian
    tau = ctrl.torque(J, q, dq, q, dq, ddq)
    M = pin.crba(model.model, model.data, q)
    M = np.triu(M) + np.triu(M, 1).T
    nle = pin.nonLinearEffects(model.model, model.data, q, dq)
    np.testing.assert_allclose(tau, M @ ddq + nle, rtol=1e-10, atol=1e-10)


def test_low_psi_stiffness_makes_the_self_motion_compliant(slave):
    """A displacement along the self-motion (null space of the tool Jacobian) meets only the psi stiffness."""
    cfg, model, kin = slave
    q = np.array(cfg.robot.home_q_rad)
    J = kin.evaluate(q).jacobian
    null = np.linalg.svd(J[:6])[2][-1]  # the self-motion direction
    delta = 1e-5 * null
    zero = np.zeros(7)
    torques = {}
    for k_psi in (20.0, 5.0):
        stiffness = cfg.stiffness_control.stiffness[:6] + (k_psi,)
        ctrl = StiffnessController(dataclasses.replace(cfg.stiffness_control, stiffness=stiffness), model)
        torques[k_psi] = ctrl.torque(J, q, zero, q + delta, zero, zero) - model.gravity_torque(q)
    np.testing.assert_allclose(torques[5.0], torques[20.0] / 4.0, rtol=1e-6, atol=1e-6 * np.abs(torques[5.0]).max())
    # the same displacement across the null space meets the much stiffer tool axes
    across = np.linalg.svd(J[:6])[2][0] * 1e-5
    ctrl = StiffnessController(cfg.stiffness_control, model)
    stiff = ctrl.torque(J, q, zero, q + across, zero, zero) - model.gravity_torque(q)
    assert np.linalg.norm(stiff) > 20 * np.linalg.norm(torques[20.0])


def test_friction_feedforward_is_viscous_plus_smoothed_coulomb():
    cfg = load_slave_config(SLAVES["srs7"])
    model = slave_model(cfg)
    ctrl = StiffnessController(cfg.stiffness_control, model)
    q = np.array(cfg.robot.home_q_rad)
    J = SlaveKinematics(model, cfg.swivel).evaluate(q).jacobian
    zero = np.zeros(7)
    dq_d = np.array([0.5, -0.5, 0.001, -0.001, 0.0, 2.0, -2.0])
    fc = np.array([j.coulomb_friction_nm for j in cfg.robot.joints])
    b = np.array([j.viscous_friction_nm_s_per_rad for j in cfg.robot.joints])
    with_motion = ctrl.torque(J, q, zero, q, dq_d, zero)
    # the same call with the damping and dynamics of that velocity error taken out
    no_friction = dataclasses.replace(cfg.stiffness_control, friction_compensation=0.0)
    base = StiffnessController(no_friction, model).torque(J, q, zero, q, dq_d, zero)
    np.testing.assert_allclose(with_motion - base, b * dq_d + fc * np.tanh(dq_d / 0.01), rtol=1e-12)
    assert abs((with_motion - base)[0] - (b[0] * 0.5 + fc[0])) < 1e-6 * fc[0]  # well past the smoothing


def test_computed_torque_gives_critically_damped_joint_errors():
    """On the 10-DoF master, integrated with Pinocchio's ABA: each joint error follows e0 (1 + w t) exp(-w t)."""
    cfg = load_master_config(ROOT / "config/master.toml")
    model = master_model(cfg)
    # the rigid-body law (the plant here has no friction, so neither does the law)
    ct = ComputedTorque(dataclasses.replace(cfg.joint_control, friction_compensation=0.0), model)
    from teleop.controllers.vishard10_kinematics import ViSHaRD10Kinematics

    q_r = ViSHaRD10Kinematics(model).home_q()
    e0 = np.random.default_rng(3).uniform(-0.02, 0.02, 10)
    q, dq = q_r - e0, np.zeros(10)
    zero = np.zeros(10)
    dt, w = 1e-4, cfg.joint_control.natural_frequency_rad_s
    data = model.model.createData()
    for k in range(1, 501):  # torque updated every step: the continuous law, integrated finely (RK2)
        tau = ct.torque(q, dq, q_r, zero, zero)
        a1 = pin.aba(model.model, data, q, dq, tau)
        q_mid, dq_mid = q + 0.5 * dt * dq, dq + 0.5 * dt * a1
        a2 = pin.aba(model.model, data, q_mid, dq_mid, ct.torque(q_mid, dq_mid, q_r, zero, zero))
        q, dq = q + dt * dq_mid, dq + dt * a2
    t = 500 * dt
    expected = e0 * (1 + w * t) * np.exp(-w * t)
    np.testing.assert_allclose(q_r - q, expected, atol=2e-5 * np.abs(e0).max() / 0.02)
