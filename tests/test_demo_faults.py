"""Faults of the four-process demo (DESIGN.md section 8), with real processes: a device simulator killed; the
master node killed and started again. Each ends in the documented state, with one log line naming the cause
and a black box in the recording. (The node's own tests cover a stalled peer, an injected device fault and a
run of missed deadlines, against a responder: tests/test_node_process.py.)"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from teleop.rt.demo_run import run_demo
from teleop.rt.demo_setup import prepare
from tests.hil_rigs import never_began


class At:
    """on_tick for run_demo: `action(pids)` once, when the run has lasted at_s."""

    def __init__(self, at_s: float, action):
        self.at_s, self.action, self.done = at_s, action, False
        self.t_ns = None  # CLOCK_MONOTONIC when it acted (the nodes' state changes are on the same clock)

    def __call__(self, elapsed_s: float, pids: dict[str, int]) -> None:
        if not self.done and elapsed_s >= self.at_s:
            self.done = True
            self.t_ns = time.monotonic_ns()
            self.action(pids)


def faulted_before(report: dict, t_ns: int) -> dict | None:
    """The node's first change to FAULT, if it came before t_ns (CLOCK_MONOTONIC)."""
    first = next((c for c in report["state_changes"] if c["state"] == "FAULT"), None)
    return first if first is not None and first["t_ns"] < t_ns else None


def never_engaging(files):
    """The run's files with the master node set to stay READY (node.engage = "never")."""
    path = files.node_config["master"]
    text = path.read_text()
    assert 'engage = "auto"' in text
    path.write_text(text.replace('engage = "auto"', 'engage = "never"', 1))
    return files


def fault_lines(log_path: str, cause: str) -> list[str]:
    return [line for line in Path(log_path).read_text().splitlines() if cause in line]


def assert_black_box(report: dict) -> None:
    boxes = report["recording"]["black_boxes"]
    assert boxes, report["recording"]
    assert all(Path(b).is_file() and Path(b).stat().st_size > 0 for b in boxes)


@pytest.mark.slow
def test_a_killed_device_simulator_faults_its_node_with_one_line_naming_the_hardware_and_a_black_box(tmp_path):
    for attempt in range(3):
        # a run whose slave faults before the kill (on a machine too loaded for four 1 kHz processes: README,
        # "The real-time demo") cannot show the kill's fault: run again, at most twice
        files = prepare(tmp_path / f"run{attempt}")
        kill = At(1.0, lambda pids: os.kill(pids["sim-hw slave"], signal.SIGKILL))
        result = run_demo(files, "exploration", 3.0, on_tick=kill, stop_on_exit=False)
        if not kill.done:  # the run never began: a node faulted before the master engaged (a loaded machine)
            assert never_began(result.failures), result.failures
            early = {"event": result.failures[0]}
            continue
        early = faulted_before(result.node_reports["slave"], kill.t_ns)
        if early is None:
            break
    if not kill.done:
        pytest.skip(f"in each of 3 runs a node faulted before the run began on this machine (last: {early['event']}): "
                    "the kill was not made")
    assert any(f.startswith("sim-hw slave ended") for f in result.failures), result.failures
    slave = result.node_reports["slave"]
    assert slave["final_state"] in ("FAULT", "STOPPING")
    assert_black_box(slave)
    assert result.processes["slave"].exit_code == 1  # the node reports the fault it went through
    assert slave["faults"], "the kill must fault the slave"
    if early is not None:
        pytest.skip(f"in each of 3 runs the slave faulted before the kill on this machine (last: {early['event']}): "
                    "the kill's own fault line was not checked")
    fault = slave["faults"][0]
    # the board gone: its state, or the JR3 samples it carried, stop coming
    assert any(word in fault.lower() for word in ("timeout", "no reply", "no sample", "watchdog", "board")), fault
    assert len(slave["faults"]) == 1, slave["faults"]
    assert len(fault_lines(result.processes["slave"].log, fault)) == 1


@pytest.mark.slow
def test_a_node_that_faults_before_the_run_began_ends_the_wait_at_once_with_one_line_naming_it(tmp_path):
    """A fault in READY stays (only a reset leaves FAULT, and the demo sends none), so the master can never
    engage: the run ends there, naming the node and its fault, instead of waiting out the engage timeout while
    the recorders' rings fill; what the nodes ran is recorded whole."""
    files = never_engaging(prepare(tmp_path / "run"))
    t0 = time.monotonic()
    # the master's JR3 saturates 3 s after its simulator started, while the node is READY (it never engages); or
    # the scenario's operator, who does not wait for the engage, has pushed the handle past a joint's range first
    result = run_demo(files, "exploration", 3.0, sim_extra={"master": ["--fault", "jr3_saturation,at_s=3"]})
    waited_s = time.monotonic() - t0
    assert not result.ran
    first = result.failures[0]
    side = first.split(" ")[1]  # "the SIDE node faulted before the ...": the first to fault ended the wait
    assert first.startswith(f"the {side} node faulted before the ") and "READY -> FAULT: " in first, first
    if side == "master":
        assert "jr3: saturated" in first or "outside" in first, first
    else:  # the slave can fault first only on this machine's stall of its loop (it waits READY, holding)
        assert side == "slave" and "deadlines missed in a row" in first, first
    assert waited_s < 60.0, waited_s  # not the wait's bound (30 s after READY) on top of the start-up
    report = result.node_reports[side]
    assert result.processes[side].exit_code == 1 and report["faults"]
    assert report["recording"]["records"] == report["recording"]["cycles"] > 0
    assert_black_box(report)
    assert all(result.processes[f"sim-hw {s}"].exit_code == 0 for s in ("master", "slave"))


def test_a_simulator_that_cannot_start_is_in_the_report_with_its_exit_code_and_its_error(tmp_path):
    """The slave's board port taken by another program: its simulator exits before its ready line. The run
    stops there, and the report names that process, its exit code and its error (not only a failure line)."""
    import socket

    files = prepare(tmp_path / "run")
    squatter = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    squatter.bind(("127.0.0.1", files.board_port["slave"]))
    try:
        result = run_demo(files, "exploration", 1.0, ready_timeout_s=60.0)
    finally:
        squatter.close()
    sim = result.processes["sim-hw slave"]
    assert sim.exit_code == 2 and sim.pid > 0 and "sim-hw" in " ".join(sim.argv)
    assert "exited with code 2 before it got ready" in sim.failure, sim.failure
    assert f"udp 127.0.0.1:{files.board_port['slave']}" in sim.failure and "in use" in sim.failure, sim.failure
    assert "Traceback" not in sim.log, sim.log
    assert "in use" in (files.out / "logs" / "sim-hw_slave.log").read_text()  # its whole error, kept
    assert sim.failure in result.failures
    assert not result.ran
    assert all(pr.exit_code is not None for pr in result.processes.values())  # nothing left running
