"""`teleop master|slave --config FILE` as real processes against `teleop sim-hw` on loopback, with the link's
other end in the test: the node engages, records every cycle, tells systemd READY=1 (once its hardware is
active), WATCHDOG=1 and STOPPING=1, stops safely on SIGTERM with the arm held, rides out a stalled peer within
its loss policy, and answers a device fault with FAULT, one log line naming the cause and a black box."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from teleop.rt.record_reader import read_records as read_cycles
from tests.hil_rigs import closing_rigs, skip_if_loop_overran
from tests.node_rigs import NodeRig, read_records, state_per_cycle

ENGAGED, FAULT, STOPPING = "ENGAGED", "FAULT", "STOPPING"
STATE_CODES = {"INIT": 0, "CONFIGURED": 1, "READY": 2, "ENGAGED": 3, "FAULT": 4, "STOPPING": 5}


@pytest.fixture
def rig_factory(tmp_path):
    with closing_rigs(lambda side, **kw: NodeRig(tmp_path, side, **kw)) as make:
        yield make


def _states(path, side):
    return state_per_cycle(path, side)


def _scheduling_of_children(pid: int) -> list[tuple[int, int]]:
    """(policy, priority) of each child process of `pid`."""
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        children = [int(c) for c in f.read().split()]
    return [(os.sched_getscheduler(c), os.sched_getparam(c).sched_priority) for c in children]


def _q(records, side):
    return np.array([m["q_rad"] for m in records[f"/{side}/joint_state"]])


@pytest.mark.parametrize("side, transport", [("master", "io_board"), ("slave", "io_board"), ("slave", "can")])
def test_node_engages_records_every_cycle_and_stops_safely_on_sigterm(rig_factory, side, transport):
    rig = rig_factory(side, transport=transport)
    rig.wait_ready()
    children = _scheduling_of_children(rig.proc.pid)  # the recorder, put below the loop once it runs real-time
    rig.responder.run(1.5)
    code = rig.stop()
    report = rig.report
    assert code == 0, rig.log
    if report["realtime"]["fifo_priority"] is not None:  # a run with the privilege (root in CI)
        assert children == [(os.SCHED_FIFO, 1)], children
    states = [c["state"] for c in report["state_changes"]]
    assert ENGAGED in states and states[-1] == STOPPING, states
    assert report["faults"] == [] and report["final_state"] == STOPPING
    rec = report["recording"]
    # every cycle recorded; 1.5 s engaged and more (fewer cycles where this machine makes the loop miss deadlines)
    assert rec["records"] == rec["cycles"] == report["loop"]["cycles"] > 750 and rec["dropped"] == 0
    # the phases partition each step, which the loop's execution time contains (it starts before the step)
    phases = report["loop"]["phases"]
    assert list(phases) == ["hal_read", "link_poll", "devices", "core", "hal_write", "link_send", "record"]
    assert all(p["p50_us"] <= p["p99_us"] <= p["max_us"] for p in phases.values())
    step_mean_us = sum(p["mean_us"] for p in phases.values())
    assert 0.8 * report["loop"]["cycle_us_mean"] <= step_mean_us <= report["loop"]["cycle_us_mean"] + 0.01
    assert phases["core"]["p50_us"] > 0 and phases["hal_read"]["p50_us"] > 0
    assert rig.responder.received > 200  # the node's packets reached its peer (the test's own loop polls slower)
    assert report["link"]["accepted"] > 500
    energy = report["link"]["passivity"]  # the core's layer, handed to the link statistics every cycle
    assert energy["updates"] == rec["cycles"] and energy["peer_energy_in_j"] == [0.0] * 6  # the test sends zeros
    assert min(energy["energy_in_j"] + energy["energy_out_j"]) >= 0.0

    records = read_records(rig.recording)
    codes = _states(rig.recording, side)
    assert len(codes) == rec["cycles"]
    assert [m["cycle"] for m in records[f"/{side}/joint_state"]] == list(range(rec["cycles"]))
    assert len(records[f"/{side}/state"]) == 1 + np.count_nonzero(np.diff(codes))  # on change, the first too
    assert (codes == STATE_CODES[ENGAGED]).any()
    stopping = np.flatnonzero(codes == STATE_CODES[STOPPING])
    # STOPPING is the run's last state, held for node.stop_hold_ms (200 cycles) before power off
    assert stopping[0] > 0 and stopping[-1] == len(codes) - 1 and len(stopping) >= 200
    q = _q(records, side)
    held = q[stopping] - q[stopping[0]]
    assert np.abs(held).max() < 0.02, "the arm moved while the node held it at the stop"

    messages = rig.notify.messages()
    fields = [f for m in messages for f in m.split("\n")]
    ready = fields.index("READY=1")
    assert "STOPPING=1" in fields[ready:]
    assert fields.count("WATCHDOG=1") >= 5  # every 100 ms of a run of over 1.5 s
    assert any(f.startswith("STATUS=ENGAGED") for f in fields)
    # READY=1 comes with the state the core reached once the hardware was active
    ready_message = next(m for m in messages if "READY=1" in m.split("\n"))
    assert "hardware active" in ready_message


def test_sigint_is_the_same_safe_stop_as_sigterm(rig_factory):
    """Ctrl-C at a terminal: the core goes to STOPPING, holds the arm for stop_hold_ms, the recorder finishes
    (records == cycles) and the node exits 0, as on SIGTERM."""
    import signal

    rig = rig_factory("slave")
    rig.wait_ready()
    rig.responder.run(0.5)
    assert rig.stop_clean(signal.SIGINT) == 0, rig.log
    report = rig.report
    assert report["final_state"] == STOPPING and report["faults"] == []
    assert report["recording"]["records"] == report["recording"]["cycles"] == report["loop"]["cycles"]
    assert "Traceback" not in rig.log and "KeyboardInterrupt" not in rig.log


def test_slave_holds_then_stops_when_the_peer_stalls_and_reengages_without_a_jump(rig_factory):
    loss = {"damping_after_ms": 50.0, "stop_after_ms": 100.0, "fade_ms": 50.0}
    rig = rig_factory("slave", loss=loss)
    rig.wait_ready()
    rig.responder.run(1.0)
    rig.responder.run(0.6, send=False)  # the master stalls: no command for 600 ms
    rig.responder.run(1.0)
    assert rig.stop_clean() == 0, rig.log
    records = read_records(rig.recording)
    codes = _states(rig.recording, "slave")
    codes = codes[:np.flatnonzero(codes == STATE_CODES[STOPPING])[0]]  # up to the stop at the end
    engaged = codes == STATE_CODES[ENGAGED]
    first = np.flatnonzero(engaged)[0]
    gap = np.flatnonzero(~engaged[first:])  # the cycles after engaging without the clutch
    assert len(gap) > 0, "the slave never left ENGAGED while its master was silent"
    # most of the stall, less the loss policy's 100 ms and scheduling noise, in time (the cycles of a loaded
    # machine are fewer: it skips deadlines)
    t_ms = read_cycles(rig.recording)[1]["t_ns"][:len(codes)] * 1e-6
    assert t_ms[first + gap[-1]] - t_ms[first + gap[0]] + 1.0 >= 0.6e3 - 100 - 300
    assert engaged[first + gap[-1] + 1:].any(), "the slave did not re-engage when its master came back"
    # it held the last command, then stopped at the loss policy's time: stop_after_ms = 100 cycles after the
    # last command that arrived (give or take two cycles, DESIGN.md section 8; a lower bound loose for cycles a
    # loaded machine skips)
    received = np.array([m["received"] for m in records["/slave/link"]])
    leave = first + gap[0]
    last_rx = np.flatnonzero(np.diff(received[:leave + 1]) > 0)[-1] + 1
    assert 50 <= leave - last_rx <= 100 + 2, (leave, last_rx)
    assert not (codes == STATE_CODES[FAULT]).any()
    q = _q(records, "slave")
    # no jump: the clutch re-anchors at the master's pose of the moment (a re-engagement at the responder's
    # absolute pose would move the arm by tenths of a radian); sagging or settling is millirad per cycle
    assert np.abs(np.diff(q, axis=0)).max() < 0.02, "a joint jumped (more than 20 mrad in one cycle)"
    back = first + gap[-1] + 1
    assert np.abs(q[back:back + 300] - q[first + gap[0] - 1]).max() < 0.05
    assert rig.report["link"]["restarts"] == 0


def test_a_killed_master_makes_the_slave_hold_then_stop_and_a_restarted_one_reengages_without_a_jump(rig_factory):
    loss = {"damping_after_ms": 50.0, "stop_after_ms": 100.0, "fade_ms": 50.0}
    rig = rig_factory("slave", loss=loss)
    rig.wait_ready()
    rig.responder.run(1.0)
    rig.responder.close()  # the master process is killed: its socket is gone, nothing more comes
    deadline = time.monotonic() + 0.8
    while time.monotonic() < deadline:  # 800 ms without a master
        rig.notify.messages()
        time.sleep(0.05)
    rig.responder.restart()  # and started again on its port: a new session, its sequence from 1
    rig.responder.run(1.5)
    assert rig.stop_clean() == 0, rig.log
    records = read_records(rig.recording)
    codes = _states(rig.recording, "slave")
    codes = codes[:np.flatnonzero(codes == STATE_CODES[STOPPING])[0]]
    engaged = codes == STATE_CODES[ENGAGED]
    first = np.flatnonzero(engaged)[0]
    gap = np.flatnonzero(~engaged[first:])
    assert len(gap) > 0, "the slave stayed ENGAGED with its master gone"
    leave, back = first + gap[0], first + gap[-1] + 1
    received = np.array([m["received"] for m in records["/slave/link"]])
    last_rx = np.flatnonzero(np.diff(received[:leave + 1]) > 0)[-1] + 1
    assert 50 <= leave - last_rx <= 100 + 2, (leave, last_rx)  # held, then stopped at stop_after_ms
    assert engaged[back:].any(), "the slave did not re-engage with the restarted master"
    assert not (codes == STATE_CODES[FAULT]).any()
    q = _q(records, "slave")
    assert np.abs(np.diff(q, axis=0)).max() < 0.02, "a joint jumped (more than 20 mrad in one cycle)"
    assert np.abs(q[back:back + 300] - q[leave - 1]).max() < 0.05  # re-anchored where it stopped
    assert rig.report["link"]["restarts"] == 1  # the slave saw a new master, not the old one's late packets


def test_an_injected_device_fault_gives_fault_one_log_line_and_a_black_box(rig_factory):
    rig = rig_factory("slave", faults=[{"kind": "amplifier_fault", "target": "elbow", "at_s": 2.5}])
    rig.wait_ready()
    rig.responder.run(8.0, until=lambda: any("STATUS=FAULT" in m for m in rig.notify.messages()))
    rig.responder.run(0.2)
    code = rig.stop()
    report = rig.report
    assert code == 1, rig.log  # the run had a fault
    if "elbow" not in report["faults"][0]:  # the machine's own fault came first: the injected one was not reached
        skip_if_loop_overran(report)
    assert len(report["faults"]) == 1
    reason = report["faults"][0]
    assert "elbow" in reason and "amplifier fault" in reason
    lines = [line for line in rig.log.splitlines() if "-> FAULT" in line]
    assert len(lines) == 1 and "elbow" in lines[0], rig.log
    boxes = report["recording"]["black_boxes"]
    assert len(boxes) == 1
    box = read_records(boxes[0])
    assert box["/blackbox"][0]["reason"] == reason
    assert 0 < len(box["/slave/joint_state"]) <= 500 and len(box["/slave/state"]) >= 1
    assert report["recording"]["records"] == report["recording"]["cycles"]


@pytest.mark.slow
def test_the_live_view_serves_the_nodes_channels_to_a_websocket_client(rig_factory):
    """--live HOST:PORT (port 0: any free one, named in the READY status): a Foxglove WebSocket client is
    advertised the node's channels and receives its joint-state messages while the node runs (the state channel
    is recorded, and served, on change)."""
    import json
    import re
    import struct

    from websockets.sync.client import connect

    rig = rig_factory("slave", node_args=("--live", "127.0.0.1:0"))
    rig.wait_ready()
    ready = next(m for m in rig.notify.messages() if "READY=1" in m.split("\n"))
    port = int(re.search(r"live view ws://127\.0\.0\.1:(\d+)", ready).group(1))
    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                 open_timeout=10) as ws:
        advertised = {}
        while "/slave/state" not in advertised:
            msg = json.loads(ws.recv(timeout=5))
            if msg["op"] == "advertise":
                advertised |= {c["topic"]: c for c in msg["channels"]}
        assert {"/slave/joint_state", "/slave/loop", "/slave/link", "/slave/hal"} <= advertised.keys()
        ws.send(json.dumps({"op": "subscribe",
                            "subscriptions": [{"id": 3, "channelId": advertised["/slave/joint_state"]["id"]}]}))
        frames = 0
        for _ in range(2000):  # bounded: answer the node's link while waiting for its messages
            rig.responder.run(0.002)
            try:
                frame = ws.recv(timeout=0.001)
            except TimeoutError:
                continue
            if isinstance(frame, bytes) and frame[0] == 1 and struct.unpack_from("<I", frame, 1)[0] == 3:
                frames += 1
                if frames >= 10:
                    break
        assert frames >= 10
    assert rig.stop_clean() == 0, rig.log


class StallingClock:
    """CLOCK_MONOTONIC whose sleep before cycle `at` lasts `stall_ns` longer: a stall of the loop's process; at
    sleep `reset_at` an operator's `kill -USR1` arrives."""

    def __init__(self, at: int, stall_ns: int, reset_at: int | None = None):
        from teleop.rt.clocks import MonotonicClock

        self._clock, self.at, self.stall_ns, self.sleeps = MonotonicClock(), at, stall_ns, 0
        self.reset_at = reset_at

    def now_ns(self) -> int:
        return self._clock.now_ns()

    def sleep_until(self, deadline_ns: int) -> None:
        self.sleeps += 1
        if self.sleeps == self.reset_at:
            import os
            import signal

            os.kill(os.getpid(), signal.SIGUSR1)
        self._clock.sleep_until(deadline_ns + (self.stall_ns if self.sleeps == self.at else 0))


