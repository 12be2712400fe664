"""The camera head following a scripted head motion in the lockstep simulation (HMD tracker datagrams ->
command packets -> the camera-head core -> CSP drives over python-can -> the simulated head), its figures,
and `teleop sim look-around`."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.drivers.hmd_config import HmdConfig
from teleop.rt.look_around import CAMERA_START_DEG, ENGAGE_AT_S, LookAround
from teleop.sim_hw.camera_head_metrics import motion_latencies_s
from teleop.sim_hw.head_motion import HeadMotion

from conftest import ROOT

HEAD = CameraHeadConfig(interface="virtual", channel="unused")
HMD = HmdConfig(tracker_host="127.0.0.1")


def _run(motion: str, seconds: float, **kw):
    with LookAround(HeadMotion(motion), HEAD, HMD, **kw) as look:
        return look.run(int(seconds * 1000)), look


def test_latency_of_a_delayed_copy_is_its_delay():
    t = np.arange(3000) * 1e-3
    head = np.radians(40.0) * np.sin(2 * np.pi * 0.5 * t)
    delay = 0.0123
    lat = motion_latencies_s(t, head, np.radians(40.0) * np.sin(2 * np.pi * 0.5 * (t - delay)))
    assert lat.size > 1000
    np.testing.assert_allclose(np.median(lat), delay, atol=2e-4)
    assert np.percentile(lat, 99) < delay + 1e-3


def test_the_camera_head_follows_quick_turns():
    rec, look = _run("quick-turns", 2.3)  # the 60 deg turn and the 120 deg turn back, and their holds
    s = rec.summary()
    limits = HEAD.limits
    # engage: from its parked pose to the head, at the rate limits, no jump
    assert not rec.following[rec.t_s < ENGAGE_AT_S - 0.002].any() and rec.following[rec.t_s > ENGAGE_AT_S + 0.01].all()
    np.testing.assert_allclose(np.degrees(rec.camera_rad[5]), CAMERA_START_DEG, atol=1.0)
    assert s["camera_head_target_velocity_max_deg_s"][0] == pytest.approx(limits.velocity_deg_s[0], rel=1e-6)
    for i in range(3):
        assert s["camera_head_target_velocity_max_deg_s"][i] <= limits.velocity_deg_s[i] * (1 + 1e-9)
        assert s["camera_head_target_acceleration_max_deg_s2"][i] <= limits.acceleration_deg_s2[i] * (1 + 1e-6)
    # where the head holds still the cameras look where it looks
    hold = (rec.t_s > 1.2) & (rec.t_s < 1.45)
    assert np.all(rec.error_deg[hold] < 0.3)
    np.testing.assert_allclose(np.degrees(rec.camera_rad[hold, 0]), 60.0, atol=0.3)
    # the turn of 120 deg at up to 900 deg/s is faster than the head's 600 deg/s: that is where the error peaks
    assert 10.0 < s["camera_head_error_deg_max"] < 60.0
    assert 0.5 < s["camera_head_latency_ms_p50"] < 40.0
    assert s["camera_head_latency_ms_p50"] <= s["camera_head_latency_ms_p99"] < 300.0
    assert look.hmd.counters["poses"] == pytest.approx(2.3 * HMD.rate_hz, abs=2)
    assert look.drives.counters["bad_length"] == 0 and look.link.lost == 0


def test_a_slow_scan_is_followed_within_a_degree_and_a_few_milliseconds():
    rec, _ = _run("look-around", 2.5)
    s = rec.summary()
    following = rec.following & (rec.t_s > 0.6)  # after the engage's catch-up
    assert np.sqrt(np.nanmean(rec.error_deg[following] ** 2)) < 1.0
    assert s["camera_head_latency_ms_p50"] < 15.0 and s["camera_head_latency_ms_p99"] < 40.0


def test_the_run_is_repeatable_and_link_delay_adds_latency():
    a, _ = _run("look-around", 1.2, delay_cycles=1)
    b, _ = _run("look-around", 1.2, delay_cycles=1)
    np.testing.assert_array_equal(a.camera_rad, b.camera_rad)
    np.testing.assert_array_equal(a.target_rad, b.target_rad)
    c, _ = _run("look-around", 1.2, delay_cycles=21)
    assert c.summary()["camera_head_latency_ms_p50"] > a.summary()["camera_head_latency_ms_p50"] + 15.0


def test_a_lost_link_brings_the_camera_head_to_rest():
    with LookAround(HeadMotion("look-around"), HEAD, HMD) as look:
        first = look.run(1000)
        assert first.following[-1] and np.any(np.abs(first.target_velocity_rad_s[-1]) > 0.1)
        look.link.loss_probability = 1.0 - 1e-12  # the link goes dead
        rec = look.run(800)
    assert look.link.lost >= 799
    stop = look.freshness.stop_cycles + 1  # LOST after stop_after_ms: the command is dropped
    assert not rec.following[stop:].any()
    v = rec.target_velocity_rad_s
    assert np.all(np.abs(np.diff(v, axis=0)) <= np.radians(HEAD.limits.acceleration_deg_s2) * 1e-3 * (1 + 1e-9))
    assert np.all(v[stop + 300:] == 0.0)  # at rest, decelerated at the limit


def _teleop(*args):
    return subprocess.run([sys.executable, "-m", "teleop.rt.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=120)


def test_cli_look_around_prints_one_json_object(tmp_path):
    r = _teleop("sim", "look-around", "--duration", "0.8", "--json", "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    for key in ("camera_head_error_deg_rms", "camera_head_latency_ms_p50", "camera_head_latency_ms_p99"):
        assert isinstance(report[key], float) and math.isfinite(report[key])
    assert report["faults"] == [] and (tmp_path / "run" / "report.json").exists()
    assert (tmp_path / "run" / "camera_head.png").exists()


def test_cli_look_around_refuses_a_bad_head_motion(tmp_path, capsys):
    from teleop.rt.cli import main

    (tmp_path / "bad.csv").write_text("0.0,1,0,0\n")
    assert main(["sim", "look-around", "--head-motion", str(tmp_path / "bad.csv"), "--out", str(tmp_path)]) == 2
    assert "row 1: 4 columns" in capsys.readouterr().err
    assert main(["sim", "look-around", "--head-motion", str(tmp_path / "none.csv"), "--out", str(tmp_path)]) == 2
    assert "none.csv" in capsys.readouterr().err
    assert main(["sim", "look-around", "--duration", "-1", "--out", str(tmp_path)]) == 2
    assert "--duration = -1.0" in capsys.readouterr().err
