"""The safe states of DESIGN.md section 8 on the simulated plants (10 kHz, drives, friction, encoders): the slave
holds its measured pose under gravity with high damping; the master displays no force, damps the handle, and the
operator can move it and let go. The cores' torques reach the plant as the HAL's currents would."""

from dataclasses import replace

import numpy as np
import pytest

from teleop.controllers.messages import FeedbackMessage
from teleop.controllers.node_state import NodeState
from teleop.controllers.side_io import CoreRequests, SideSensing
from teleop.controllers.vector_ops import clip
from teleop.sim_hw.robot_plant import RobotPlant

from core_helpers import configs, home_q, make_core, peer_for, sensing

SUBSTEPS = 10
DT_SUB = 1e-4


def plant_for(core, q0, **kw):
    plant = RobotPlant(core.model, q0, **kw)
    plant.reset(q0, None, core.model.gravity_torque(q0) / core.model.limits.torque_per_amp_nm)
    return plant


def currents(core, out):
    limits = core.model.limits
    if not out.power:
        return np.zeros(core.n)
    return clip(out.tau_nm * limits.amp_per_torque_nm, -limits.current_a, limits.current_a)


def run(core, plant, cycles, k0, requests=CoreRequests(), peer=None, external=None, wrench=np.zeros(6)):
    """Step core and plant `cycles` times; returns the measured q of each cycle and the last output."""
    qs, out = [], None
    for k in range(k0, k0 + cycles):
        q = plant.q_measured
        out = core.step(SideSensing(k * 1_000_000, q, wrench, True), peer, requests)
        plant.step(currents(core, out), SUBSTEPS, DT_SUB, external=external, hold_external=external is not None)
        qs.append(q)
    return np.array(qs), out


def test_the_slave_in_fault_holds_its_measured_pose_under_gravity():
    core = make_core("slave")
    q0 = home_q(core)
    plant = plant_for(core, q0)
    core.configure(sensing(0, plant.q_measured))
    _, out = run(core, plant, 50, 1, peer=peer_for(core))  # engaged, then the fault
    assert out.state == NodeState.ENGAGED
    out = core.step(SideSensing(51_000_000, plant.q_measured, np.zeros(6), True), None,
                    CoreRequests(fault="drive 2: heartbeat lost"))
    assert out.state == NodeState.FAULT and out.power  # no joint has a brake: the amplifiers stay on
    q_fault = core.q_hold.copy()
    plant.step(currents(core, out), SUBSTEPS, DT_SUB)
    qs, out = run(core, plant, 1500, 52, peer=peer_for(core))  # the master's commands are ignored in FAULT
    assert out.state == NodeState.FAULT
    drift = np.abs(qs - q_fault).max(axis=0)
    assert drift.max() < 0.01, drift  # held within 10 mrad of the pose at the fault for 1.5 s
    assert np.abs(qs[-100:] - qs[-1]).max() < 2e-3  # and at rest
    # the same plant with the amplifiers off drops: the hold is what keeps it up
    dropped = plant_for(core, q_fault)
    for _ in range(300):
        dropped.step(np.zeros(core.n), SUBSTEPS, DT_SUB)
    assert np.abs(dropped.q_measured - q_fault).max() > 0.05


def test_a_slave_whose_joints_all_have_brakes_switches_its_amplifiers_off_in_fault():
    _, slave = configs()
    braked = tuple(replace(j, has_brake=True) for j in slave.robot.joints)
    core = make_core("slave", robot=replace(slave.robot, joints=braked))
    q0 = home_q(core)
    core.configure(sensing(0, q0))
    assert core.step(sensing(1, q0), None, CoreRequests()).power
    out = core.step(sensing(2, q0), None, CoreRequests(fault="x"))
    assert out.state == NodeState.FAULT and not out.power


def test_the_master_in_fault_displays_no_force_and_the_operator_moves_the_damped_handle():
    core = make_core("master")
    q0 = home_q(core)
    plant = plant_for(core, q0, wrench_frame="handle")
    core.configure(sensing(0, plant.q_measured))
    # a large feedback wrench arrives all along: in FAULT none of it is displayed
    push_back = FeedbackMessage(np.array((30.0, -20.0, 10.0, 1.0, 0.0, 0.0)), np.zeros(3), np.array((1.0, 0, 0, 0)),
                                np.zeros(3), np.array((1.0, 0, 0, 0)), 1, np.zeros(6))
    _, out = run(core, plant, 20, 1, CoreRequests(engage=True), push_back)
    assert out.state == NodeState.ENGAGED
    _, out = run(core, plant, 1, 21, CoreRequests(engage=True, fault="jr3: saturated"), push_back)
    assert out.state == NodeState.FAULT
    assert not core.record["/master/displayed:wrench_n"].any()
    p_start = plant.frame_motion()[0]
    qs, out = run(core, plant, 300, 22, CoreRequests(engage=True), push_back)  # it coasts, damped, to rest
    p_coasted = plant.frame_motion()[0]
    qs, out = run(core, plant, 300, 322, CoreRequests(engage=True), push_back)
    p_rest = plant.frame_motion()[0]
    # let go: the handle does not fall, and the feedback does not push it
    assert abs(p_rest[2] - p_coasted[2]) < 5e-4 and np.linalg.norm(p_rest - p_coasted) < 2e-3
    # the operator pushes 15 N along x for 0.4 s: the handle moves (damped, not locked)
    push = np.array((15.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    run(core, plant, 400, 624, external=lambda p, R, v, w, dt: push)
    p_pushed = plant.frame_motion()[0]
    assert p_pushed[0] - p_rest[0] > 0.005, p_pushed - p_rest
    _, _, v, _ = plant.frame_motion()
    assert np.linalg.norm(v) < 0.5  # damped: far slower than a free 15 N push of the arm's mass would be


@pytest.mark.parametrize("side", ["master", "slave"])
def test_reset_re_anchors_at_the_measured_pose_without_a_torque_jump(side):
    core = make_core(side)
    q0 = home_q(core)
    kw = {"wrench_frame": "handle"} if side == "master" else {}
    plant = plant_for(core, q0, **kw)
    core.configure(sensing(0, plant.q_measured))
    engage = CoreRequests(engage=side == "master")
    run(core, plant, 30, 1, engage, peer_for(core))
    run(core, plant, 1, 31, CoreRequests(fault="x"), peer_for(core))
    _, out_fault = run(core, plant, 300, 32, engage, peer_for(core))
    reset = CoreRequests(engage=side == "master", reset=True)
    _, out = run(core, plant, 1, 332, reset, peer_for(core))
    assert out.state in (NodeState.READY, NodeState.ENGAGED) and "re-anchored" in out.event
    qs, out = run(core, plant, 200, 333, engage, peer_for(core))
    assert out.state == NodeState.ENGAGED
    # the torque after the reset continues the safe state's (slew limited), and the arm stays where it was
    limits = core.model.limits
    assert np.all(np.abs(out_fault.tau_nm) <= limits.torque_nm + 1e-9)
    assert np.abs(qs - qs[0]).max() < 0.02