def test_a_run_of_missed_deadlines_beyond_the_bound_is_a_fault_and_sigusr1_resets_it(tmp_path):
    """The node in this process on a clock that stalls once for 80 ms (80 deadlines missed in a row, bound 40; this machine alone stalls a process for 10-30 ms at times),
    then SIGUSR1: FAULT with its black box, then READY again."""
    from teleop.rt.node import Node
    from teleop.rt.node_config import load_node_setup
    from teleop.rt.sim_hw_child import SimHwChild
    from tests.hil_rigs import ROOT, free_udp_port
    from tests.node_rigs import node_files

    path, _ = node_files(tmp_path, "slave", free_udp_port(), free_udp_port(), node={"overrun_fault_cycles": 40, "encoder_jump_slack_ms": 500.0})
    # this is the test's own process: SCHED_FIFO (where permitted; undone when the node ends, so that the machine's
    # own stalls stay below the bound), but neither locked memory nor a frozen gc
    path.write_text(path.read_text().replace("lock_on_fault = true", "lock_memory = false\nfreeze_gc = false"))
    with SimHwChild("slave", path, cwd=ROOT):
        node = Node(load_node_setup(path, duration_s=1.5), clock=StallingClock(at=700, stall_ns=80_000_000,
                                                                              reset_at=1100))
        report = node.run().as_dict()
    if len(report["faults"]) > 1 and all("deadlines missed in a row" in f for f in report["faults"]):
        pytest.skip(f"this machine stalled the node past the bound on its own as well: {report['faults']}")
    assert len(report["faults"]) == 1 and "overrun: " in report["faults"][0], (report["state_changes"], report["loop"])
    assert "deadlines missed in a row" in report["faults"][0] and "node.overrun_fault_cycles = 40" in report["faults"][0]
    assert report["loop"]["longest_miss_run"] >= 41
    rec = report["recording"]
    assert rec["records"] == rec["cycles"] and len(rec["black_boxes"]) == 1
    assert read_records(rec["black_boxes"][0])["/blackbox"][0]["reason"] == report["faults"][0]
    states = [c["state"] for c in report["state_changes"]]
    assert states[states.index("FAULT") + 1] == "READY" and states[-1] == "STOPPING", states
    assert report["exit_code"] == 1  # the run had a fault, reset or not
