"""Exact ZOH discretisation of m x'' + d x' + k x = u against the analytic solutions."""

import numpy as np
import pytest

from teleop.controllers.second_order import SecondOrderZOH, expm


def test_expm_matches_closed_form_rotation():
    a = np.array([[0.0, -2.0], [2.0, 0.0]])
    np.testing.assert_allclose(expm(a), [[np.cos(2), -np.sin(2)], [np.sin(2), np.cos(2)]], atol=1e-13)


@pytest.mark.parametrize("m,d,k", [(2.0, 10.0, 2000.0), (2.0, 126.49, 2000.0), (1.0, 500.0, 100.0), (0.02, 2.0, 50.0)])
def test_step_response_equals_analytic_solution_at_samples(m, d, k, analytic_step_response):
    dt, u = 1e-3, 7.0
    sys = SecondOrderZOH(np.array([m]), d, k, dt)
    x, v = np.zeros(1), np.zeros(1)
    xs = []
    for _ in range(3000):
        x, v = sys.step(x, v, np.array([u]))
        xs.append(x[0])
    t = dt * np.arange(1, 3001)
    np.testing.assert_allclose(xs, analytic_step_response(m, d, k, u, t), atol=1e-9 * u / k + 1e-12, rtol=1e-8)


def test_pure_mass_damper_constant_force_velocity_and_position():
    """k = 0: v(t) = F/D (1 - exp(-D t / M)), x(t) = F/D (t - M/D (1 - exp(-D t / M)))."""
    m, d, f, dt = 4.0, 25.0, 10.0, 1e-3
    sys = SecondOrderZOH(np.array([m]), d, 0.0, dt)
    x, v = np.zeros(1), np.zeros(1)
    for _ in range(2000):
        x, v = sys.step(x, v, np.array([f]))
    t = 2.0
    tau = m / d
    assert v[0] == pytest.approx(f / d * (1 - np.exp(-t / tau)), rel=1e-10)
    assert x[0] == pytest.approx(f / d * (t - tau * (1 - np.exp(-t / tau))), rel=1e-10)


@pytest.mark.parametrize("m,d,k", [(1e-4, 1e-3, 1e6), (100.0, 1e-6, 0.0), (1e-3, 1e3, 1e9)])
def test_stable_for_extreme_parameters_at_1khz(m, d, k):
    sys = SecondOrderZOH(np.array([m]), d, k, 1e-3)
    a = np.array([[sys.a11[0], sys.a12[0]], [sys.a21[0], sys.a22[0]]])
    assert np.max(np.abs(np.linalg.eigvals(a))) <= 1.0 + 1e-12


def test_refuses_non_positive_parameters():
    with pytest.raises(ValueError, match="mass > 0"):
        SecondOrderZOH(np.array([0.0]), 1.0, 1.0, 1e-3)
    with pytest.raises(ValueError):
        SecondOrderZOH(np.array([1.0]), -1.0, 1.0, 1e-3)


@pytest.mark.parametrize("m,d,k", [(2.0, 10.0, 2000.0), (0.02, 2.0, 50.0), (4.0, 25.0, 0.0)])
def test_ramp_coefficients_are_the_response_to_an_input_rising_over_the_sample(m, d, k, analytic_step_response):
    """From rest, u(t) = t / dt gives x(dt) = 1/dt int_0^dt x_step(s) ds (superposition of delayed steps)."""
    dt = 1e-2
    sys = SecondOrderZOH(np.array([m]), d, k, dt)
    s = np.linspace(0.0, dt, 20001)
    if k > 0:
        x_step = analytic_step_response(m, d, k, 1.0, s)
    else:  # mass-damper: x(t) = (t - tau (1 - exp(-t / tau))) / d
        x_step = (s - m / d * (1 - np.exp(-s * d / m))) / d
    v_step = np.gradient(x_step, s)
    integral = lambda y: float(np.sum((y[1:] + y[:-1]) * np.diff(s)) / 2)
    assert sys.r1[0] == pytest.approx(integral(x_step) / dt, rel=1e-6)
    assert sys.r2[0] == pytest.approx(integral(v_step) / dt, rel=1e-4)
