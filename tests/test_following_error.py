"""The slave's following-error window (stiffness_control.max_joint_error_rad): a joint further from its
reference q_d than the window is a fault of that same cycle, naming the joint, its error and the key; within the
window nothing changes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from teleop.controllers.node_state import NodeState

from core_helpers import configs, engage_requests, home_q, make_core, peer_for, sensing


def _engaged_slave(**stiffness_control):
    slave = configs()[1]
    core = make_core("slave", stiffness_control=replace(slave.stiffness_control, **stiffness_control))
    q = home_q(core)
    core.configure(sensing(0, q))
    for k in range(1, 6):
        out = core.step(sensing(k, q), peer_for(core), engage_requests(core))
    assert out.state == NodeState.ENGAGED, out.event
    return core, q


@pytest.mark.parametrize("joint", [1, 6])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_joint_beyond_the_window_from_its_reference_is_a_fault_of_that_cycle(joint, sign):
    core, q = _engaged_slave(max_joint_error_rad=0.1)
    moved = q.copy()
    moved[joint] += sign * 0.12  # the arm is elsewhere than the law holds it (q_d stays at the held pose)
    out = core.step(sensing(6, moved), peer_for(core), engage_requests(core))
    assert out.state == NodeState.FAULT
    name = core.model.joints[joint].name
    assert f"joint {name} is {sign * 0.12:+.4g} rad from its reference (q - q_d)" in out.event, out.event
    assert "stiffness_control.max_joint_error_rad = 0.1" in out.event
    np.testing.assert_array_equal(core.q_hold, moved)  # the safe state holds where the arm is


def test_within_the_window_the_cycle_runs_as_before():
    core, q = _engaged_slave(max_joint_error_rad=0.1)
    moved = q.copy()
    moved[1] += 0.08
    out = core.step(sensing(6, moved), peer_for(core), engage_requests(core))
    assert out.state == NodeState.ENGAGED, out.event
