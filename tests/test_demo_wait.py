"""How `teleop demo` waits for its nodes' states (teleop.rt.demo_run._wait_log), on the nodes' log files: a node's
word ends the wait (True); a node that faulted, a process that ended or the wait's bound end it with one failure
line naming why; a word logged in the same pass as a fault or an end is still the run's beginning."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest

from teleop.rt import demo_run
from teleop.rt.demo_run import DemoResult, _NodeChild, _wait_log


class _Proc:
    def __init__(self, code=None):
        self.code = code

    def poll(self):
        return self.code


def _node(tmp_path, side: str, lines=(), code=None) -> _NodeChild:
    node = _NodeChild.__new__(_NodeChild)  # the real log reading, without starting a process
    node.name, node.proc = side, _Proc(code)
    node.log_path = tmp_path / f"{side}.log"
    node.log_path.write_text("".join(f"teleop {side}: {line}\n" for line in lines))
    return node


def _nodes(tmp_path, master=(), slave=(), master_code=None):
    return {"slave": _node(tmp_path, "slave", slave), "master": _node(tmp_path, "master", master, master_code)}


def _result():
    return DemoResult(SimpleNamespace(out=None))


@pytest.fixture(autouse=True)
def _fast_ticks(monkeypatch):
    monkeypatch.setattr(demo_run, "TICK_S", 0.01)


def test_a_logged_word_ends_the_wait(tmp_path):
    result = _result()
    nodes = _nodes(tmp_path, master=["master: CONFIGURED -> READY: amplifiers on", "master: READY -> ENGAGED: engaged"])
    assert _wait_log(result, {}, nodes, "master", "ENGAGED", timeout_s=5.0)
    assert result.failures == []


def test_no_word_within_the_bound_is_one_failure_naming_the_bound_and_the_last_line(tmp_path):
    result = _result()
    nodes = _nodes(tmp_path, master=["master: CONFIGURED -> READY: amplifiers on"])
    t0 = time.monotonic()
    assert not _wait_log(result, {}, nodes, "master", "ENGAGED", timeout_s=0.2, since="of both nodes READY")
    assert 0.2 <= time.monotonic() - t0 < 5.0
    assert result.failures == ["the master node was not ENGAGED within 0.2 s of both nodes READY (last log line: "
                               "teleop master: master: CONFIGURED -> READY: amplifiers on)"]


def test_a_fault_of_either_node_ends_the_wait_at_once_naming_the_node_and_its_fault_line(tmp_path):
    result = _result()
    nodes = _nodes(tmp_path, master=["master: CONFIGURED -> READY: amplifiers on"],
                   slave=["slave: CONFIGURED -> READY: amplifiers on",
                          "slave: READY -> FAULT: jr3: saturated (fz beyond full scale)", "slave: reset refused"])
    t0 = time.monotonic()
    assert not _wait_log(result, {}, nodes, "master", "ENGAGED", timeout_s=30.0)
    assert time.monotonic() - t0 < 5.0  # not the bound
    assert result.failures == ["the slave node faulted before the master was ENGAGED: teleop slave: slave: READY -> "
                               "FAULT: jr3: saturated (fz beyond full scale)"]


def test_a_word_logged_beside_a_fault_is_the_runs_beginning(tmp_path):
    result = _result()
    nodes = _nodes(tmp_path, master=["master: READY -> ENGAGED: engaged", "master: ENGAGED -> FAULT: jr3: saturated"])
    assert _wait_log(result, {}, nodes, "master", "ENGAGED", timeout_s=5.0)
    assert result.failures == []


def test_a_process_that_ended_ends_the_wait_naming_it(tmp_path):
    result = _result()
    nodes = _nodes(tmp_path, master=["master: CONFIGURED -> READY: amplifiers on"])
    sims = {"slave": SimpleNamespace(proc=_Proc(-9))}
    assert not _wait_log(result, sims, nodes, "master", "ENGAGED", timeout_s=30.0)
    assert result.failures == ["sim-hw slave ended before the master was ENGAGED with exit code -9"]


def test_a_stop_signal_ends_the_wait_without_a_failure(tmp_path):
    result = _result()
    result.stop_signal = 2
    assert not _wait_log(result, {}, _nodes(tmp_path), "master", "ENGAGED", timeout_s=30.0)
    assert result.failures == []


def test_the_start_up_bound_is_read_when_the_wait_begins(tmp_path, monkeypatch):
    monkeypatch.setattr(demo_run, "ENGAGE_TIMEOUT_S", 0.05)
    result = _result()
    assert not _wait_log(result, {}, _nodes(tmp_path, slave=["slave: hardware active"]), "slave", "READY")
    assert result.failures == ["the slave node was not READY within 0.05 s of its start (last log line: teleop slave: "
                               "slave: hardware active)"]
