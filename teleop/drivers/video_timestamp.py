"""The per-frame timestamp of the video streams: the RTP timestamp is the frame's capture time on CLOCK_REALTIME.

RTP (RFC 3550) gives every packet a 32-bit media timestamp, the same for all packets of one frame, at 90 kHz for
video. The sender runs its pipeline on the system's CLOCK_REALTIME with base time 0, so a frame's running time
(its PTS, stamped by the source at capture) is the wall-clock time of its capture, and the payloader's
timestamp offset is 0 (`timestamp-offset=0` rather than RFC 3550's random start: nothing here is encrypted, and
the stream is on the robot's own network). So

    rtp_timestamp = floor(capture_realtime_ns * 90000 / 1e9) mod 2**32

and a receiver whose CLOCK_REALTIME is the sender's (the same machine, or PTP/NTP-synchronised PCs) recovers the
capture time from any packet of the frame, unwrapped against its own clock: the timestamp wraps every
13.25 h, far longer than any latency, and resolves 11.1 us. Nothing is added to the stream: any RTP receiver
plays it, and a real camera (v4l2src stamps its kernel capture time) is measured the same way. What it cannot
see is time spent before the source stamps the frame (a camera's exposure and read-out).

The RTP fixed header is decoded here (one `struct.Struct`), for the receiver's probe and the tests alike.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

RTP_CLOCK_HZ = 90_000  # RFC 3551: video payloads use a 90 kHz media clock
RTP_VERSION = 2
_WRAP = 1 << 32
_HALF = 1 << 31
_NS_PER_S = 1_000_000_000

RTP_FIXED_HEADER = struct.Struct("!BBHII")  # V/P/X/CC, M/PT, sequence number, timestamp, SSRC


class RtpHeader(NamedTuple):
    marker: bool  # the last packet of a frame (video payloads)
    payload_type: int
    sequence: int  # u16, +1 per packet
    timestamp: int  # u32 media time, the frame's capture time (above)
    ssrc: int


def decode_rtp_header(data: bytes | memoryview) -> RtpHeader | None:
    """The fixed header of an RTP packet, or None for a datagram that is not RTP version 2 (to drop and count)."""
    if len(data) < RTP_FIXED_HEADER.size:
        return None
    b0, b1, sequence, timestamp, ssrc = RTP_FIXED_HEADER.unpack_from(data, 0)
    if b0 >> 6 != RTP_VERSION:
        return None
    return RtpHeader(bool(b1 & 0x80), b1 & 0x7F, sequence, timestamp, ssrc)


def encode_rtp_header(header: RtpHeader) -> bytes:
    """The 12 bytes of `header` (no CSRCs, no extension): what a payloader writes; for tests and simulators."""
    return RTP_FIXED_HEADER.pack(RTP_VERSION << 6, (0x80 if header.marker else 0) | (header.payload_type & 0x7F),
                                 header.sequence & 0xFFFF, header.timestamp & 0xFFFFFFFF, header.ssrc & 0xFFFFFFFF)


def rtp_timestamp(capture_realtime_ns: int) -> int:
    """The RTP timestamp of a frame captured at `capture_realtime_ns` (CLOCK_REALTIME [ns])."""
    return (capture_realtime_ns * RTP_CLOCK_HZ // _NS_PER_S) % _WRAP


def age_ns(timestamp: int, now_realtime_ns: int) -> int:
    """How long ago (receiver's CLOCK_REALTIME `now_realtime_ns`) the frame with RTP `timestamp` was captured [ns].

    Unwrapped to the nearest capture time: negative when the sender's clock is ahead of the receiver's (the
    clocks are not synchronised). Exact to one 90 kHz tick (11.1 us) below, plus the truncation of now.
    """
    ticks = (now_realtime_ns * RTP_CLOCK_HZ // _NS_PER_S - timestamp) % _WRAP
    if ticks >= _HALF:
        ticks -= _WRAP
    return ticks * _NS_PER_S // RTP_CLOCK_HZ


def sequence_gap(previous: int, sequence: int) -> int:
    """Packets missing between two RTP sequence numbers (u16, wrapping); negative for a late or repeated one."""
    d = (sequence - previous) & 0xFFFF
    return d - 1 if d < 0x8000 else d - 0x10000 - 1


def frame_ticks(fps: int) -> float:
    """RTP ticks between two frames at `fps`."""
    return RTP_CLOCK_HZ / fps


def frames_skipped(previous: int, timestamp: int, fps: int) -> int:
    """Frames of a stream at `fps` captured between the shown frames `previous` and `timestamp` but never shown:
    the step in RTP time rounded to whole frames, minus one (0 for a step of about one frame, for a repeated or
    an older timestamp too)."""
    d = (timestamp - previous) % _WRAP
    if d >= _HALF:
        return 0
    return max(0, round(d / frame_ticks(fps)) - 1)
