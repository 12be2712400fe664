"""Where a one-machine run puts its processes: each node with its simulator on a CPU, the simulator just below."""

import os
import subprocess
import sys

import pytest

from teleop.rt import placement


def test_the_master_pairs_with_the_first_cpu_the_slave_with_the_last(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {4, 2, 7})
    assert placement.paired_cpus() == {"master": (2,), "slave": (7,)}
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {3})
    assert placement.paired_cpus() is None


@pytest.mark.parametrize("node, simulator", [(80, 79), (2, 1), (1, 1), (0, 0)])
def test_a_paired_simulator_runs_one_priority_below_its_node(node, simulator):
    assert placement.simulator_priority(node) == simulator


@pytest.mark.parametrize("node, simulator", [(80, 85), (97, 99), (0, 0)])
def test_an_unpaired_simulator_runs_above_the_nodes(node, simulator):
    assert placement.simulator_priority(node, paired=False) == simulator


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs 2 CPUs")
def test_a_process_started_inside_inherits_the_affinity_and_this_one_gets_its_own_back():
    before = os.sched_getaffinity(0)
    cpu = max(before)
    with placement.inherited_affinity({cpu}):
        child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(5)"])
    try:
        assert os.sched_getaffinity(child.pid) == {cpu}
        assert os.sched_getaffinity(0) == before
    finally:
        child.kill()
        child.wait()
    with placement.inherited_affinity(None):  # None: left as it is
        assert os.sched_getaffinity(0) == before
    with pytest.raises(RuntimeError), placement.inherited_affinity({cpu}):
        raise RuntimeError("restored on the way out too")
    assert os.sched_getaffinity(0) == before
