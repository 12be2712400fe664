"""The rotational impedance (9)-(13) at large angles, against a fine-step solution of its ODE.

  M_o w' + D_o w + 2 E^T(eta, eps) K'_o eps = mu,   Q' = 1/2 (0, w) * Q   (world frame w)

The reference integrates this with classical RK4 on the quaternion at 20 sub-steps per millisecond
(renormalised each step), far finer than the error it is compared against.
"""

import math

import numpy as np
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.impedance import PositionBasedImpedance
from teleop.controllers.slave_params import ImpedanceParams
from teleop.errors import ConfigError
from teleop.schema import build

DT = 1e-3
SHIPPED = ImpedanceParams()  # inertia 0.02 kg m^2, damping 2 N m s/rad, K'_o 50 N m/rad
UNLIMITED = ImpedanceParams(rotation_limit_rad=math.pi)  # the integrator alone, over the whole group


def reference(q0, w0, params: ImpedanceParams, mu, dt, n, substeps=20):
    """Q at the end of each of n samples of dt, from Q = q0, w = w0 at rest of the limit."""
    inertia, damping = params.inertia_kg_m2, params.damping_n_m_s_per_rad
    k = params.stiffness_n_m_per_rad

    def f(q, w):
        eta, ex, ey, ez = q
        kx, ky, kz = k[0] * ex, k[1] * ey, k[2] * ez
        spring = (2 * (eta * kx + ey * kz - ez * ky), 2 * (eta * ky + ez * kx - ex * kz),
                  2 * (eta * kz + ex * ky - ey * kx))
        dw = tuple((mu[i] - damping[i] * w[i] - spring[i]) / inertia[i] for i in range(3))
        dq = tuple(0.5 * c for c in quat.hamilton(0.0, *w, *q))
        return dq, dw

    def add(a, b, h):
        return tuple(x + h * y for x, y in zip(a, b))

    q, w = tuple(float(c) for c in q0), tuple(float(c) for c in w0)
    h = dt / substeps
    out = np.empty((n, 4))
    for i in range(n):
        for _ in range(substeps):
            a1, b1 = f(q, w)
            a2, b2 = f(add(q, a1, h / 2), add(w, b1, h / 2))
            a3, b3 = f(add(q, a2, h / 2), add(w, b2, h / 2))
            a4, b4 = f(add(q, a3, h), add(w, b3, h))
            q = tuple(q[j] + h / 6 * (a1[j] + 2 * a2[j] + 2 * a3[j] + a4[j]) for j in range(4))
            w = tuple(w[j] + h / 6 * (b1[j] + 2 * b2[j] + 2 * b3[j] + b4[j]) for j in range(3))
            q = quat.normalized(*q)
        out[i] = q
    return out


def simulate(params, q0, w0, mu, dt, n):
    """Q_dc after each of n steps of the impedance from Q_dc = q0, w_dc = w0, with the moment mu held."""
    imp = PositionBasedImpedance(params, dt)
    imp.quat_dc = np.array(q0, dtype=float)
    imp._omega_dc = [float(c) for c in w0]
    wrench = np.concatenate([np.zeros(3), mu])
    out = np.empty((n, 4))
    for i in range(n):
        imp.step(np.zeros(3), quat.IDENTITY, wrench)
        out[i] = imp.quat_dc
    return out, imp


def max_error_deg(a, b) -> float:
    return math.degrees(max(np.linalg.norm(quat.error_vector(x, y)) for x, y in zip(a, b)))


def angle_deg(q) -> float:
    return math.degrees(np.linalg.norm(quat.to_rotation_vector(q)))


def rz(deg):
    return quat.from_rotation_vector(np.array([0.0, 0.0, math.radians(deg)]))


def test_release_from_170_deg_lands_on_the_ode_solution():
    """Holding the spring's nonlinear part over the sample was 2.65 deg off here; the ETD2 step is 0.008."""
    n = 300
    got, _ = simulate(UNLIMITED, rz(170), (0, 0, 0), np.zeros(3), DT, n)
    ref = reference(rz(170), (0, 0, 0), UNLIMITED, (0, 0, 0), DT, n)
    assert max_error_deg(got, ref) < 0.015
    assert angle_deg(ref[-1]) < 5.0  # it did swing back


