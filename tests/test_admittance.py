"""Master admittance M x'' + D x' = h_ext - h_r: analytic responses, the workspace wall, stability."""

import numpy as np
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.admittance import Admittance
from teleop.controllers.master_params import AdmittanceParams, WorkspaceParams

DT = 1e-3
LO, HI = np.array([-0.45, -0.45, -0.3]), np.array([0.45, 0.45, 0.3])


def make(params=AdmittanceParams(), workspace=WorkspaceParams()):
    a = Admittance(params, workspace, LO, HI, DT)
    a.reset(np.zeros(3), quat.IDENTITY)
    return a


def test_constant_force_gives_analytic_velocity_and_position():
    params = AdmittanceParams(mass_kg=(4.0, 2.0, 3.0), damping_n_s_per_m=(25.0, 40.0, 10.0))
    a = make(params)
    f = np.array([3.0, -2.0, 1.5])
    steps = 1500
    for _ in range(steps):
        a.step(np.concatenate([f, np.zeros(3)]))
    t = steps * DT
    m, d = np.array(params.mass_kg), np.array(params.damping_n_s_per_m)
    v = f / d * (1 - np.exp(-d * t / m))
    x = f / d * (t - m / d * (1 - np.exp(-d * t / m)))
    np.testing.assert_allclose(a.v_ref, v, rtol=1e-10)
    np.testing.assert_allclose(a.p_ref, x, rtol=1e-10)


def test_constant_torque_rotates_about_its_axis_with_analytic_angle():
    params = AdmittanceParams(inertia_kg_m2=(0.04, 0.04, 0.04), damping_n_m_s_per_rad=(0.3, 0.3, 0.3))
    a = make(params)
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    tau = 0.2
    steps = 800
    for _ in range(steps):
        a.step(np.concatenate([np.zeros(3), tau * axis]))
    t = steps * DT
    m, d = 0.04, 0.3
    angle = tau / d * (t - m / d * (1 - np.exp(-d * t / m)))
    np.testing.assert_allclose(quat.to_rotation_vector(a.quat_ref), angle * axis, rtol=1e-9)
    np.testing.assert_allclose(a.omega_ref, tau / d * (1 - np.exp(-d * t / m)) * axis, rtol=1e-10)


def test_wall_is_a_stiff_spring_not_a_clamp():
    ws = WorkspaceParams(wall_stiffness_n_per_m=2.0e4, wall_damping_n_s_per_m=200.0)
    a = make(workspace=ws)
    a.reset(np.array([0.44, 0.0, 0.0]), quat.IDENTITY)
    f = 40.0
    xs = []
    for _ in range(4000):
        a.step(np.array([f, 0, 0, 0, 0, 0]))
        xs.append(a.p_ref[0])
    xs = np.array(xs)
    # settles at the spring's deflection beyond the wall, continuously (no jumps larger than v*dt)
    assert xs[-1] == pytest.approx(HI[0] + f / ws.wall_stiffness_n_per_m, rel=1e-6)
    assert np.max(np.abs(np.diff(xs))) < 0.01 * DT * 1e3
    assert a.in_wall()[0] and not a.in_wall()[1]
    # released, the wall pushes the reference back inside
    for _ in range(2000):
        a.step(np.zeros(6))
    assert a.p_ref[0] <= HI[0] + 1e-6


@pytest.mark.parametrize("mass,damping", [(0.01, 0.001), (0.01, 1000.0), (100.0, 0.01), (1.0, 1e5)])
def test_stable_for_any_positive_mass_and_damping(mass, damping):
    params = AdmittanceParams(mass_kg=(mass,) * 3, inertia_kg_m2=(mass,) * 3,
                              damping_n_s_per_m=(damping,) * 3, damping_n_m_s_per_rad=(damping,) * 3)
    a = make(params, WorkspaceParams(wall_stiffness_n_per_m=1e6))
    rng = np.random.default_rng(0)
    a.step(np.array([5.0, -5.0, 5.0, 1.0, 1.0, 1.0]))
    for _ in range(3000):
        a.step(np.zeros(6))
    # no input energy after the first sample: velocity decays (or at worst holds) and nothing diverges
    assert np.all(np.isfinite(a.p_ref)) and np.all(np.abs(a.v_ref) <= 5.0 / min(damping, 1e9) + 5.0 * DT / mass)
    assert abs(np.linalg.norm(a.quat_ref) - 1) < 1e-12
    del rng



def test_wall_bits_are_in_wall_as_bits():
    a = make()
    for p in ([0.0, 0.0, 0.0], [HI[0] + 0.01, 0.0, 0.0], [HI[0] + 0.01, -10.0, 10.0], [0.0, -10.0, 0.0]):
        a.reset(np.array(p), quat.IDENTITY)
        assert a.wall_bits() == sum(1 << i for i, inside in enumerate(a.in_wall().tolist()) if inside)
    assert a.wall_bits() == 0b010
