"""The camera head following a scripted head motion: the vision halves on a virtual clock (HMD tracker
datagrams -> the head orientation -> the camera-head core -> CSP drives over python-can -> the simulated head),
and the same halves in the lockstep simulation of the whole system (the command packet through MasterCore and
the link), with its figures, and `teleop sim look-around`."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from teleop.controllers.link_loss import LossPolicy
from teleop.controllers.messages import CommandMessage
from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.drivers.hmd_config import HmdConfig
from teleop.rt.look_around import CAMERA_START_DEG, ENGAGE_AT_S
from teleop.rt.vision_sides import VisionSides
from teleop.sim_hw.camera_head_metrics import motion_latencies_s
from teleop.sim_hw.head_motion import HeadMotion

from conftest import ROOT

HEAD = CameraHeadConfig(interface="virtual", channel="unused")
HMD = HmdConfig(tracker_host="127.0.0.1")
PERIOD_NS = 1_000_000
_Z3, _Z6, _Q1 = np.zeros(3), np.zeros(6), np.array([1.0, 0.0, 0.0, 0.0])


def _run(motion: str, seconds: float, delay_cycles: int = 1, lost_from_s: float | None = None):
    """The two vision halves joined by the command message (delayed by delay_cycles, none from lost_from_s)."""
    n = int(seconds * 1000)
    vision = VisionSides(HeadMotion(motion), HEAD, HMD, PERIOD_NS, LossPolicy(), n, np.radians(CAMERA_START_DEG))
    in_flight = []
    with vision:
        for k in range(n):
            t_ns = k * PERIOD_NS
            quat_head = vision.master.step(t_ns)
            in_flight.append(CommandMessage(_Z3, _Q1, None, k * 1e-3 >= ENGAGE_AT_S, _Z6, quat_head, _Z6))
            command = in_flight[k - delay_cycles] if k >= delay_cycles else None
            if lost_from_s is not None and k * 1e-3 >= lost_from_s:
                command = None
            vision.slave_cycle(k, t_ns, command)
    return vision.record, vision


def test_latency_of_a_delayed_copy_is_its_delay():
    t = np.arange(3000) * 1e-3
    head = np.radians(40.0) * np.sin(2 * np.pi * 0.5 * t)
    delay = 0.0123
    lat = motion_latencies_s(t, head, np.radians(40.0) * np.sin(2 * np.pi * 0.5 * (t - delay)))
    assert lat.size > 1000
    np.testing.assert_allclose(np.median(lat), delay, atol=2e-4)
    assert np.percentile(lat, 99) < delay + 1e-3


def test_the_camera_head_follows_quick_turns():
    rec, vision = _run("quick-turns", 2.3)  # the 60 deg turn and the 120 deg turn back, and their holds
    s = rec.summary()
    limits = HEAD.limits
    # engage: from its parked pose to the head, at the rate limits, no jump
    assert not rec.following[rec.t_s < ENGAGE_AT_S].any() and rec.following[rec.t_s > ENGAGE_AT_S + 0.01].all()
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
    assert vision.master.hmd.counters["poses"] == pytest.approx(2.3 * HMD.rate_hz, abs=2)
    assert vision.slave.drives.counters["bad_length"] == 0


def test_a_slow_scan_is_followed_within_a_degree_and_a_few_milliseconds():
    rec, _ = _run("look-around", 2.5)
    s = rec.summary()
    following = rec.following & (rec.t_s > 0.6)  # after the engage's catch-up
    assert np.sqrt(np.nanmean(rec.error_deg[following] ** 2)) < 1.0
    assert s["camera_head_latency_ms_p50"] < 15.0 and s["camera_head_latency_ms_p99"] < 40.0


def test_the_run_is_repeatable_and_delay_adds_latency():
    a, _ = _run("look-around", 1.2)
    b, _ = _run("look-around", 1.2)
    np.testing.assert_array_equal(a.camera_rad, b.camera_rad)
    np.testing.assert_array_equal(a.target_rad, b.target_rad)
    c, _ = _run("look-around", 1.2, delay_cycles=21)
    assert c.summary()["camera_head_latency_ms_p50"] > a.summary()["camera_head_latency_ms_p50"] + 15.0


def test_a_lost_link_brings_the_camera_head_to_rest():
    rec, vision = _run("look-around", 1.8, lost_from_s=1.0)
    k0 = 1000
    assert rec.following[k0 - 1] and np.any(np.abs(rec.target_velocity_rad_s[k0 - 1]) > 0.1)
    stop = k0 + vision.slave.freshness.stop_cycles + 1  # LOST after stop_after_ms: the command is dropped
    assert not rec.following[stop:].any()
    v = rec.target_velocity_rad_s
    assert np.all(np.abs(np.diff(v[k0 - 1:], axis=0)) <= np.radians(HEAD.limits.acceleration_deg_s2) * 1e-3 * (1 + 1e-9))
    assert np.all(v[stop + 300:] == 0.0)  # at rest, decelerated at the limit


def test_the_whole_lockstep_carries_the_head_through_the_cores_and_the_link():
    from teleop.rt.config import DEFAULT_MASTER_CONFIG, DEFAULT_SLAVE_CONFIG, load_master_config, load_slave_config
    from teleop.rt.look_around import build_look_around
    from teleop.sim_hw.sim_config import SimConfig

    master, slave = load_master_config(DEFAULT_MASTER_CONFIG), load_slave_config(DEFAULT_SLAVE_CONFIG)
    n = 700
    simulation, vision = build_look_around(master, slave, SimConfig(), HeadMotion("quick-turns"), HEAD, HMD, 0.7, n)
    with vision:
        record = simulation.run(n)
    assert simulation.faults() == [] and simulation.link_ms.lost == 0
    rec = vision.record
    # the same chain as the halves alone, now through MasterCore's command packets: the same cameras, bit for bit
    alone, _ = _run("quick-turns", 0.7)
    np.testing.assert_array_equal(rec.camera_rad, alone.camera_rad)
    assert rec.following[rec.t_s > ENGAGE_AT_S + 0.01].all()
    assert np.degrees(rec.camera_rad[-1, 0]) > 45.0  # turning with the head (60 deg from 0.5 s to 0.75 s)
    p = record.slave_p_tool_m
    assert np.max(np.linalg.norm(p - p[0], axis=1)) < 1e-3  # the arm held still meanwhile


def _teleop(*args):
    return subprocess.run([sys.executable, "-m", "teleop.rt.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=120)


def test_cli_look_around_prints_one_json_object(tmp_path):
    r = _teleop("sim", "look-around", "--duration", "0.5", "--json", "--out", str(tmp_path / "run"))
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