@pytest.mark.parametrize("start_deg", [90.0, 170.0])
def test_rotational_step_is_second_order_at_large_angles(start_deg):
    """Halving dt quarters the error (a first-order step only halves it)."""
    errors = []
    for dt in (1e-3, 5e-4):
        n = int(round(0.3 / dt))
        got, _ = simulate(UNLIMITED, rz(start_deg), (0, 0, 0), np.zeros(3), dt, n)
        ref = reference(rz(start_deg), (0, 0, 0), UNLIMITED, (0, 0, 0), dt, n, substeps=int(round(dt / 2e-5)))
        errors.append(max_error_deg(got, ref))
    assert errors[0] / errors[1] > 3.4


def test_three_axis_swing_with_anisotropic_stiffness_follows_the_ode():
    """Off-axis spin, anisotropic K'_o and a moment: the axis of Q_dc moves, which a single-axis test misses."""
    params = ImpedanceParams(inertia_kg_m2=(0.02, 0.03, 0.015), damping_n_m_s_per_rad=(1.0, 1.5, 0.8),
                             stiffness_n_m_per_rad=(50.0, 30.0, 80.0), rotation_limit_rad=math.pi)
    q0 = quat.from_rotation_vector(np.array([0.9, -0.6, 0.7]))
    w0, mu = (3.0, -2.0, 5.0), np.array([4.0, -6.0, 10.0])
    n = 400
    got, _ = simulate(params, q0, w0, mu, DT, n)
    ref = reference(q0, w0, params, mu, DT, n)
    assert max_error_deg(got, ref) < 0.02
    assert max(angle_deg(q) for q in ref) > 60.0  # the case is a large-angle one


def test_moment_below_the_largest_restoring_moment_settles_where_the_ode_does():
    """0.8 K'_o: the shipped law stays under its 90 deg limit and settles at asin(0.8) = 53.1 deg."""
    mu = np.array([0.0, 0.0, 0.8 * 50.0])
    n = 800
    got, _ = simulate(SHIPPED, quat.IDENTITY, (0, 0, 0), mu, DT, n)
    ref = reference(quat.IDENTITY, (0, 0, 0), SHIPPED, mu, DT, n)
    assert max_error_deg(got, ref) < 0.005
    assert angle_deg(got[-1]) == pytest.approx(math.degrees(math.asin(0.8)), abs=1e-3)


@pytest.mark.parametrize("limit_deg", [90.0, 45.0])
def test_moment_above_the_largest_restoring_moment_holds_the_frame_at_its_limit(limit_deg):
    """1.5 K'_o has no equilibrium: unbounded, the frame spins without end; bounded, it follows the ODE until
    it reaches the limit and then rests there."""
    params = ImpedanceParams(rotation_limit_rad=math.radians(limit_deg))
    mu = np.array([0.3, -0.4, 75.0])  # |mu| = 1.5 K'_o
    n = 2000
    got, imp = simulate(params, quat.IDENTITY, (0, 0, 0), mu, DT, n)
    angles = np.array([angle_deg(q) for q in got])
    assert angles.max() <= limit_deg + 1e-9
    reached = int(np.flatnonzero(angles >= limit_deg - 1e-9)[0])
    ref = reference(quat.IDENTITY, (0, 0, 0), params, mu, DT, reached)
    assert max_error_deg(got[:reached], ref) < 0.005  # the law itself until the limit
    np.testing.assert_allclose(angles[reached:], limit_deg, atol=1e-9)  # then held, not spinning
    axis = quat.to_rotation_vector(got[-1])
    np.testing.assert_allclose(abs(axis @ mu) / (np.linalg.norm(axis) * np.linalg.norm(mu)), 1.0, atol=1e-3)
    assert np.linalg.norm(imp.omega_dc) < 1e-6  # at rest on the boundary

    unlimited, _ = simulate(UNLIMITED, quat.IDENTITY, (0, 0, 0), mu, DT, n)
    turned = np.array([angle_deg(q) for q in unlimited])
    assert np.count_nonzero(np.diff(turned) < 0) > 10  # past 180 deg the angle falls again: it spins


def test_rotation_limit_is_checked_at_load_and_at_construction():
    with pytest.raises(ConfigError, match="rotation_limit_rad"):
        build(ImpedanceParams, {"rotation_limit_rad": 2.0}, "slave.toml", "impedance.")
    for bad in (0.0, -0.1, 3.5):
        with pytest.raises(ValueError, match="rotation_limit_rad"):
            PositionBasedImpedance(ImpedanceParams(rotation_limit_rad=bad), DT)
