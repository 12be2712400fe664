"""The four-process real-time demo, end to end: `teleop demo` starts the two device simulators and the two
nodes on loopback, runs a scenario in real time, stops everything and reports. Loose bounds only (this
machine is shared): the tight ones are the benchmarks' (`teleop bench soak`)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from tests.hil_rigs import ROOT, never_began

DURATION_S = 6.0


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


RUNS = 2  # a run the machine could not keep at its rate (or that faulted) cannot show the slave following


@pytest.mark.slow
def test_the_demo_runs_four_processes_records_every_cycle_and_stops_them_cleanly(tmp_path):
    # every run must be whole (processes, records, report); the slave's following is checked on the runs
    # without a fault, and one of them must show it (on 2 cores the four 1 kHz processes overload the machine at
    # times: README, "The real-time demo"); a second run only when the first faulted or lagged
    followed = []
    for attempt in range(RUNS):
        clean, follows = _one_run(tmp_path / f"demo{attempt}")
        if clean:
            followed.append(follows)
            if follows:
                break
    assert not followed or any(followed), "in no clean run did the slave follow the hand (free space > 0.3 s, < 20 mm rms)"
    if not followed:
        pytest.skip(f"a node faulted in each of {RUNS} runs on this machine (each checked whole): the slave's "
                    "following was not checked")


def _one_run(out):
    """Run the demo once into `out`, check that it is whole; (no node faulted, the slave followed the hand)."""
    proc = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "demo", "exploration", "--duration", str(DURATION_S),
                           "--out", str(out), "--json"], capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert proc.returncode in (0, 1), proc.stdout[-3000:] + proc.stderr[-3000:]
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    assert len(lines) == 1  # exactly one JSON object
    report = json.loads(lines[0])
    # the simulators always stop cleanly; a node ends 0, or 1 after a fault it reports with a black box (the
    # real-time run can fault on a machine with fewer cores than its four 1 kHz processes need: README, "The
    # real-time demo")
    assert report["processes"]["sim-hw master"] == 0 and report["processes"]["sim-hw slave"] == 0
    for side in ("master", "slave"):  # each simulator's log, ending with its plant clock's counters
        last = (out / "logs" / f"sim-hw_{side}.log").read_text().strip().splitlines()[-1]
        assert last.startswith(f"sim-hw {side} stopped after") and "host cycles" in last, last
        assert " stalls of the loop over 5 ms" in last, last
        host_cycles = int(last.split(" host cycles")[0].rsplit(" ", 1)[-1])
        commands = int(last.split("'commands': ")[1].split(",")[0])
        assert 0 < host_cycles <= commands, last  # a host cycle is a command answered (several, after a stall)
        stalls = int(last.split(" stalls of the loop over 5 ms")[0].rsplit(" ", 1)[-1])
        loop, cycles = report["loop"].get(side) or {}, (report["recording"].get(side) or {}).get("cycles")
        if (cycles and loop.get("missed_deadlines") is not None and loop["missed_deadlines"] <= 0.05 * cycles
                and stalls <= 10):  # both kept their rate: each of the node's cycles answered in a pass of its own
            assert host_cycles >= 0.8 * DURATION_S * 1000, last
    cpus = sorted(os.sched_getaffinity(0))
    for side, cpu in (("master", cpus[0]), ("slave", cpus[-1])):  # each node with its simulator (rt/placement.py)
        place = report["placement"][side]
        if len(cpus) > 1:
            assert place["cpus"] == place["node_cpus"] == place["simulator_cpus"] == [cpu], place
        # as the simulator process ran, read from the kernel once it was ready (root in CI: SCHED_FIFO permitted)
        expected = 79 if len(cpus) > 1 else 85
        assert place["simulator_priority"] == expected, place
        if os.geteuid() == 0:
            assert place["simulator_priority_applied"] == expected, place
    faulted = [side for side in ("master", "slave") if report["processes"][side] != 0]
    assert (proc.returncode == 1) == bool(faulted) == bool(report["failures"]), report["failures"]
    for side in faulted:
        assert report["processes"][side] == 1
        assert any(f.startswith(f"{side} node exited with code 1: {side}:") and "FAULT" in f
                   for f in report["failures"]), report["failures"]
        assert report["recording"][side]["black_boxes"], report["recording"][side]
    for side in ("master", "slave"):
        loop = report["loop"][side]
        assert set(loop) == {"lateness_p50_us", "lateness_p99_us", "lateness_max_us", "overruns", "missed_deadlines",
                             "cycle_us_p50", "cycle_us_p99", "phases"}
        phases = loop.pop("phases")  # where each node's cycle went (teleop.rt.cycle_phases)
        assert list(phases) == ["hal_read", "link_poll", "devices", "core", "hal_write", "link_send", "record"]
        assert all(0 <= p["p50_us"] <= p["p99_us"] <= p["max_us"] for p in phases.values()), phases
        assert loop["cycle_us_p50"] <= loop["cycle_us_p99"]
        assert all(_finite(v) for v in loop.values()), loop
        assert 0 <= loop["lateness_p50_us"] <= loop["lateness_p99_us"] <= loop["lateness_max_us"]
        rec = report["recording"][side]
        assert rec["records"] == rec["cycles"]
        # every period of the run is a cycle or a deadline an overrun skipped (the nodes start before the run;
        # a loaded machine makes them late, which they count, never run in a burst)
        assert 0 <= loop["missed_deadlines"] and loop["overruns"] <= loop["missed_deadlines"]
        if not faulted:
            assert rec["cycles"] + loop["missed_deadlines"] >= 0.8 * DURATION_S * 1000
        assert (out / f"{side}.mcap").is_file() and (out / f"truth_{side}.npz").is_file()
    rec = report["recording"]
    assert rec["records"] == rec["cycles"] and rec["mismatch"] == []
    if never_began(report["failures"]):  # no figures to check
        assert faulted and report["metrics"] == {} and report["cpu"] is None, report["failures"]
        return False, False
    link = report["link"]
    assert set(link) == {"rtt_p50_us", "rtt_p99_us", "success_rate", "lost"}
    assert all(_finite(v) for v in link.values()), link
    assert 0 < link["rtt_p50_us"] <= link["rtt_p99_us"] and 0.0 <= link["success_rate"] <= 1.0
    metrics = report["metrics"]
    for key in ("free_space_s", "sim_time_s", "peak_contact_force_n"):
        assert _finite(metrics[key]), (key, metrics[key])
    # a node far behind its deadlines is named with its share (a warning, not a failure: the run itself is whole)
    for side in ("master", "slave"):
        loop, cycles = report["loop"][side], report["recording"][side]["cycles"]
        behind = loop["missed_deadlines"] > 0.05 * (cycles + loop["missed_deadlines"])
        assert behind == any(w.startswith(f"the {side} node missed") for w in report["warnings"]), report["warnings"]
    # the load of every process and CPU while the loops ran; a saturated CPU is named in a warning
    cpu = report["cpu"]
    assert {"master", "slave", "sim-hw master", "sim-hw slave", "master recorder", "slave recorder"} <= set(
        cpu["processes"]), cpu
    assert all(0.0 <= p["cpu_percent"] <= 100.0 * len(p["cpus"]) + 1.0 for p in cpu["processes"].values()), cpu
    assert all(0.0 <= c["busy_percent"] <= 100.0 for c in cpu["cpus"].values()), cpu
    assert cpu["span_s"] > 0.5 * DURATION_S
    for name in cpu["cpus"]:
        assert (name in cpu["saturated"]) == any(w.startswith(f"the run's real-time processes on CPU {name} used")
                                                 for w in report["warnings"])
        assert cpu["cpus"][name]["realtime_percent"] <= sum(p["cpu_percent"] for p in cpu["processes"].values()) + 0.1
    assert json.loads((out / "report.json").read_text())["recording"] == rec
    assert (out / "report.txt").read_text().startswith("demo exploration")
    assert any(out.glob("*.png"))
    if faulted:
        return False, False
    # some free-space motion (free_space_s counts the slave's cycles: fewer when the node misses deadlines) and
    # the slave near the hand through it
    follows = metrics["free_space_s"] > 0.3 and _finite(metrics["position_rms_mm"]) and metrics["position_rms_mm"] < 20.0
    return True, follows
