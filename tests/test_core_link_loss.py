"""The loss policy through the cores (DESIGN.md section 7), and the cores' outputs as the pipelines plus that
policy: what the lockstep runner computed before the cores existed, now in one place."""

import numpy as np
import pytest

from teleop.controllers import quaternion as quat
from teleop.controllers.link_loss import LOST
from teleop.controllers.messages import CommandMessage, FeedbackMessage
from teleop.controllers.node_state import NodeState
from teleop.controllers.side_io import CoreRequests
from teleop.controllers.velocity_estimate import VelocityEstimator
from teleop.link import packets

from core_helpers import configs, home_q, make_core, sensing

S = NodeState


def command_at(core, offset_m, engage=True):
    """The master's command for a slave tool offset `offset_m` from its start (the clutch maps it 1:1)."""
    p0 = core.pipeline.clutch.R_sm.T @ np.array(offset_m, dtype=float)
    return CommandMessage(np.array((0.3, 0.1, 0.2)) + p0, quat.IDENTITY.copy(), None, engage, np.zeros(6), None,
                          np.zeros(6))


def test_the_link_packets_decode_into_the_cores_messages():
    assert packets.Command is CommandMessage and packets.Feedback is FeedbackMessage


def test_a_lost_command_link_holds_then_damps_then_stops_and_re_engages_without_a_jump():
    core = make_core("slave")
    policy = core.loss  # 10 ms hold, then damping, 20 ms the safe stop
    q = home_q(core)
    core.configure(sensing(0, q))
    k = 0
    for k in range(1, 30):
        out = core.step(sensing(k, q), command_at(core, (0.0, 0.0, 0.001 * k)), CoreRequests())
    assert out.state == S.ENGAGED
    p_desired = core.floats("/slave/desired:p_m").copy()
    stages = []
    for age in range(1, 41):
        out = core.step(sensing(k + age, q), None, CoreRequests())
        stages.append((age, out.state, core.record["/slave/link_loss:damping_n_m_s_per_rad"].item(), out.event))
        if age < 20:  # held: the last command is still used as it is
            np.testing.assert_array_equal(core.floats("/slave/desired:p_m"), p_desired)
    damping = {age: d for age, _, d, _ in stages}
    assert all(damping[a] == 0.0 for a in range(1, 10))
    assert all(damping[a] == policy.damping_n_m_s_per_rad for a in range(10, 20))
    states = {age: s for age, s, _, _ in stages}
    assert all(states[a] == S.ENGAGED for a in range(1, 20)) and all(states[a] == S.READY for a in range(20, 41))
    assert stages[19][3] == "slave: ENGAGED -> READY: command link lost" and core.freshness.state == LOST
    # the clutch holds the pose of the safe stop (no drift while lost)
    p_held = core.floats("/slave/desired:p_m").copy()
    np.testing.assert_allclose(p_held, p_desired, atol=1e-12)
    # commands come back 5 cm away: the clutch re-anchors there, the desired pose does not jump
    k += 41
    out = core.step(sensing(k, q), command_at(core, (0.0, 0.05, 0.0)), CoreRequests())
    assert out.state == S.ENGAGED and out.event == "slave: READY -> ENGAGED: engaged by the master"
    np.testing.assert_allclose(core.floats("/slave/desired:p_m"), p_held, atol=1e-12)


def test_the_master_fades_the_displayed_force_as_its_feedback_ages():
    core = make_core("master")
    policy = core.loss
    q = home_q(core)
    core.configure(sensing(0, q))
    h_r = np.array((4.0, 0.0, -2.0, 0.0, 0.1, 0.0))
    feedback = FeedbackMessage(h_r, np.zeros(3), quat.IDENTITY.copy(), np.zeros(3), quat.IDENTITY.copy(), 1,
                               np.zeros(6))
    for k in range(1, 5):
        out = core.step(sensing(k, q), feedback, CoreRequests(engage=True))
    np.testing.assert_array_equal(core.floats("/master/displayed:wrench_n"), h_r)
    gains = []
    for age in range(1, 26):
        out = core.step(sensing(4 + age, q), None, CoreRequests(engage=True))
        gains.append(core.record["/master/displayed:gain"].item())
        np.testing.assert_allclose(core.floats("/master/displayed:wrench_n"), h_r * gains[-1])
    fade = round(policy.fade_ms)
    expected = [1.0 if a < 10 else max(0.0, 1.0 - (a - 10 + 1) / fade) if a < 20 else 0.0 for a in range(1, 26)]
    np.testing.assert_allclose(gains, expected)
    assert out.state == S.READY  # lost: not engaged though the operator still engages
    # not engaging: nothing displayed even with fresh feedback
    out = core.step(sensing(40, q), feedback, CoreRequests(engage=False))
    assert not core.floats("/master/displayed:wrench_n").any() and out.state == S.READY


