"""The HMD tracker's UDP datagram: one head pose per datagram, at the tracker's own rate. Defined once for the
host driver (hmd_tracker.py), the simulated tracker (sim_hw/hmd_tracker_sim.py) and the tests.

Little-endian, fixed size (HEAD_POSE_SIZE = 68 bytes):

    u16 magic 0x4448 ("HD" on the wire), u8 version, u8 status (STATUS_* bits), u32 seq (+1 per pose, wraps),
    u64 tracker time [ns] (the tracker's own clock, when the pose was sampled),
    4 x f64 quaternion [w, x, y, z] of the head in the tracker's frame (aligned with the master's base),
    3 x f32 head position [m] in the same frame, u32 reserved (0),
    u32 CRC-32 (zlib/IEEE 802.3) of every byte before it.

A datagram is refused (HeadPoseError with a short reason, one of DROP_REASONS, that the driver counts) when
its length, magic, version or CRC is wrong, or its quaternion is not finite or not of unit norm (within
UNIT_TOLERANCE), or its position is not finite. A pose without STATUS_TRACKING (the tracker lost the head) is
valid but tells nothing about where the head is.

Real-time safe: the Struct compiled once; pack_into a preallocated buffer; decode allocates its small result.
"""

from __future__ import annotations

import math
import struct
import zlib
from typing import NamedTuple

MAGIC = 0x4448
VERSION = 1
STATUS_TRACKING = 0x01  # the tracker sees the head: the pose is a measurement
KNOWN_STATUS = STATUS_TRACKING
UNIT_TOLERANCE = 1e-3
"""|q| may differ from 1 by this much (f64 from a tracker that normalises in f32); the driver renormalises."""

BODY = struct.Struct("<HBBIQ4d3fI")
CRC = struct.Struct("<I")
HEAD_POSE_SIZE = BODY.size + CRC.size
DROP_REASONS = ("size", "bad_magic", "bad_version", "bad_crc", "bad_status", "bad_quaternion", "bad_position")


class HeadPoseError(ValueError):
    """A datagram that is not a valid head pose; `reason` is one of DROP_REASONS."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


class HeadPose(NamedTuple):
    seq: int
    tracker_time_ns: int
    tracking: bool
    quat_head: tuple[float, float, float, float]  # [w, x, y, z], unit norm within UNIT_TOLERANCE
    p_head_m: tuple[float, float, float]


def pack_head_pose_into(buf: bytearray, seq: int, tracker_time_ns: int, quat_head, p_head_m=(0.0, 0.0, 0.0),
                        tracking: bool = True) -> None:
    """Write one datagram into buf (at least HEAD_POSE_SIZE bytes)."""
    w, x, y, z = quat_head
    px, py, pz = p_head_m
    BODY.pack_into(buf, 0, MAGIC, VERSION, STATUS_TRACKING if tracking else 0, seq & 0xFFFFFFFF,
                   tracker_time_ns, w, x, y, z, px, py, pz, 0)
    CRC.pack_into(buf, BODY.size, zlib.crc32(memoryview(buf)[:BODY.size]))


def pack_head_pose(seq: int, tracker_time_ns: int, quat_head, p_head_m=(0.0, 0.0, 0.0),
                   tracking: bool = True) -> bytes:
    buf = bytearray(HEAD_POSE_SIZE)
    pack_head_pose_into(buf, seq, tracker_time_ns, quat_head, p_head_m, tracking)
    return bytes(buf)


def decode_head_pose(data) -> HeadPose:
    """The pose in one datagram; HeadPoseError (reason in DROP_REASONS) when it is not a valid one."""
    if len(data) != HEAD_POSE_SIZE:
        raise HeadPoseError("size", f"{len(data)} bytes, expected {HEAD_POSE_SIZE}")
    magic, version, status, seq, t_ns, w, x, y, z, px, py, pz, _ = BODY.unpack_from(data)
    if magic != MAGIC:
        raise HeadPoseError("bad_magic", f"0x{magic:04x}, expected 0x{MAGIC:04x}")
    if version != VERSION:
        raise HeadPoseError("bad_version", f"{version}, expected {VERSION}")
    (crc,) = CRC.unpack_from(data, BODY.size)
    if crc != zlib.crc32(memoryview(data)[:BODY.size]):
        raise HeadPoseError("bad_crc", f"0x{crc:08x} does not match the datagram")
    if status & ~KNOWN_STATUS:
        raise HeadPoseError("bad_status", f"status 0x{status:02x} has bits beyond 0x{KNOWN_STATUS:02x}")
    n2 = w * w + x * x + y * y + z * z
    if not math.isfinite(n2) or abs(math.sqrt(n2) - 1.0) > UNIT_TOLERANCE:
        raise HeadPoseError("bad_quaternion", f"|q| = {math.sqrt(n2) if n2 == n2 else n2}, expected 1")
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
        raise HeadPoseError("bad_position", "not finite")
    return HeadPose(seq, t_ns, bool(status & STATUS_TRACKING), (w, x, y, z), (px, py, pz))
