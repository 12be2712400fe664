"""`teleop bench cycle`: both nodes against the device simulators as processes. Timings are not asserted (a
benchmark on a shared machine); what is: the JSON's keys, each node's phases ordered and adding up to no more
than its cycle, records == cycles, and with --isolate the node's loop on the last CPU alone."""

import json
import os
import subprocess
import sys

import pytest

from teleop.errors import ConfigError
from teleop.rt import bench_cycle
from teleop.rt.cycle_phases import PHASES
from teleop.rt.node_config import load_node_setup

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_placements_paired_by_default_isolated_or_shared_on_request(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    assert bench_cycle.placement(None) == {"master": (0,), "slave": (3,)}  # paired: each node with its simulator
    assert bench_cycle.placement(None, shared=True) is None
    assert bench_cycle.placement_mode(bench_cycle.placement(None)) == "paired"
    assert bench_cycle.placement_mode(bench_cycle.placement("slave")) == "isolated"
    assert bench_cycle.placement_mode(None) == "shared"
    with pytest.raises(ConfigError, match="--isolate slave and --shared: allowed one of them"):
        bench_cycle.placement("slave", shared=True)
    assert bench_cycle.placement("slave") == {"slave": (3,), "master": (0, 1, 2), "rest": (0, 1, 2)}
    assert bench_cycle.placement("master") == {"master": (3,), "slave": (0, 1, 2), "rest": (0, 1, 2)}
    with pytest.raises(ConfigError, match="--isolate = 'camera': allowed master or slave"):
        bench_cycle.placement("camera")
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {5})
    with pytest.raises(ConfigError, match="needs at least 2 CPUs"):
        bench_cycle.placement("master")
    assert bench_cycle.placement(None) is None  # paired on one CPU: everything shares it


def test_the_pair_files_pin_each_node_where_the_placement_says(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    files = bench_cycle.write_pair(tmp_path, 1.0, bench_cycle.placement("master"))
    assert load_node_setup(files["master"][0]).realtime.cpus == (1,)
    assert load_node_setup(files["slave"][0]).realtime.cpus == (0,)
    (tmp_path / "shared").mkdir()
    shared = bench_cycle.write_pair(tmp_path / "shared", 1.0, bench_cycle.placement(None, shared=True))
    assert load_node_setup(shared["slave"][0]).realtime.cpus == ()


@pytest.mark.slow
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="--isolate needs 2 CPUs")
def test_bench_cycle_reports_each_nodes_cycle_and_phases_with_the_slave_isolated():
    p = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "bench", "cycle", "--seconds", "2", "--isolate",
                        "slave", "--json"], capture_output=True, text=True, cwd=ROOT, timeout=400)
    assert p.returncode in (0, 1), p.stderr[-3000:]  # 1: over budget on a shared machine, which is reported
    r = json.loads(p.stdout)
    last = max(os.sched_getaffinity(0))
    assert r["placement"]["slave"] == [last] and last not in r["placement"]["rest"]
    if r["slave_realtime"]["fifo_priority"] is not None:  # the privilege to pin and run real-time (root in CI)
        assert r["slave_realtime"]["cpus"] == [last]
    for side in ("master", "slave"):
        assert r[f"{side}_records"] == r[f"{side}_cycles"] > 1000
        phases = r[f"{side}_phases_us"]
        assert list(phases) == list(PHASES)
        assert all(0 <= ph["p50_us"] <= ph["p99_us"] <= ph["max_us"] for ph in phases.values())
        assert sum(ph["p50_us"] for ph in phases.values()) <= r[f"{side}_cycle_us_max"]
        assert 0 < r[f"{side}_cycle_us_p50"] <= r[f"{side}_cycle_us_p99"]
    assert r["within_budget"] == all(r[f"{s}_cycle_us_p99"] <= 400 for s in ("master", "slave"))
    # each process's load while both loops ran: the isolated slave alone on its CPU
    cpu = r["cpu"]
    assert {"master", "slave", "sim-hw master", "sim-hw slave", "master recorder", "slave recorder"} <= set(
        cpu["processes"]), cpu
    assert cpu["cpus"][str(last)]["processes"] == ["slave"]
    assert all(0.0 <= c["busy_percent"] <= 100.0 for c in cpu["cpus"].values()), cpu
    assert r["warnings"] == [w for w in r["warnings"] if w.startswith("the run's real-time processes on CPU ")]
    assert len(r["warnings"]) == len(cpu["saturated"])
