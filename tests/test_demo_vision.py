"""`teleop demo --with-vision` as a user runs it: sim-hw master plays the operator's HMD tracker, the master node
sends the head orientation, the slave node drives the simulated camera head on the cross-process CAN stand-in, the
two test-source camera streams run slave -> master; the report has the camera head's figures, the video's per
stream and the head-motion-to-photon latency. Loose bounds only: the real-time demo on a shared 2-core machine
(README, "The real-time demo"), where the video, at normal scheduling below the four 1 kHz loops, is starved."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from tests.hil_rigs import ROOT, never_began

DURATION_S = 6.0
RUNS = 2  # a second run only when the first lacks the figures (a node faulted early, the video starved)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _demo(out, *extra, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "teleop.rt.cli", "demo", "--with-vision",
                           "--head-motion", "quick-turns", "--duration", str(DURATION_S), "--out", str(out), "--json",
                           *extra], capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)


def _one_run(out) -> bool:
    """One run into `out`, checked whole; whether it had the figures to check the following and the latency."""
    proc = _demo(out)
    assert proc.returncode in (0, 1), proc.stdout[-3000:] + proc.stderr[-3000:]
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    assert len(lines) == 1  # exactly one JSON object
    report = json.loads(lines[0])
    procs = report["processes"]
    for name in ("sim-hw master", "sim-hw slave", "video sender", "video receiver"):
        assert procs[name] == 0, (name, report["failures"])  # the devices and the video always stop cleanly
    # a node ends 0, or 1 after a fault it names (the demo on 2 cores: README, "The real-time demo"); the head
    # tracker is never one of the master's faults (its silence or bad datagrams are counters)
    for side in ("master", "slave"):
        assert procs[side] in (0, 1), (side, report["failures"])
        if procs[side]:
            line = next(f for f in report["failures"] if f.startswith(f"{side} node exited with code 1"))
            assert "FAULT" in line, line
            if side == "master":
                assert "hmd" not in line and "head" not in line.split("FAULT", 1)[1], line
    for name in ("hardware_master.toml", "hardware_slave.toml", "video.toml"):
        assert (out / "config" / name).is_file()
    if never_began(report["failures"]):  # no figures
        assert 1 in (report["processes"]["master"], report["processes"]["slave"]) and report["metrics"] == {}, report["failures"]
        return False
    hmd = report["trackers"]["hmd"]
    assert hmd["samples"] > 0.5 * 90 * DURATION_S and hmd["dropped_total"] == 0, hmd
    # the video: every stream's frames came, with a finite, positive latency
    assert set(report["video"]) == {"left", "right"}
    for name, v in report["video"].items():
        assert v["frames_sent"] > 0 and 0 <= v["frames_lost"] <= v["frames_sent"], (name, v)
        if v["frames"]:
            assert v["fps"] > 0 and 0 < v["latency_ms_p50"] <= v["latency_ms_p99"], (name, v)
    ch, photon = report["camera_head"], report["head_to_photon"]
    assert set(ch) >= {"latency_ms_p50", "latency_ms_p99", "error_deg_p50", "error_deg_p99", "fault"}
    assert set(photon) >= {"latency_ms_p50", "latency_ms_p99", "samples", "head_to_camera_ms_p50", "frame_wait_ms_p50",
                           "video_ms_p50", "clock_offset_change_us"}
    # after a fault of the slave's arm the camera head, a core of its own beside the arm's, goes on following (its
    # own fault would be named in `fault`); a master that faulted stopped sending the head, and a run without a
    # node fault must have every figure
    if procs["master"] or (procs["slave"] and ch["fault"] is not None):
        return False
    if procs["slave"] and (photon["samples"] == 0 or not all(v["frames"] for v in report["video"].values())):
        return False  # the arm's fault came early (its black box and stop starve the video)
    assert ch["fault"] is None and photon["samples"] > 0, (ch, photon)
    assert all(v["frames"] > 0 for v in report["video"].values()), report["video"]
    # the cameras followed: mostly at the holds between the turns, within a few degrees of the head
    assert _finite(ch["error_deg_p50"]) and ch["error_deg_p50"] < 3.0, ch
    assert _finite(ch["latency_ms_p50"]) and 0 < ch["latency_ms_p50"] <= ch["latency_ms_p99"] < 500.0, ch
    # head motion to photon: finite, positive, and no less than either of its parts (each part >= 0)
    assert 0 < photon["latency_ms_p50"] <= photon["latency_ms_p99"], photon
    assert 0 < photon["head_to_camera_ms_p50"] <= photon["latency_ms_p50"], photon
    assert 0 <= photon["frame_wait_ms_p50"] < 1000.0 / 15 + 1e-6, photon  # the demo's 15 fps
    assert 0 < photon["video_ms_p50"] <= photon["latency_ms_p50"], photon
    text = (out / "report.txt").read_text()
    assert "camera head:" in text and "head motion to photon:" in text and "video left:" in text
    # the latency's error bound: the video's times are CLOCK_REALTIME, the nodes' CLOCK_MONOTONIC
    assert _finite(photon["clock_offset_change_us"]), photon
    if abs(photon["clock_offset_change_us"]) >= 1000.0:  # this machine's realtime clock stepped during the run
        pytest.skip(f"CLOCK_REALTIME moved {photon['clock_offset_change_us']:.0f} us against CLOCK_MONOTONIC during "
                    "the run on this machine: every figure was checked but the offset's 1 ms bound")
    return True


@pytest.mark.slow
def test_the_demo_with_vision_reports_the_camera_head_the_video_and_the_head_motion_to_photon_latency(tmp_path):
    # every run is checked whole; the figures on a run the nodes got through (on 2 cores the four 1 kHz processes
    # overload the machine at times, more so beside other work): when none did, they could not be checked, which
    # the skip says
    for k in range(RUNS):
        if _one_run(tmp_path / f"demo{k}"):
            return
    pytest.skip(f"in each of {RUNS} runs a node faulted before the figures were there: they were not checked")


def test_with_vision_without_gstreamers_elements_is_a_usage_error_naming_what_to_install(tmp_path):
    env = {**os.environ, "GST_PLUGIN_SYSTEM_PATH_1_0": str(tmp_path / "no-plugins"), "GST_PLUGIN_PATH_1_0": "",
           "GST_REGISTRY_1_0": str(tmp_path / "registry.bin")}
    proc = _demo(tmp_path / "demo", env=env, timeout=120)
    assert proc.returncode == 2, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "--with-vision" in proc.stderr and "apt-get install" in proc.stderr and "gstreamer1.0-" in proc.stderr
    assert not (tmp_path / "demo").exists()  # refused before anything was started or written


def test_a_head_motion_that_is_not_a_script_is_a_usage_error(tmp_path):
    proc = _demo(tmp_path / "demo", "--head-motion", "nodding", timeout=60)
    assert proc.returncode == 2 and "--head-motion" in proc.stderr and "quick-turns" in proc.stderr


def test_head_motion_without_the_vision_system_is_a_usage_error(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "teleop.rt.cli", "demo", "--head-motion", "quick-turns", "--out",
                           str(tmp_path / "demo")], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 2 and "--head-motion quick-turns: allowed only with --with-vision" in proc.stderr
    assert not (tmp_path / "demo").exists()
