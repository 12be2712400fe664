"""The per-frame timestamp: the RTP timestamp is the capture time on CLOCK_REALTIME at 90 kHz, recovered by the
receiver against its own clock across the 32-bit wrap; the RTP header codec; sequence gaps and skipped frames."""

import random

import pytest

from teleop.drivers.video_timestamp import (
    RTP_CLOCK_HZ,
    RtpHeader,
    age_ns,
    decode_rtp_header,
    encode_rtp_header,
    frames_skipped,
    rtp_timestamp,
    sequence_gap,
)

TICK_NS = 1e9 / RTP_CLOCK_HZ  # 11.1 us
WRAP_NS = (1 << 32) * 1_000_000_000 // RTP_CLOCK_HZ  # 13.25 h


@pytest.mark.parametrize("seed", range(5))
def test_the_age_of_a_frame_is_recovered_to_one_tick_for_any_capture_time_and_latency(seed):
    rng = random.Random(seed)
    for _ in range(2000):
        capture_ns = rng.randrange(1_600_000_000 * 10**9, 2_200_000_000 * 10**9)  # wall-clock times, 2020-2039
        latency_ns = rng.randrange(0, 60 * 10**9)
        age = age_ns(rtp_timestamp(capture_ns), capture_ns + latency_ns)
        assert abs(age - latency_ns) <= 2 * TICK_NS


def test_the_age_is_right_across_the_32_bit_wrap_of_the_rtp_timestamp():
    wrap_at_ns = WRAP_NS * 123_456  # a capture time whose timestamp has just wrapped to about 0
    for before_ns in (1, 10**6, 5 * 10**8):
        capture_ns = wrap_at_ns - before_ns  # timestamp near 2**32 - 1
        assert rtp_timestamp(capture_ns) > (1 << 31)
        now_ns = wrap_at_ns + 30 * 10**6  # the receiver's clock already past the wrap
        assert abs(age_ns(rtp_timestamp(capture_ns), now_ns) - (now_ns - capture_ns)) <= 2 * TICK_NS


def test_a_sender_clock_ahead_of_the_receiver_gives_a_negative_age_not_a_huge_one():
    now_ns = 1_765_000_000 * 10**9
    assert -0.5e9 - 2 * TICK_NS <= age_ns(rtp_timestamp(now_ns + 500_000_000), now_ns) <= -0.5e9 + 2 * TICK_NS


@pytest.mark.parametrize("header", [RtpHeader(True, 96, 65535, 0xFFFFFFFF, 0x12345678),
                                    RtpHeader(False, 26, 0, 0, 0), RtpHeader(True, 127, 1234, 987654321, 1)])
def test_rtp_header_round_trip(header):
    data = encode_rtp_header(header)
    assert len(data) == 12 and data[0] >> 6 == 2
    assert decode_rtp_header(data + b"payload") == header


@pytest.mark.parametrize("data", [b"", b"\x80" * 11, bytes([0x40]) + b"\0" * 11, bytes([0x00]) + b"\0" * 15])
def test_what_is_not_rtp_version_2_decodes_to_none(data):
    assert decode_rtp_header(data) is None


@pytest.mark.parametrize("previous, sequence, gap", [(10, 11, 0), (10, 14, 3), (65535, 0, 0), (65534, 2, 3),
                                                     (11, 10, -2), (5, 5, -1), (0, 65535, -2)])
def test_sequence_gap_counts_missing_packets_and_wraps(previous, sequence, gap):
    assert sequence_gap(previous, sequence) == gap


@pytest.mark.parametrize("fps", [25, 30, 60])
def test_frames_skipped_counts_whole_frames_between_two_shown_ones(fps):
    step = RTP_CLOCK_HZ // fps
    base = (1 << 32) - step  # across the wrap
    for missing in range(5):
        later = (base + (missing + 1) * step) % (1 << 32)
        assert frames_skipped(base, later, fps) == missing
    jittered = (base + step + step // 3) % (1 << 32)  # a frame stamped a third of a period late
    assert frames_skipped(base, jittered, fps) == 0
    assert frames_skipped(base, base, fps) == 0 and frames_skipped(base, base - step, fps) == 0
