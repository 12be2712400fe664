"""The safe states' damping per joint (teleop.controllers.safe_state.hold_damping): every joint of the slave's hold
critically damped whatever its inertia, every joint of the master's damper slowing within its time constant; shown
on the arms' own dynamics (Pinocchio's ABA, the drives' rotor inertia included) under the cores in FAULT."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from teleop.controllers.node_state import NodeState
from teleop.controllers.safe_state import INERTIA_DAMPING_STEP_LIMIT, hold_damping
from teleop.controllers.side_io import CoreRequests

from core_helpers import PERIOD_NS, configs, home_q, make_core, sensing

SUBSTEPS = 10  # the plant at 10 kHz, the torque held over each 1 ms period (as the drives hold a current)
SHOULDER = 1  # the slave's heaviest joint at its home pose (M_ii 2.3 kg m^2)
MASTER_BASE = 0  # the master's first joint, which turns the whole device
# a pose of the master with its first joint moving 5.5 kg m^2 (1.9 at home)
MASTER_OUT = (1.98, -2.27, 1.27, -2.39, 0.38, -1.35, 2.84, -2.22, 0.58, 0.77)


def test_each_joint_gets_the_largest_of_the_floor_the_ratio_and_the_time_constant_terms():
    m = np.array([4.0, 1.0, 0.01])
    np.testing.assert_allclose(hold_damping(m, 1e-3, 8.0), [8.0, 8.0, 8.0])  # no inertia terms: the floor
    np.testing.assert_allclose(hold_damping(m, 1e-3, 8.0, stiffness=100.0, damping_ratio=1.0),
                               [2 * np.sqrt(400.0), 2 * np.sqrt(100.0), 8.0])  # 2 zeta sqrt(K M), floored
    np.testing.assert_allclose(hold_damping(m, 1e-3, 0.5, time_constant_s=0.25), [16.0, 4.0, 0.5])  # M / tau
    both = hold_damping(m, 1e-3, 0.0, stiffness=100.0, damping_ratio=1.0, time_constant_s=0.05)
    np.testing.assert_allclose(both, [80.0, 20.0, 2 * np.sqrt(1.0)])
    # an inertia term never beyond what the period can sample: D T / M_ii <= the limit
    capped = hold_damping(m, 1e-2, 0.0, stiffness=1e4, damping_ratio=5.0)
    np.testing.assert_allclose(capped, INERTIA_DAMPING_STEP_LIMIT * m / 1e-2)
    assert hold_damping(m, 1e-2, 100.0, stiffness=1e4, damping_ratio=5.0)[2] == 100.0  # the floor is the user's


def _fault_response(side: str, joint: int, speed_rad_s: float, seconds: float, q0=None, **safe_state):
    """The joint's angle from the pose held [rad] and its speed [rad/s] per period, the arm at q0 (default its home
    pose) with `joint` moving at speed_rad_s when its core faults; the core's safe-state damping."""
    master, slave = configs()
    cfg = master if side == "master" else slave
    core = make_core(side, safe_state=replace(cfg.safe_state, **safe_state))
    model = core.model.model
    data = model.createData()
    q = np.array(home_q(core) if q0 is None else q0, dtype=float)
    dq = np.zeros(core.n)
    dq[joint] = speed_rad_s
    core.configure(sensing(0, q))
    angle, speed = [], []
    dt = PERIOD_NS * 1e-9 / SUBSTEPS
    for k in range(1, int(seconds * 1000)):
        out = core.step(sensing(k, q, fault="test: a fault in motion" if k == 1 else ""), None, CoreRequests())
        assert out.state == NodeState.FAULT
        for _ in range(SUBSTEPS):  # semi-implicit Euler on the arm's own dynamics
            dq = dq + dt * pin.aba(model, data, q, dq, out.tau_nm)
            q = q + dt * dq
        angle.append(q[joint] - core.q_hold[joint])
        speed.append(dq[joint])
    return np.array(angle), np.array(speed), core.hold_damping


def _overshoot(angle: np.ndarray) -> float:
    """How far the joint swings back through the pose held, as a share of its first excursion."""
    peak = angle[np.argmax(np.abs(angle))]
    return float(max(0.0, -np.sign(peak) * angle.min() if peak > 0 else angle.max()) / abs(peak))


def test_the_slaves_hold_is_critically_damped_at_its_heaviest_joint():
    angle, _, damping = _fault_response("slave", SHOULDER, 1.0, 2.0)
    assert damping[SHOULDER] > 50.0  # 2 sqrt(300 * 3.6): the shoulder's own, not the wrist's 8
    assert damping.min() == configs()[1].safe_state.damping_n_m_s_per_rad  # the light joints keep the floor
    assert _overshoot(angle) < 0.05, _overshoot(angle)
    assert np.abs(angle[-500:]).max() < 0.02 * np.abs(angle).max()  # settled at the pose held within 1.5 s
    # one damping for every joint, as before: the shoulder rang about its hold (zeta 0.12)
    ringing, _, _ = _fault_response("slave", SHOULDER, 1.0, 2.0, damping_ratio=0.0)
    assert _overshoot(ringing) > 0.5, _overshoot(ringing)


@pytest.mark.parametrize("time_constant_s", [0.1, 0.2])
def test_the_masters_heavy_base_let_go_in_motion_slows_within_its_time_constant(time_constant_s):
    mass = make_core("master").model.mass_matrix_diagonal(np.array(MASTER_OUT))
    seconds = 2 * time_constant_s
    _, speed, damping = _fault_response("master", MASTER_BASE, 0.5, seconds, MASTER_OUT,
                                        damping_time_constant_s=time_constant_s)
    assert damping[MASTER_BASE] == pytest.approx(mass[MASTER_BASE] / time_constant_s)  # M_ii / tau
    assert damping[-1] == configs()[0].safe_state.damping_n_m_s_per_rad  # the handle's light joints: the floor
    # slowed by about e^2 within two time constants (the coupling with the other joints helps)
    assert abs(speed[-1]) < 0.2 * 0.5, speed[-1]
    # the floor alone (8 N m s/rad on 5.5 kg m^2, a time constant of 0.7 s): still faster then
    coasting = _fault_response("master", MASTER_BASE, 0.5, seconds, MASTER_OUT, damping_time_constant_s=0.0)[1]
    assert abs(coasting[-1]) > 0.2 * 0.5, coasting[-1]
