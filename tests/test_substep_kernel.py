"""The compiled sub-step arithmetic (teleop/sim_hw/_substep.c): the friction law and the semi-implicit Euler
update as documented, and buffers of the wrong kind refused before anything is written."""

import numpy as np
import pytest

from teleop.sim_hw import _substep


def reference_friction(dq, stick_gain, viscous_gain, coulomb):
    """-b' dq - clip((I/dt - b') dq, +-F_c), written with numpy (gains as DriveModel stores them)."""
    return np.clip(stick_gain * dq, -coulomb, coulomb) + viscous_gain * dq


def test_friction_matches_the_law_on_both_sides_of_the_stick_slip_corner():
    rng = np.random.default_rng(0)
    n = 7
    stick, viscous, coulomb = -rng.uniform(10, 1000, n), -rng.uniform(0, 2, n), rng.uniform(0.1, 5, n)
    gains = np.concatenate((stick, viscous, coulomb))
    for scale in (1e-5, 1e-3, 1e-1, 10.0):  # sticking (linear) through sliding (clipped)
        dq = rng.normal(size=n) * scale
        tau = rng.normal(size=n)
        expected = tau + reference_friction(dq, stick, viscous, coulomb)
        _substep.add_friction(dq, tau, gains)
        np.testing.assert_allclose(tau, expected, rtol=1e-15, atol=1e-15)


def test_advance_is_semi_implicit_euler_then_friction_at_the_new_velocity():
    rng = np.random.default_rng(1)
    n = 10
    q, dq, ddq = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n) * 100
    stick, viscous, coulomb = -rng.uniform(10, 1000, n), -rng.uniform(0, 2, n), rng.uniform(0.1, 5, n)
    gains = np.concatenate((stick, viscous, coulomb))
    dt = 1e-4
    state = np.concatenate((q, dq))
    tau_next = np.zeros(n)
    _substep.advance(state, ddq, dt, tau_next, gains)
    dq_new = dq + dt * ddq
    np.testing.assert_allclose(state[n:], dq_new, rtol=1e-15)
    np.testing.assert_allclose(state[:n], q + dt * dq_new, rtol=1e-15)  # q moves with the NEW velocity
    np.testing.assert_allclose(tau_next, reference_friction(dq_new, stick, viscous, coulomb), rtol=1e-14)
    before = state.copy()
    _substep.advance(state, ddq, dt, None, None)  # no next sub-step: the state only
    np.testing.assert_allclose(state[n:], before[n:] + dt * ddq, rtol=1e-15)


@pytest.mark.parametrize("bad, match", [
    (lambda n: dict(ddq=np.zeros(n + 1)), "ddq must have 7 elements"),
    (lambda n: dict(ddq=np.zeros(n, dtype=np.float32)), "ddq must be a float64"),
    (lambda n: dict(state=np.zeros(2 * n + 1)), "even number"),
    (lambda n: dict(state=np.zeros(2 * n)[::-1]), "C-contiguous"),
    (lambda n: dict(tau_next=np.zeros(n - 1)), "tau_next must have 7 elements"),
    (lambda n: dict(gains=np.zeros(2 * n)), "gains must have 21 elements"),
])
def test_wrong_buffers_are_refused_and_the_state_is_untouched(bad, match):
    n = 7
    args = dict(state=np.arange(2.0 * n), ddq=np.ones(n), tau_next=np.zeros(n), gains=np.zeros(3 * n))
    args.update(bad(n))
    state_before = np.array(args["state"])
    with pytest.raises((TypeError, ValueError), match=match):
        _substep.advance(args["state"], args["ddq"], 1e-4, args["tau_next"], args["gains"])
    np.testing.assert_array_equal(args["state"], state_before)
    with pytest.raises(ValueError, match="tau must have 7"):
        _substep.add_friction(np.zeros(n), np.zeros(n + 2), np.zeros(3 * n))


def test_drive_rows_saturate_the_command_and_follow_the_exact_lag():
    """Row k is N eta kt (u + (i - u) m_k) with u the saturated command; the current ends at u + (i - u) a^S."""
    rng = np.random.default_rng(2)
    n, substeps = 7, 10
    current, command = rng.normal(size=n) * 3, rng.normal(size=n) * 10
    limit, torque_per_amp = np.full(n, 5.0), rng.uniform(1, 20, n)
    mean = rng.uniform(0.1, 1.0, (substeps, 1))
    end = 0.2
    rows = np.zeros((substeps, n))
    u = np.clip(command, -limit, limit)
    expected_rows = torque_per_amp * (u + (current - u) * mean)
    expected_current = u + (current - u) * end
    _substep.drive_rows(current, command, limit, torque_per_amp, mean, end, rows)
    np.testing.assert_allclose(rows, expected_rows, rtol=1e-15)
    np.testing.assert_allclose(current, expected_current, rtol=1e-15)
    assert np.any(np.abs(command) > limit)  # the case saturates some joints
    with pytest.raises(ValueError, match="rows must have 70"):
        _substep.drive_rows(current, command, limit, torque_per_amp, mean, end, np.zeros((substeps, n + 1)))


@pytest.mark.parametrize("order", ["C", "F"])
def test_add_jt_wrench_is_the_transpose_product_for_any_memory_layout(order):
    rng = np.random.default_rng(3)
    jac = np.asarray(rng.normal(size=(6, 7)), order=order)
    wrench, tau = rng.normal(size=6), rng.normal(size=7)
    expected = tau + jac.T @ wrench
    _substep.add_jt_wrench(tau, jac, wrench)
    np.testing.assert_allclose(tau, expected, rtol=1e-14)
    with pytest.raises(ValueError, match=r"shape \(6, 7\)"):
        _substep.add_jt_wrench(tau, jac[:, :6], wrench)


def test_a_plant_takes_a_wrench_given_as_a_list_and_refuses_one_of_the_wrong_length(load_robot, free_plant_params):
    from teleop.sim_hw.robot_plant import RobotPlant

    robot, q0 = load_robot("srs7")
    a = RobotPlant(robot, q0, wrench_frame="tool", params=free_plant_params)
    b = RobotPlant(robot, q0, wrench_frame="tool", params=free_plant_params)
    wrench = [1.0, -2.0, 3.0, 0.1, 0.2, -0.3]
    a.step(np.zeros(7), 10, 1e-4, lambda p, R, v, w, dt: wrench)
    b.step(np.zeros(7), 10, 1e-4, lambda p, R, v, w, dt: np.array(wrench))
    np.testing.assert_array_equal(a.q, b.q)
    with pytest.raises(ValueError, match="must be 6 numbers"):
        a.step(np.zeros(7), 10, 1e-4, lambda p, R, v, w, dt: [1.0, 2.0])


def test_a_call_with_the_wrong_number_of_arguments_names_the_signature():
    with pytest.raises(TypeError, match=r"advance\(state, ddq, dt, tau_next, gains\) takes 5 arguments, got 2"):
        _substep.advance(np.zeros(4), np.zeros(2))
