"""Quaternion-based position-based impedance (8)-(15): step responses, spring law (10)-(11), unit quaternion."""

import numpy as np
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.impedance import PositionBasedImpedance
from teleop.controllers.slave_params import ImpedanceParams

DT = 1e-3
PARAMS = ImpedanceParams(
    mass_kg=(2.0, 2.0, 2.0), damping_n_s_per_m=(60.0, 126.5, 300.0), stiffness_n_per_m=(2000.0, 2000.0, 2000.0),
    inertia_kg_m2=(0.02, 0.02, 0.02), damping_n_m_s_per_rad=(0.4, 0.4, 0.4), stiffness_n_m_per_rad=(50.0, 50.0, 50.0),
)


def test_translational_step_matches_analytic_second_order_solution(analytic_step_response):
    imp = PositionBasedImpedance(PARAMS, DT)
    p_d, q_d = np.array([0.5, 0.1, 0.2]), quat.IDENTITY
    f = np.array([10.0, -5.0, 20.0])
    n = 1000
    traj = np.empty((n, 3))
    for i in range(n):
        p_c, q_c = imp.step(p_d, q_d, np.concatenate([f, np.zeros(3)]))
        traj[i] = p_c
        np.testing.assert_allclose(q_c, q_d, atol=1e-15)
    t = DT * np.arange(1, n + 1)
    for axis in range(3):
        expected = p_d[axis] - analytic_step_response(2.0, PARAMS.damping_n_s_per_m[axis], 2000.0, f[axis], t)
        np.testing.assert_allclose(traj[:, axis], expected, atol=1e-12)


def test_small_rotational_step_matches_analytic_second_order_solution(analytic_step_response):
    """For small angles 2 E^T K'_o eps = K'_o theta: the linear solution holds to O(theta^3)."""
    imp = PositionBasedImpedance(PARAMS, DT)
    axis = np.array([0.0, 0.6, 0.8])
    tau = 0.05  # -> 1 mrad static deflection
    n = 1500
    angles = np.empty(n)
    for i in range(n):
        _, q_c = imp.step(np.zeros(3), quat.IDENTITY, np.concatenate([np.zeros(3), tau * axis]))
        rv = quat.to_rotation_vector(q_c)
        np.testing.assert_allclose(np.cross(rv, axis), 0.0, atol=1e-15)
        angles[i] = -rv @ axis  # the compliant frame gives way against the applied torque
    t = DT * np.arange(1, n + 1)
    expected = analytic_step_response(0.02, 0.4, 50.0, tau, t)
    np.testing.assert_allclose(angles, expected, atol=1e-9)


def rk4_single_axis(m, d, k, tau, dt, n, substeps=50):
    """M th'' + D th' + K' sin(th) = tau: the exact single-axis law of (9)-(11), finely integrated."""
    h = dt / substeps
    x = np.array([0.0, 0.0])
    f = lambda s: np.array([s[1], (tau - d * s[1] - k * np.sin(s[0])) / m])
    out = np.empty(n)
    for i in range(n):
        for _ in range(substeps):
            k1 = f(x); k2 = f(x + h / 2 * k1); k3 = f(x + h / 2 * k2); k4 = f(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[i] = x[0]
    return out


def test_large_rotation_follows_the_quaternion_spring_law():
    """About one axis 2 E^T K' eps = K' sin(theta): the nonlinear law is reproduced, not its linearisation."""
    imp = PositionBasedImpedance(PARAMS, DT)
    tau = 30.0  # static angle asin(30/50) = 0.64 rad
    n = 1500
    angles = np.empty(n)
    for i in range(n):
        _, q_c = imp.step(np.zeros(3), quat.IDENTITY, np.array([0, 0, 0, 0, 0, tau]))
        angles[i] = -quat.to_rotation_vector(q_c)[2]
    expected = rk4_single_axis(0.02, 0.4, 50.0, tau, DT, n)
    # the spring's nonlinear part interpolated over each sample (ETD2): 1e-5 rad, against 0.04 rad (7 %) for
    # the linear law and 3e-3 rad for holding the nonlinear part over the sample
    np.testing.assert_allclose(angles, expected, atol=1e-4)
    assert abs(angles[-1] - tau / 50.0) > 0.04
    assert angles[-1] == pytest.approx(np.arcsin(tau / 50.0), abs=1e-4)


def test_spring_torque_is_2_E_transpose_K_eps():
    imp = PositionBasedImpedance(PARAMS, DT)
    imp.quat_dc = quat.from_rotation_vector(np.array([0.3, -0.2, 0.5]))
    eta, eps = imp.quat_dc[0], imp.quat_dc[1:]
    S = np.array([[0, -eps[2], eps[1]], [eps[2], 0, -eps[0]], [-eps[1], eps[0], 0]])
    E = eta * np.eye(3) - S
    np.testing.assert_allclose(imp.rotational_spring_torque(), 2 * E.T @ (50.0 * eps), atol=1e-14)


@pytest.mark.slow
def test_quaternion_stays_unit_over_a_million_steps():
    imp = PositionBasedImpedance(PARAMS, DT)
    rng = np.random.default_rng(7)
    wrenches = rng.normal(scale=[20, 20, 20, 3, 3, 3], size=(1000, 6))
    q_d = quat.from_rotation_vector(np.array([0.1, 0.2, 0.3]))
    worst = 0.0
    for i in range(1_000_000):
        _, q_c = imp.step(np.zeros(3), q_d, wrenches[i % 1000])
        if i % 997 == 0:
            worst = max(worst, abs(np.linalg.norm(imp.quat_dc) - 1), abs(np.linalg.norm(q_c) - 1))
    assert worst < 1e-12
    assert np.all(np.isfinite(imp.quat_dc))
