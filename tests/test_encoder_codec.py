"""Encoder counts <-> joint angle: 4096 N counts per joint revolution, nearest-count quantisation, a signed
32-bit counter that wraps, multi-turn unwrapping of successive readings."""

import math
from pathlib import Path

import numpy as np
import pytest

from teleop.drivers.encoder_codec import (
    EncoderCodec,
    MultiTurnDecoder,
    counts_per_joint_rev,
    wrap_int32,
)
from teleop.rt.config import load_slave_config

ROOT = Path(__file__).resolve().parent.parent
GEARS = np.array([160.0, 100.0, 50.5])  # a non-integer ratio too: counts per revolution need not be an integer
CPR = 4096 * GEARS


def test_counts_per_joint_revolution_is_4096_times_the_gear_ratio_of_the_config():
    cfg = load_slave_config(ROOT / "config" / "slave.toml")
    codec = EncoderCodec.from_joints(cfg.robot.joints)
    for joint, cpr, res in zip(cfg.robot.joints, codec.counts_per_rev, codec.resolution_rad):
        assert cpr == counts_per_joint_rev(joint) == joint.encoder_counts_per_motor_rev * joint.gear_ratio
        assert res == pytest.approx(2 * math.pi / (4096 * joint.gear_ratio), rel=1e-15)


def test_one_count_is_one_resolution_step_of_joint_angle():
    codec = EncoderCodec(CPR)
    res = codec.resolution_rad
    for k in (-7, 0, 1, 12345):
        # the nearest count: k steps, give or take less than half a step, read k
        np.testing.assert_array_equal(codec.encode(k * res), [k] * 3)
        np.testing.assert_array_equal(codec.encode((k + 0.49) * res), [k] * 3)
        np.testing.assert_array_equal(codec.encode((k - 0.49) * res), [k] * 3)
        np.testing.assert_array_equal(codec.encode((k + 0.51) * res), [k + 1] * 3)


@pytest.mark.parametrize("offset", [[0, 0, 0], [123, -456, 789], [2**31 - 3, -(2**31) + 2, 2**30]])
def test_decode_of_encode_is_within_half_a_count_and_encode_of_decode_is_exact(offset):
    codec = EncoderCodec(CPR, offset)
    rng = np.random.default_rng(3)
    for q in rng.uniform(-3.0, 3.0, size=(200, 3)):
        raw = codec.encode(q)
        assert raw.dtype == np.int32
        q_back = codec.decode(codec.first_unwrapped(raw))
        assert np.all(np.abs(q_back - q) <= 0.5 * codec.resolution_rad * (1 + 1e-9))
        np.testing.assert_array_equal(codec.encode(q_back), raw)


def test_the_counter_wraps_at_32_bits_in_twos_complement():
    assert wrap_int32(2**31 - 1) == 2**31 - 1
    assert wrap_int32(2**31) == -(2**31)
    assert wrap_int32(-(2**31) - 1) == 2**31 - 1
    assert wrap_int32(5 * 2**32 + 17) == 17
    c = np.array([2**31, -(2**31) - 1, 3 * 2**32 - 5, 42], dtype=np.int64)
    np.testing.assert_array_equal(wrap_int32(c), [-(2**31), 2**31 - 1, -5, 42])
    codec = EncoderCodec([4096.0], [2**31 - 1])
    assert codec.encode(np.array([0.0]))[0] == 2**31 - 1
    assert codec.encode(codec.resolution_rad * 1)[0] == -(2**31)  # one count further: the counter wrapped


@pytest.mark.parametrize("offset", [0, 2**31 - 1000, -(2**31) + 10])
def test_unwrapping_follows_many_turns_forward_and_back_through_the_wrap(offset):
    # 4096 counts per revolution: 2^32 counts are ~1.05e6 revolutions; move a joint through the wrap of its
    # counter (the offset puts it near) and across many turns, in steps far below 2^31 counts
    codec = EncoderCodec([4096.0 * 160], [offset])
    angles = np.concatenate([np.linspace(0.0, 50.0, 400), np.linspace(50.0, -30.0, 700)])
    decoder = MultiTurnDecoder(codec, codec.encode(angles[:1]))
    wrapped = False
    previous = int(codec.encode(angles[:1])[0])
    for q in angles:
        raw = codec.encode(np.array([q]))
        wrapped |= abs(int(raw[0]) - previous) > 2**31
        previous = int(raw[0])
        q_dec = decoder.update(raw)
        assert abs(q_dec[0] - q) <= 0.5 * codec.resolution_rad[0] * (1 + 1e-9)
    if offset != 0:
        assert wrapped  # the raw counter really went through its wrap


def test_a_first_reading_is_taken_within_half_the_counter_range_of_the_calibrated_zero():
    codec = EncoderCodec([4096.0], [2**31 - 10])
    q = np.array([100 * codec.resolution_rad[0]])  # 100 counts past zero: the raw counter has wrapped
    raw = codec.encode(q)
    assert raw[0] < 0
    assert codec.decode(codec.first_unwrapped(raw))[0] == pytest.approx(q[0], abs=1e-12)
    assert MultiTurnDecoder(codec, raw).reset(raw)[0] == pytest.approx(q[0], abs=1e-12)


def test_unwrap_takes_the_shortest_step_modulo_2_to_the_32():
    prev = np.array([2**31 - 5, -(2**31) + 5, 10**12], dtype=np.int64)
    raw = np.array([-(2**31) + 4, 2**31 - 6, wrap_int32(10**12 - 7)], dtype=np.int64)
    np.testing.assert_array_equal(EncoderCodec.unwrap(prev, raw) - prev, [9, -11, -7])


def test_bad_codec_parameters_are_refused_with_what_was_wrong():
    with pytest.raises(ValueError, match="counts_per_rev"):
        EncoderCodec([4096.0, 0.0])
    with pytest.raises(ValueError, match="offset_counts"):
        EncoderCodec([4096.0, 4096.0], [1])
    with pytest.raises(ValueError, match="offset_counts"):
        EncoderCodec([4096.0], [0.5])
