"""`teleop slave --config FILE` with the camera head (`[hardware.camera_head]`) as a real process against
`teleop sim-hw slave` serving its three CSP drives on a cross-process CAN bus (teleop_ipc), the master played by
the test with a scripted head motion in its commands: the cameras follow the operator's head, hold where they
are when the commands carry no head, the node's report gives the latency and the pointing error, every cycle
of the head is in the recording, and a drive fault of the head faults the node with one line naming the drive."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from teleop.controllers.camera_head import head_angles
from teleop.sim_hw.head_motion import HeadMotion
from tests.hil_rigs import closing_rigs, skip_if_loop_overran
from tests.node_rigs import NodeRig, ScriptedHead, read_records, state_per_cycle

FOLLOW_S = 3.0  # quick-turns: 60 deg left at 0.5 s, 120 deg right at 1.5 s, 60 deg back at 2.5 s (0.25 s each)
HOLD_S = 1.0
SETTLED_S = 0.4  # after a turn has ended, the cameras are where the head is
HOLD_ERROR_DEG = 1.0  # the head's position loop and the encoder's quantisation at rest
ENGAGED = 3


@pytest.fixture
def rig_factory(tmp_path):
    with closing_rigs(lambda **kw: NodeRig(tmp_path, "slave", camera_head=True, **kw)) as make:
        yield make


def _camera(records):
    head = records["/slave/camera_head"]
    t = np.array([m["timestamp"]["sec"] * 1_000_000_000 + m["timestamp"]["nsec"] for m in head])
    return (t, np.array([m["measured_rad"] for m in head]), np.array([m["target_rad"] for m in head]),
            np.array([bool(m["following"]) for m in head]))


@pytest.mark.parametrize("transport", ["can", pytest.param("io_board", marks=pytest.mark.slow)])
def test_the_cameras_follow_the_scripted_head_then_hold_when_the_head_is_absent(rig_factory, transport):
    rig = rig_factory(transport=transport)
    rig.wait_ready()
    rig.responder.run(0.3)  # engaged, no head yet: the cameras rest where they are
    t0 = time.monotonic_ns()
    head = ScriptedHead(HeadMotion("quick-turns"), t0)
    rig.responder.head = head
    rig.responder.run(FOLLOW_S)
    t_absent = time.monotonic_ns()
    rig.responder.head = None  # the master's tracker lost: the commands carry no head
    rig.responder.run(HOLD_S)
    code = rig.stop()
    report = rig.report
    skip_if_loop_overran(report)
    assert code == 0, rig.log
    assert report["faults"] == []
    cam = report["camera_head"]
    assert cam["fault"] is None
    assert cam["latency_samples"] > 50, cam
    # the head-motion-to-camera latency from the head's arrival at the slave: in lockstep these turns give p50
    # 11.7 ms, p99 150 ms (the 120 deg turn is faster than the head's 600 deg/s; README), with room for this
    # shared machine, where this test's own loop (the master's end, at normal scheduling beside three real-time
    # processes) sends its heads late at times: p50 46 ms seen in CI
    assert 0.0 < cam["latency_ms_p50"] < 80.0 and cam["latency_ms_p50"] <= cam["latency_ms_p99"] < 400.0, cam
    # most of the run the cameras point where the head does; the p99 is the 120 deg turn, faster than the head
    # (39.6 deg at most in lockstep), plus what a stall of this machine adds to it
    assert 0.0 <= cam["error_deg_p50"] < 2.0 and cam["error_deg_p50"] <= cam["error_deg_p99"] < 120.0, cam
    assert cam["following_s"] > 0.8 * FOLLOW_S

    records = read_records(rig.recording)
    t, measured, target, following = _camera(records)
    assert len(t) == report["recording"]["cycles"] == len(measured)  # the head's channel in every record
    states = state_per_cycle(rig.recording, "slave")
    # engaged throughout, but for a stall of this machine's test loop longer than the loss policy's 200 ms
    assert (states[(t > t0) & (t < t_absent)] == ENGAGED).mean() > 0.9
    # at the holds after the turns, the cameras point where the operator's head does
    motion = HeadMotion("quick-turns")
    for hold_from, hold_to in ((0.75 + SETTLED_S, 1.45), (1.75 + SETTLED_S, 2.45)):  # the next turns at 1.5, 2.5 s
        sel = (t - t0 >= hold_from * 1e9) & (t - t0 <= hold_to * 1e9)
        assert sel.sum() > 100
        truth = np.array(head_angles(motion.orientation(hold_from)))
        assert abs(truth[0]) > math.radians(55.0)  # the head turned away from where the cameras started
        error = np.degrees(np.abs(measured[sel] - truth))
        assert error.max() < HOLD_ERROR_DEG, (hold_from, error.max(axis=0))
    # the head absent (the link fresh): the trajectory comes to rest where it was and stays there
    absent = (t >= t_absent + 0.05e9) & (states != 5)
    assert absent.sum() > 0.3 * HOLD_S * 1000 and not following[absent].any()  # cycles run (deadlines missed here)
    assert np.ptp(target[absent], axis=0).max() < math.radians(0.01)
    assert np.degrees(np.ptp(measured[absent], axis=0)).max() < HOLD_ERROR_DEG


@pytest.mark.parametrize("transport, fault, drive, reason", [
    ("io_board", "amplifier_fault", "camera_tilt", "EMCY"),
    pytest.param("can", "heartbeat_loss", "camera_pan", "heartbeat", marks=pytest.mark.slow)])
def test_a_drive_fault_of_the_camera_head_faults_the_node_with_one_line_naming_the_drive(
        rig_factory, transport, fault, drive, reason):
    # from 5 s of the simulator's time on: after the node is up and following
    rig = rig_factory(transport=transport, sim_extra=("--fault", f"{fault},target={drive},at_s=5.0"))
    rig.wait_ready()
    rig.responder.head = ScriptedHead(HeadMotion("quick-turns"), time.monotonic_ns())
    rig.responder.run(12.0, until=lambda: any("STATUS=FAULT" in m for m in rig.notify.received))
    code = rig.stop()
    report = rig.report
    skip_if_loop_overran(report)
    assert code == 1, rig.log
    assert len(report["faults"]) == 1, report["faults"]
    fault = report["faults"][0]
    assert "camera head" in fault and drive in fault and reason in fault, fault
    lines = [line for line in rig.log.splitlines() if drive in line]
    assert len(lines) == 1, rig.log
    assert report["camera_head"]["fault"].startswith(drive), report["camera_head"]
    assert report["recording"]["black_boxes"], report["recording"]
