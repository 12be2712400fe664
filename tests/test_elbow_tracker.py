"""The elbow tracker device: its datagram codec (round trip, every refusal) and the UDP driver over a real
loopback socket (newest sample kept, bad datagrams counted and never raised, timeout, restart)."""

from __future__ import annotations

import math
import socket
import struct
import zlib

import numpy as np
import pytest

from teleop.drivers import elbow_tracker_codec as codec
from teleop.drivers.elbow_tracker import ElbowTracker
from teleop.drivers.elbow_tracker_config import ElbowTrackerConfig
from teleop.drivers.hardware_config import load_hardware_config
from teleop.errors import ConfigError

S, E, W = (0.0, -0.2, 0.3), (0.1, -0.3, 0.1), (0.35, 0.0, 0.0)


def _sample(seq=1, valid=codec.VALID_ALL, s=S, e=E, w=W, t_ns=123_456_789_000):
    return codec.ArmSample(seq, t_ns, valid, s, e, w)


def _f32(p):
    return tuple(float(np.float32(x)) for x in p)


def test_codec_round_trip_is_exact_to_f32_and_fixed_size():
    rng = np.random.default_rng(3)
    for seq in (0, 1, 2**31, 2**32 - 1):
        pts = [tuple(rng.uniform(-2, 2, 3).tolist()) for _ in range(3)]
        data = codec.pack(_sample(seq, codec.VALID_ALL, *pts, t_ns=seq * 1000 + 7))
        assert len(data) == codec.SIZE == 60
        got = codec.unpack(data)
        assert (got.seq, got.time_ns, got.valid) == (seq, seq * 1000 + 7, codec.VALID_ALL)
        assert (got.p_shoulder_m, got.p_elbow_m, got.p_wrist_m) == tuple(_f32(p) for p in pts)
        assert got.complete
    assert codec.unpack(codec.pack(_sample(2**32 + 5))).seq == 5  # the counter wraps at 32 bits


