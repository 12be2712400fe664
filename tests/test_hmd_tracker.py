"""The HMD tracker: its datagram's round trip, every bad datagram dropped and counted by reason (never raised,
never a head orientation), the newest pose by sequence (wrap-around included), staleness, and the whole path
over a real UDP socket on loopback from the simulated tracker."""

from __future__ import annotations

import math
import socket
import struct
import time
import zlib

import numpy as np
import pytest

from teleop.controllers.camera_head import camera_quaternion
from teleop.drivers import hmd_codec as codec
from teleop.drivers.hardware_config import load_hardware_config
from teleop.drivers.hmd_config import HmdConfig
from teleop.drivers.hmd_tracker import HmdTracker
from teleop.errors import ConfigError
from teleop.schema import build
from teleop.sim_hw.head_motion import HeadMotion
from teleop.sim_hw.hmd_tracker_sim import HmdTrackerSim

from conftest import ROOT

LOOPBACK = "127.0.0.1"
MS = 1_000_000


def _tracker(**kw) -> HmdTracker:
    return HmdTracker(HmdConfig(tracker_host=LOOPBACK, local_port=0, **kw))


@pytest.mark.parametrize("seed", range(3))
def test_head_pose_round_trip(seed):
    rng = np.random.default_rng(seed)
    for _ in range(100):
        q = camera_quaternion(rng.uniform(-3, 3, 3))
        p = tuple(float(np.float32(v)) for v in rng.uniform(-2, 2, 3))
        seq, t = int(rng.integers(0, 2**32)), int(rng.integers(0, 2**63))
        tracking = bool(rng.integers(0, 2))
        data = codec.pack_head_pose(seq, t, q, p, tracking)
        assert len(data) == codec.HEAD_POSE_SIZE == 68
        pose = codec.decode_head_pose(data)
        assert (pose.seq, pose.tracker_time_ns, pose.tracking) == (seq, t, tracking)
        np.testing.assert_array_equal(pose.quat_head, q)
        assert pose.p_head_m == p


