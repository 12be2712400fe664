"""Bus load: the frame-length bounds hold for real frames (bit-stuffed here from scratch), the DESIGN.md
figures follow, and a side's load adds up from its devices."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from teleop.drivers.bus_load import bus_loads, frame_bits_best, frame_bits_worst
from teleop.drivers.hardware_config import load_hardware_config

HW = Path(__file__).resolve().parents[1] / "config" / "hardware"


def _crc15(bits):
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return [(crc >> (14 - i)) & 1 for i in range(15)]


def _stuffed_length(can_id: int, data: bytes) -> int:
    """Bits on the wire of a classic base-format data frame, per ISO 11898-1, with its 3-bit interframe space."""
    bits = [0] + [(can_id >> (10 - i)) & 1 for i in range(11)] + [0, 0, 0]  # SOF, id, RTR, IDE, r0
    bits += [(len(data) >> (3 - i)) & 1 for i in range(4)]
    for byte in data:
        bits += [(byte >> (7 - i)) & 1 for i in range(8)]
    bits += _crc15(bits)
    stuffed, run, last = 0, 0, None
    for b in bits:
        run = run + 1 if b == last else 1
        last = b
        if run == 5:
            stuffed += 1
            last, run = 1 - b, 1  # the stuff bit starts a new run
    return len(bits) + stuffed + 1 + 2 + 7 + 3  # CRC delimiter, ACK, EOF, IFS


@pytest.mark.parametrize("n_bytes", range(9))
def test_every_frame_lies_between_the_best_and_worst_case(n_bytes):
    rng = np.random.default_rng(n_bytes)
    lengths = [_stuffed_length(int(rng.integers(0, 2048)), bytes(rng.integers(0, 256, n_bytes, dtype=np.uint8)))
               for _ in range(3000)]
    lengths += [_stuffed_length(i, bytes([v] * n_bytes)) for i in (0, 0x7FF, 0x555) for v in (0, 0xFF, 0x0F)]
    assert min(lengths) >= frame_bits_best(n_bytes)
    assert max(lengths) <= frame_bits_worst(n_bytes)


def test_the_design_figures():
    assert (frame_bits_best(8), frame_bits_worst(8)) == (111, 135)
    joint = (frame_bits_best(4) + frame_bits_best(6), frame_bits_worst(4) + frame_bits_worst(6))
    assert joint == (174, 210)  # 17-21 % of 1 Mbit/s at 1 kHz
    assert (2 * frame_bits_best(8), 2 * frame_bits_worst(8)) == (222, 270)  # a JR3: 22-27 %


def test_a_bus_load_is_the_sum_of_its_frames():
    cfg = load_hardware_config(HW / "slave_can.toml")
    loads = {b.name: b for b in bus_loads(cfg)}
    b0 = loads["can0"]
    # SYNC, 3 x (RPDO1 + TPDO1) per ms; 3 drive heartbeats every 50 ms; the host's every 20 ms
    worst = 1000 * (frame_bits_worst(0) + 3 * (frame_bits_worst(4) + frame_bits_worst(6))) \
        + (3 * 20 + 50) * frame_bits_worst(1)
    assert b0.load_worst == pytest.approx(worst / 1e6)
    assert b0.frames_per_s == pytest.approx(1000 * 7 + 3 * 20 + 50)
    assert b0.devices == ("drive_shoulder_1", "drive_shoulder_2", "drive_shoulder_3")
    assert loads["can2"].devices == ("drive_wrist_3", "jr3")


def test_load_scales_with_the_rate_and_inversely_with_the_bitrate():
    cfg = load_hardware_config(HW / "slave_can.toml")
    slow = dataclasses.replace(cfg, buses=tuple(dataclasses.replace(b, bitrate=500_000) for b in cfg.buses))
    for a, b in zip(bus_loads(cfg), bus_loads(slow)):
        assert b.load_worst == pytest.approx(2 * a.load_worst)
        assert b.load_best == pytest.approx(2 * a.load_best)
        assert a.load_best < a.load_worst