@pytest.mark.parametrize("seed", [1, 2])
def test_the_slave_core_is_its_pipeline_with_the_loss_policy_and_the_velocity_estimate(seed):
    """Against the pipeline driven by hand the way the documented policy says (the lockstep's old slave_half)."""
    rng = np.random.default_rng(seed)
    core, reference = make_core("slave"), make_core("slave").pipeline
    q0 = home_q(core)
    core.configure(sensing(0, q0))
    reference.reset(q0 + 0.01 * np.sin(0.01 + np.arange(7)))  # the core re-anchors where it is when powered
    _, slave = configs()
    velocity = VelocityEstimator(q0, 1e-3, slave.stiffness_control.velocity_cutoff_hz)
    fresh = core.loss.freshness(1_000_000)
    last = None
    for k in range(1, 400):
        q = q0 + 0.01 * np.sin(0.01 * k + np.arange(7))
        wrench = rng.normal(0.0, 2.0, 6)
        arrived = rng.random() > (0.9 if 150 < k < 200 else 0.1)  # a burst of loss long enough to stop
        command = command_at(core, (0.02 * np.sin(0.005 * k), 0.0, 0.01)) if arrived else None
        out = core.step(sensing(k, q, wrench=wrench), command, CoreRequests())
        dq = velocity.update(q)
        fresh.update(command is not None)
        last = command if command is not None else last
        expected = reference.step(q, dq, wrench, last if fresh.state != LOST else None,
                                  core.loss.damping_n_m_s_per_rad * fresh.damping_gain)
        np.testing.assert_array_equal(out.tau_nm, expected.torque_nm)
        np.testing.assert_array_equal(out.message.wrench_n, expected.wrench_feedback)
        assert out.link_code == fresh.code


def test_the_master_core_is_its_pipeline_with_the_display_gain_and_the_velocity_estimate():
    rng = np.random.default_rng(3)
    core, reference = make_core("master"), make_core("master").pipeline
    q0 = home_q(core)
    core.configure(sensing(0, q0))
    reference.reset(q0 + 1e-4 * np.sin(0.02 + np.arange(10)))  # the core re-anchors where it is when powered
    master, _ = configs()
    velocity = VelocityEstimator(q0, 1e-3, master.joint_control.velocity_cutoff_hz)
    fresh = core.loss.freshness(1_000_000)
    last = np.zeros(6)
    for k in range(1, 300):
        q = q0 + 1e-4 * np.sin(0.02 * k + np.arange(10))
        engage = k > 20
        arrived = rng.random() > (0.95 if 100 < k < 140 else 0.1)
        h_r = rng.normal(0.0, 1.0, 6)
        feedback = FeedbackMessage(h_r, np.zeros(3), quat.IDENTITY.copy(), np.zeros(3), quat.IDENTITY.copy(), 1,
                                   np.zeros(6)) if arrived else None
        wrench = rng.normal(0.0, 1.0, 6)
        out = core.step(sensing(k, q, wrench=wrench), feedback, CoreRequests(engage=engage))
        dq = velocity.update(q)
        fresh.update(feedback is not None)
        last = h_r if feedback is not None else last
        expected = reference.step(q, dq, wrench, last, fresh.gain if engage else 0.0)
        np.testing.assert_array_equal(out.tau_nm, expected.torque_nm)
        np.testing.assert_array_equal(out.message.p_master_m, expected.p_ref_m)
        assert out.message.engage == engage and out.link_code == fresh.code