def _resigned(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


def _bad_datagrams():
    good = codec.pack_head_pose(7, 1000, (1.0, 0.0, 0.0, 0.0))
    body = bytearray(good[:codec.BODY.size])
    yield "size", good[:-1]
    yield "size", good + b"\0"
    yield "size", b""
    wrong_magic = bytearray(body)
    wrong_magic[0] ^= 0xFF
    yield "bad_magic", _resigned(bytes(wrong_magic))
    wrong_version = bytearray(body)
    wrong_version[2] = codec.VERSION + 1
    yield "bad_version", _resigned(bytes(wrong_version))
    flipped = bytearray(good)
    flipped[20] ^= 0x01
    yield "bad_crc", bytes(flipped)
    wrong_status = bytearray(body)
    wrong_status[3] = 0x80
    yield "bad_status", _resigned(bytes(wrong_status))
    for q in ((2.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 0.0), (math.inf, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)):
        yield "bad_quaternion", _resigned(codec.pack_head_pose(7, 1000, q)[:codec.BODY.size])
    yield "bad_position", _resigned(codec.pack_head_pose(7, 1000, (1.0, 0, 0, 0), (math.nan, 0, 0))[:codec.BODY.size])


@pytest.mark.parametrize("reason,data", list(_bad_datagrams()))
def test_a_bad_datagram_is_counted_by_reason_and_gives_no_head(reason, data):
    with pytest.raises(codec.HeadPoseError) as exc:
        codec.decode_head_pose(data)
    assert exc.value.reason == reason
    tracker = _tracker()
    assert tracker.receive(data, LOOPBACK, 0) is False
    assert tracker.counters[f"dropped_{reason}"] == 1
    assert tracker.reading(0).quat_head is None and tracker.counters["poses"] == 0


def test_random_bytes_never_raise_and_never_give_a_head():
    rng = np.random.default_rng(1)
    tracker = _tracker()
    good = bytearray(codec.pack_head_pose(1, 0, (1.0, 0.0, 0.0, 0.0)))
    for k in range(2000):
        data = bytearray(good) if k % 2 else bytearray(rng.integers(0, 256, int(rng.integers(0, 80)), dtype=np.uint8))
        if k % 2:
            data[int(rng.integers(0, len(data)))] ^= 1 << int(rng.integers(0, 8))  # one bit error
        tracker.receive(bytes(data), LOOPBACK, k * MS)
    assert tracker.counters["poses"] == 0
    assert tracker.reading(2000 * MS).quat_head is None
    assert sum(v for k, v in tracker.counters.items() if k.startswith("dropped_")) == 2000


def test_the_newest_pose_by_sequence_wins_across_the_wrap():
    tracker = _tracker()
    q_a, q_b = camera_quaternion(np.array([0.1, 0, 0])), camera_quaternion(np.array([0.2, 0, 0]))
    assert tracker.receive(codec.pack_head_pose(2**32 - 1, 0, q_a), LOOPBACK, 0)
    assert tracker.receive(codec.pack_head_pose(0, 1, q_b), LOOPBACK, MS)  # wrapped: newer
    assert not tracker.receive(codec.pack_head_pose(2**32 - 2, 2, q_a), LOOPBACK, 2 * MS)  # older
    assert not tracker.receive(codec.pack_head_pose(0, 3, q_a), LOOPBACK, 2 * MS)  # duplicate
    assert tracker.counters["dropped_stale"] == 2
    np.testing.assert_allclose(tracker.reading(2 * MS).quat_head, q_b)


def test_a_pose_from_another_address_is_dropped():
    tracker = _tracker()
    assert not tracker.receive(codec.pack_head_pose(1, 0, (1.0, 0, 0, 0)), "127.0.0.2", 0)
    assert not tracker.receive(codec.pack_head_pose(1, 0, (1.0, 0, 0, 0)), "not-an-ip", 0)
    assert tracker.counters["dropped_foreign"] == 2 and tracker.reading(0).quat_head is None


def test_a_stale_or_untracked_pose_gives_no_head():
    tracker = _tracker(timeout_ms=50)
    tracker.receive(codec.pack_head_pose(1, 0, (1.0, 0, 0, 0)), LOOPBACK, 0)
    assert tracker.reading(50 * MS).quat_head is not None
    assert tracker.reading(51 * MS).quat_head is None
    assert tracker.counters["timeouts"] == 1
    tracker.receive(codec.pack_head_pose(2, 0, (1.0, 0, 0, 0), tracking=False), LOOPBACK, 60 * MS)
    assert tracker.reading(60 * MS).quat_head is None and tracker.counters["untracked"] == 1


def test_one_sign_for_one_orientation():
    tracker = _tracker()
    q = camera_quaternion(np.array([2.5, 0.3, 0.1]))
    tracker.receive(codec.pack_head_pose(1, 0, tuple(-q)), LOOPBACK, 0)
    out = tracker.reading(0).quat_head
    assert out[0] >= 0.0
    np.testing.assert_allclose(np.abs(out.dot(q)), 1.0)


def test_the_simulated_tracker_over_real_udp_on_loopback():
    motion = HeadMotion("quick-turns")
    with _tracker(rate_hz=200.0) as tracker:
        sim = HmdTrackerSim(motion, 200.0)
        sim.open_udp(tracker.local_address)
        junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            junk.bind((LOOPBACK, 0))
            t_ns, got = 0, 0
            deadline = time.monotonic() + 5.0
            while t_ns < 1_000 * MS and time.monotonic() < deadline:
                t_ns += 5 * MS
                sim.step(t_ns)
                junk.sendto(b"garbage", tracker.local_address)
                time.sleep(0.0005)
                reading = tracker.read(t_ns)
                got += reading.fresh
            for _ in range(100):  # what is still in flight
                if tracker.counters["poses"] >= sim.sent:
                    break
                time.sleep(0.002)
                tracker.read(t_ns)
        finally:
            junk.close()
            sim.close()
    assert sim.sent == 201 and tracker.counters["poses"] == 201  # samples at 0, 5, ..., 1000 ms
    assert tracker.counters["dropped_size"] >= 190  # the garbage: counted, never a pose
    expected = motion.orientation((sim.sent - 1) * 5e-3)
    np.testing.assert_allclose(np.abs(tracker.reading(t_ns).quat_head.dot(expected)), 1.0, atol=1e-12)


def test_hmd_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="tracker_host"):
        build(HmdConfig, {"tracker_host": "hmd.local"}, "x.toml", "hardware.hmd")
    with pytest.raises(ConfigError, match="timeout_ms"):
        build(HmdConfig, {"tracker_host": LOOPBACK, "rate_hz": 90.0, "timeout_ms": 10}, "x.toml", "hardware.hmd")
    with pytest.raises(ConfigError, match="rate_hz"):
        build(HmdConfig, {"tracker_host": LOOPBACK, "rate_hz": 0.0}, "x.toml", "hardware.hmd")


def test_the_hmd_belongs_to_the_master():
    import tomllib

    doc = tomllib.loads((ROOT / "config" / "hardware" / "slave_io_board.toml").read_text())
    doc["hardware"]["hmd"] = {"tracker_host": LOOPBACK}
    with pytest.raises(ConfigError, match="hmd: the HMD tracker is a device of the master side"):
        load_hardware_config(ROOT / "config" / "hardware" / "slave_io_board.toml", doc)
    cfg = load_hardware_config(ROOT / "config" / "hardware" / "master_can.toml")
    assert cfg.hmd is not None and cfg.hmd.rate_hz == 90.0


def test_a_head_motion_from_csv(tmp_path):
    q1 = camera_quaternion(np.array([0.5, 0.0, 0.0]))
    path = tmp_path / "head.csv"
    path.write_text("t_s,w,x,y,z\n0.0,1,0,0,0\n1.0," + ",".join(str(v) for v in q1) + "\n")
    motion = HeadMotion.from_csv(path)
    assert motion.duration_s == 1.0
    np.testing.assert_allclose(motion.orientation(1.5), q1)
    mid = motion.orientation(0.5)
    assert abs(np.linalg.norm(mid) - 1.0) < 1e-12 and 0.2 < 2 * math.atan2(mid[3], mid[0]) < 0.3
    path.write_text("0.0,1,0,0,0\n0.0,1,0,0,0\n")
    with pytest.raises(ConfigError, match="row 2: t_s = 0.0 not after 0.0"):
        HeadMotion.from_csv(path)
    path.write_text("0.0,1,0,0\n")
    with pytest.raises(ConfigError, match="row 1: 4 columns"):
        HeadMotion.from_csv(path)