def _recrc(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


@pytest.mark.parametrize("mutate, reason", [
    (lambda d: d[:-1], "truncated"),
    (lambda d: d + b"\0", "oversized"),
    (lambda d: b"", "truncated"),
    (lambda d: d[:10] + bytes([d[10] ^ 0x01]) + d[11:], "bad_crc"),
    (lambda d: _recrc(struct.pack("<H", 0x5444) + d[2:-4]), "bad_magic"),
    (lambda d: _recrc(d[:2] + bytes([2]) + d[3:-4]), "bad_version"),
    (lambda d: _recrc(d[:3] + bytes([7]) + d[4:-4]), "bad_type"),
    (lambda d: _recrc(d[:20] + struct.pack("<f", math.nan) + d[24:-4]), "not_finite"),
    (lambda d: _recrc(d[:48] + struct.pack("<f", math.inf) + d[52:-4]), "not_finite"),
])
def test_codec_refuses_bad_datagrams_with_a_reason(mutate, reason):
    with pytest.raises(codec.DatagramError) as info:
        codec.unpack(mutate(codec.pack(_sample())))
    assert info.value.reason == reason and reason in codec.DROP_REASONS


def test_incomplete_sample_is_a_valid_datagram_but_not_complete():
    got = codec.unpack(codec.pack(_sample(valid=codec.VALID_SHOULDER | codec.VALID_WRIST)))
    assert not got.complete


def _cfg(**kw):
    return ElbowTrackerConfig(tracker_host="127.0.0.1", local_port=0, **kw)


def test_driver_keeps_newest_and_counts_every_bad_datagram_without_moving():
    tracker = ElbowTracker(_cfg(timeout_ms=50))
    t = 1_000_000_000
    assert tracker.read(t, 1_000_000).fresh is False  # nothing yet
    assert tracker.receive(codec.pack(_sample(10)), t)
    good = tracker.read(t, 1_000_000)
    assert good.fresh and good.new and good.sample_seq == 10
    bad = [codec.pack(_sample(9)), codec.pack(_sample(10)), codec.pack(_sample(11, valid=codec.VALID_ELBOW)),
           b"garbage", codec.pack(_sample(12))[:-2] + b"\0\0",
           _recrc(codec.pack(_sample(13))[:20] + struct.pack("<f", math.nan) + codec.pack(_sample(13))[24:-4])]
    for data in bad:
        assert tracker.receive(data, t + 1) is False
    c = tracker.counters
    assert (c["dropped_stale"], c["dropped_incomplete"], c["dropped_truncated"], c["dropped_bad_crc"],
            c["dropped_not_finite"]) == (2, 1, 1, 1, 1)
    r = tracker.read(t + 1_000_000, 1_000_000)
    assert r.fresh and not r.new and r.sample_seq == 10
    assert (r.p_shoulder_m, r.p_elbow_m, r.p_wrist_m) == (good.p_shoulder_m, good.p_elbow_m, good.p_wrist_m)
    # seq wraps: 2^32 - 1 then 0 is newer
    assert tracker.receive(codec.pack(_sample(2**32 - 1)), t + 2) is False  # older than 10 mod 2^32
    tracker2 = ElbowTracker(_cfg())
    assert tracker2.receive(codec.pack(_sample(2**32 - 1)), t) and tracker2.receive(codec.pack(_sample(0)), t)


def test_driver_timeout_loses_the_tracker_and_accepts_a_restarted_one():
    tracker = ElbowTracker(_cfg(timeout_ms=20))
    t = 5_000_000_000
    tracker.receive(codec.pack(_sample(1000)), t)
    assert tracker.read(t + 20_000_000, 1_000_000).fresh
    lost = tracker.read(t + 21_000_000, 1_000_000)
    assert not lost.fresh and tracker.counters["lost"] == 1
    assert tracker.receive(codec.pack(_sample(1)), t + 30_000_000)  # restarted at seq 1: taken back
    assert tracker.read(t + 30_000_000, 1_000_000).fresh


def test_driver_rotates_points_into_the_master_base():
    tracker = ElbowTracker(_cfg(rotation_master_tracker=(0.0, 0.0, math.pi / 2)))
    tracker.receive(codec.pack(_sample(s=(1.0, 0.0, 0.0), e=(0.0, 1.0, 0.0), w=(0.0, 0.0, 1.0))), 0)
    r = tracker.read(0, 1_000_000)
    np.testing.assert_allclose(r.p_shoulder_m, (0, 1, 0), atol=1e-7)  # x of the tracker is y of the master
    np.testing.assert_allclose(r.p_elbow_m, (-1, 0, 0), atol=1e-7)
    np.testing.assert_allclose(r.p_wrist_m, (0, 0, 1), atol=1e-7)


def test_driver_over_loopback_udp_drains_and_drops_foreign_senders():
    with ElbowTracker(_cfg()) as tracker:
        host, port = tracker.address
        assert host == "127.0.0.1"  # a loopback tracker is heard on loopback only
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as foreign:
            tx.bind(("127.0.0.1", 0))
            foreign.bind(("127.0.0.2", 0))
            for seq in (1, 2, 3):
                tx.sendto(codec.pack(_sample(seq)), (host, port))
            tx.sendto(b"\x00" * 7, (host, port))
            foreign.sendto(codec.pack(_sample(99)), (host, port))
            reading = None
            for _ in range(200):  # loopback delivery is immediate; bounded anyway
                reading = tracker.read(1_000_000, 1_000_000)
                c = tracker.counters
                if c["samples"] == 3 and c["dropped_truncated"] == 1 and c["dropped_foreign"] == 1:
                    break
            assert reading.fresh and reading.sample_seq == 3
            assert tracker.counters["dropped_foreign"] == 1 and tracker.counters["dropped_truncated"] == 1
    tracker.shutdown()  # twice is fine


def _uncommented_tracker(text: str) -> str:
    """The shipped file with its commented [hardware.elbow_tracker] example switched on."""
    lines, on = [], False
    for line in text.splitlines():
        if line.startswith("# [hardware.elbow_tracker]"):
            on = True
        if on and line.startswith("# ") and ("=" in line or line.startswith("# [")):
            line = line[2:]
        elif on:
            on = False
        lines.append(line)
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("name", ["master_io_board.toml", "master_can.toml"])
def test_shipped_elbow_tracker_example_loads_and_bad_values_name_the_key(tmp_path, name):
    from pathlib import Path

    base = Path(__file__).resolve().parents[1] / "config" / "hardware"
    shipped = (base / name).read_text()
    assert load_hardware_config(base / name).elbow_tracker is None  # commented out: no tracker
    text = _uncommented_tracker(shipped).replace('robot_config = "../master.toml"',
                                                 f'robot_config = "{(base.parent / "master.toml").resolve()}"')
    good = tmp_path / name
    good.write_text(text)
    cfg = load_hardware_config(good).elbow_tracker
    assert cfg is not None and (cfg.local_port, cfg.timeout_ms) == (47210, 50)
    good.write_text(text.replace("timeout_ms = 50", "timeout_ms = -3"))
    with pytest.raises(ConfigError, match=r"elbow_tracker\.timeout_ms = -3.*>= 1"):
        load_hardware_config(good)
    good.write_text(text.replace("local_port = 47210", "local_port = 47210\nrate_hz = 3"))
    with pytest.raises(ConfigError, match=r"rate_hz"):
        load_hardware_config(good)


def test_a_slave_hardware_file_with_an_elbow_tracker_is_refused(tmp_path):
    from pathlib import Path

    base = Path(__file__).resolve().parents[1] / "config" / "hardware"
    text = (base / "slave_io_board.toml").read_text().replace(
        'robot_config = "../slave.toml"', f'robot_config = "{(base.parent / "slave.toml").resolve()}"')
    bad = tmp_path / "slave.toml"
    bad.write_text(text + '\n[hardware.elbow_tracker]\ntracker_host = "127.0.0.1"\nlocal_port = 47210\n')
    with pytest.raises(ConfigError, match=r"elbow_tracker: only the master side"):
        load_hardware_config(bad)
