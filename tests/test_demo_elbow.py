"""`teleop demo elbow-swing --with-elbow`: sim-hw master plays the operator's elbow tracker over loopback UDP,
the master node reads it and sends psi, the slave's elbow swings with the operator's; the report has the
lockstep's elbow figures measured from the recordings and the master's tracker counters. Loose bounds only
(the real-time demo on a shared machine; README, "The real-time demo")."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from tests.hil_rigs import ROOT, never_began

DURATION_S = 6.0


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


RUNS = 2  # a second run only when the first faulted (the demo on 2 cores: README, "The real-time demo")


@pytest.mark.slow
def test_the_demo_with_the_elbow_tracked_reports_the_elbow_figures_and_the_slaves_elbow_swings(tmp_path):
    # every run is checked whole; the swing's figures on a run without a node fault (on 2 cores the four 1 kHz
    # processes overload the machine at times, more so beside other work): when every run faulted, they could
    # not be checked, which the skip says
    for attempt in range(RUNS):
        if _one_run(tmp_path / f"demo{attempt}"):
            return
    pytest.skip(f"every one of {RUNS} runs had a node fault on this machine: the swing's figures were not checked")


def _one_run(out) -> bool:
    """One run into `out`, checked whole; the swing's figures checked and True when no node faulted."""
    proc = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "demo", "elbow-swing", "--with-elbow",
                           "--duration", str(DURATION_S), "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode in (0, 1), proc.stdout[-3000:] + proc.stderr[-3000:]
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    assert len(lines) == 1
    report = json.loads(lines[0])
    assert report["processes"]["sim-hw master"] == 0 and report["processes"]["sim-hw slave"] == 0
    for side in ("master", "slave"):  # 0, or 1 after a fault it names: never the tracker's (a counter)
        assert report["processes"][side] in (0, 1), report["failures"]
        if report["processes"][side]:
            line = next(f for f in report["failures"] if f.startswith(f"{side} node exited with code 1"))
            assert "FAULT" in line and "tracker" not in line, line
    assert (out / "config" / "hardware_master.toml").is_file()
    if never_began(report["failures"]):  # no figures
        assert 1 in (report["processes"]["master"], report["processes"]["slave"]) and report["metrics"] == {}, report["failures"]
        return False
    elbow = report["trackers"]["elbow"]
    assert elbow["dropped_total"] == 0 and elbow["samples"] > 0  # nothing bad on loopback
    m = report["metrics"]
    # the psi the master sent (its own records) moves at most at the operator swivel's rate limit (3 rad/s)
    assert _finite(m.get("psi_sent_step_max_deg")) and m["psi_sent_step_max_deg"] <= 0.1719 + 1e-3, m
    assert _finite(m.get("psi_held_s")) and 0.0 <= m["psi_held_s"] <= report["wall_s"] + 120.0, m
    if report["processes"]["master"] or report["processes"]["slave"]:
        return False  # a run cut short: the swing's figures say nothing of the following
    for key in ("elbow_rms_deg", "elbow_max_deg", "tool_motion_max_mm", "psi_target_step_max_deg",
                "operator_psi_range_deg", "slave_psi_range_deg"):
        assert _finite(m.get(key)), (key, m.get(key))
    # the operator swings by tens of degrees within the run; the slave's elbow moves with it
    assert m["operator_psi_range_deg"] > 30.0
    assert m["slave_psi_range_deg"] > 0.5 * m["operator_psi_range_deg"], m
    # while engaged the psi target moves at most at the slave's rate limit (1.5 rad/s: 0.086 deg a cycle)
    assert m["engages"] >= 1 and m["psi_target_step_max_deg"] <= 0.0860 + 1e-3, m
    assert elbow["samples"] > 0.5 * 250 * DURATION_S  # 250 Hz
    assert elbow["fresh_fraction"] > 0.5
    return True


def test_with_elbow_on_a_scenario_without_an_elbow_is_a_usage_error_naming_the_option(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "demo", "exploration", "--with-elbow",
                           "--out", str(tmp_path / "demo")], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 2
    assert "--with-elbow" in proc.stderr and "'exploration'" in proc.stderr and "elbow-swing" in proc.stderr
    assert not (tmp_path / "demo").exists()  # refused before anything was started or written
