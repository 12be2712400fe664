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


def _step(D: np.ndarray, M: np.ndarray, period_s: float) -> float:
    """lambda_max(M^-1 D) T: what one period samples of the damping (above 2 it diverges)."""
    return float(np.max(np.real(np.linalg.eigvals(np.linalg.solve(M, np.diag(D)))))) * period_s


def test_each_joint_gets_the_largest_of_the_floor_the_ratio_and_the_time_constant_terms():
    m = np.array([4.0, 1.0, 0.01])
    M = np.diag(m)
    np.testing.assert_allclose(hold_damping(M, 1e-3, 8.0), [8.0, 8.0, 8.0])  # no inertia terms: the floor
    np.testing.assert_allclose(hold_damping(M, 1e-3, 8.0, stiffness=100.0, damping_ratio=1.0),
                               [2 * np.sqrt(400.0), 2 * np.sqrt(100.0), 8.0])  # 2 zeta sqrt(K M), floored
    np.testing.assert_allclose(hold_damping(M, 1e-3, 0.5, time_constant_s=0.25), [16.0, 4.0, 0.5])  # M / tau
    both = hold_damping(M, 1e-3, 0.0, stiffness=100.0, damping_ratio=1.0, time_constant_s=0.05)
    np.testing.assert_allclose(both, [80.0, 20.0, 2 * np.sqrt(1.0)])
    assert hold_damping(M, 1e-2, 100.0, stiffness=1e4, damping_ratio=5.0)[2] == 100.0  # the floor is the user's


@pytest.mark.parametrize("coupling", [0.0, 0.9])
def test_the_inertia_terms_never_damp_more_than_one_period_can_sample(coupling):
    m = np.array([4.0, 1.0, 0.01])
    M = np.diag(m)
    M[0, 1] = M[1, 0] = coupling * np.sqrt(m[0] * m[1])  # joints that move each other (the upper triangle read)
    D = hold_damping(np.triu(M), 1e-2, 0.0, stiffness=1e4, damping_ratio=5.0)
    assert _step(D, M, 1e-2) == pytest.approx(INERTIA_DAMPING_STEP_LIMIT)  # scaled down to the limit, together
    np.testing.assert_allclose(D / D[0], np.sqrt(m / m[0]))  # in the ratio the law gives them
    # a tiny time constant on the master's arm at a pose of its workspace: stable however small tau is given
    core = make_core("master")
    M_arm = core.model.mass_matrix(np.array(MASTER_OUT))
    D_arm = hold_damping(M_arm, 1e-3, 0.0, time_constant_s=1e-4)
    assert _step(D_arm, M_arm, 1e-3) == pytest.approx(INERTIA_DAMPING_STEP_LIMIT)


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
    assert damping[SHOULDER] > 50.0  # 2 sqrt(300 * 2.26): the shoulder's own, not the wrist's 8
    assert damping.min() == configs()[1].safe_state.damping_n_m_s_per_rad  # the light joints keep the floor
    assert _overshoot(angle) < 0.05, _overshoot(angle)
    assert np.abs(angle[-500:]).max() < 0.02 * np.abs(angle).max()  # settled at the pose held within 1.5 s
    # one damping for every joint, as before: the shoulder rang about its hold (zeta 0.15)
    ringing, _, _ = _fault_response("slave", SHOULDER, 1.0, 2.0, damping_ratio=0.0)
    assert _overshoot(ringing) > 0.5, _overshoot(ringing)


@pytest.mark.parametrize("time_constant_s", [0.1, 0.2])
def test_the_masters_heavy_base_let_go_in_motion_slows_within_its_time_constant(time_constant_s):
    mass = np.diag(make_core("master").model.mass_matrix(np.array(MASTER_OUT)))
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


def test_the_masters_damping_follows_the_handle_the_operator_moves_in_the_safe_state():
    core = make_core("master")
    home = home_q(core)
    core.configure(sensing(0, home))
    core.step(sensing(1, home, fault="test: a fault at home"), None, CoreRequests())
    tau = configs()[0].safe_state.damping_time_constant_s
    at_home = core.hold_damping
    assert at_home[MASTER_BASE] == pytest.approx(core.model.mass_matrix(home)[0, 0] / tau)
    # the operator takes the handle out to MASTER_OUT (in small steps, as a hand moves it)
    for k, s in enumerate(np.linspace(0.0, 1.0, 50), start=2):
        q = home + s * (np.array(MASTER_OUT) - home)
        assert core.step(sensing(k, q), None, CoreRequests()).state == NodeState.FAULT
    M_out = core.model.mass_matrix(np.array(MASTER_OUT))
    # set again on the way: within REDAMP_RAD of the end pose, so near its inertia, far above home's
    assert core.hold_damping[MASTER_BASE] > 2.0 * at_home[MASTER_BASE]
    assert core.hold_damping[MASTER_BASE] == pytest.approx(M_out[0, 0] / tau, rel=0.3)
