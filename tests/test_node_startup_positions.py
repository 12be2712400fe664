"""A node waits for its arm's first angles before it activates (teleop/rt/node_hardware.wait_for_positions): the
hardware takes them from a read in which every joint is fresh at once, so joints answering in different reads (CAN
drives whose TPDOs of one SYNC straddle two reads while the devices come up) must not end the wait; it ended there
once, and activate() raised "no encoder reading yet". Bounded: a clear error when it never happens."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from teleop.drivers.hardware_config import load_hardware_config
from teleop.drivers.robot_hardware import HardwareState, RobotHardware
from teleop.errors import HardwareError
from teleop.rt.clocks import VirtualClock
from teleop.rt.node_hardware import wait_for_positions
from tests.test_robot_hardware import ScriptedTransport

HW = Path(__file__).resolve().parents[1] / "config" / "hardware"
P = 1_000_000


class StaggeredTransport(ScriptedTransport):
    """Each read brings half of the joints (alternately the first and the second half) for the first `staggered`
    reads, then every joint each read (staggered None: halves forever)."""

    def __init__(self, n, staggered: int | None):
        super().__init__(n)
        self.staggered, self.reads = staggered, 0

    def read(self, t_ns, period_ns):
        half = np.arange(self._n) < self._n // 2
        fresh = np.ones(self._n, dtype=bool)
        if self.staggered is None or self.reads < self.staggered:
            fresh = half if self.reads % 2 == 0 else ~half
        self.sample.joints_fresh[:] = fresh
        self.sample.counts[:] = 1000 + self.reads  # moving a little, as a sagging arm's encoders
        self.reads += 1
        return super().read(t_ns, period_ns)


@pytest.fixture
def cfg():
    return load_hardware_config(HW / "slave_can.toml")


def test_joints_fresh_in_different_reads_do_not_end_the_wait_an_all_fresh_read_does(cfg):
    transport = StaggeredTransport(cfg.n_joints, staggered=7)
    hw = RobotHardware(cfg, transport)
    reading = wait_for_positions(hw, VirtualClock(), P, timeout_ns=10**9)
    assert transport.reads == 8  # returned at the first read with every joint fresh, not at the second
    assert reading.joints_fresh.all() and hw.has_positions
    hw.activate()  # the race's symptom: "activate: no encoder reading yet"
    assert hw.state == HardwareState.ACTIVE
    assert all(enable is False for enable, _ in transport.writes)  # the amplifiers stayed off while it waited


def test_joints_never_fresh_together_end_the_wait_with_an_error_saying_so(cfg):
    hw = RobotHardware(cfg, StaggeredTransport(cfg.n_joints, staggered=None))
    with pytest.raises(HardwareError, match="every joint reported a position .* but never all in one read"):
        wait_for_positions(hw, VirtualClock(), P, timeout_ns=50 * P)
    assert not hw.has_positions


def test_a_silent_joint_is_named_when_the_wait_times_out(cfg):
    transport = ScriptedTransport(cfg.n_joints)
    transport.sample.joints_fresh[-1] = False
    hw = RobotHardware(cfg, transport)
    with pytest.raises(HardwareError, match=rf"no position from joint\(s\) \['{hw.names[-1]}'\]"):
        wait_for_positions(hw, VirtualClock(), P, timeout_ns=20 * P)


class InterruptingClock:
    """CLOCK_MONOTONIC whose first sleep brings a Ctrl-C (SIGINT to this process): the operator stops the node
    while it still waits for its devices."""

    def __init__(self):
        from teleop.rt.clocks import MonotonicClock

        self._clock, self.sleeps = MonotonicClock(), 0

    def now_ns(self) -> int:
        return self._clock.now_ns()

    def sleep_until(self, deadline_ns: int) -> None:
        import os
        import signal

        self.sleeps += 1
        if self.sleeps == 1:
            os.kill(os.getpid(), signal.SIGINT)
        self._clock.sleep_until(deadline_ns)


def test_a_node_stopped_before_its_hardware_answered_reports_that_in_words_and_in_one_json_object(tmp_path):
    """Nothing serves the node's I/O board: SIGINT during the wait ends it cleanly (exit 0) with a report that
    says it stopped during start-up (no core state to name), no cycle, no link share and an empty recording."""
    import json

    from teleop.rt.node import Node
    from teleop.rt.node_config import load_node_setup
    from tests.hil_rigs import free_udp_port
    from tests.node_rigs import node_files

    path, _ = node_files(tmp_path, "master", free_udp_port(), free_udp_port())
    # this test's own process: neither SCHED_FIFO, locked memory nor a frozen gc
    path.write_text(path.read_text().replace("fifo_priority = 70\nlock_on_fault = true",
                                             "fifo_priority = 0\nlock_memory = false\nfreeze_gc = false"))
    run = Node(load_node_setup(path), clock=InterruptingClock()).run()
    text = run.text()
    assert text.splitlines()[0].startswith("teleop master: stopped during start-up, before its hardware was "
                                           "active; 0 cycles"), text
    assert "None" not in text and "  states: none" in text and "success rate -" in text
    report = json.loads(json.dumps(run.as_dict(), allow_nan=False))
    assert report["final_state"] is None and report["exit_code"] == 0 and report["faults"] == []
    assert report["state_changes"] == [] and report["loop"]["cycles"] == 0
    assert report["link"]["success_rate"] is None and report["link"]["success_rate_at_end"] is None
    assert report["recording"]["records"] == report["recording"]["cycles"] == 0
    assert report["hardware"]["state_at_stop"] == "unconfigured"
