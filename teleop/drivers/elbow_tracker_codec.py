"""The elbow tracker's UDP datagram (tracker -> host), defined once for the driver, the simulator and the tests.

A strap-on arm tracker (markers or IMUs on the upper arm and forearm) streams, at its own rate, the positions of
the operator's shoulder, elbow and wrist in its own frame. One datagram per sample, little-endian, 60 bytes:

    u16 magic 0x4554 ("ET"), u8 version 1, u8 type 1 (arm sample)                                       4
    u32 seq            the tracker's sample counter (wraps at 2^32)                                      4
    u64 time_ns        the tracker's clock when the sample was taken [ns]                                8
    u8  valid          bit 0 shoulder, bit 1 elbow, bit 2 wrist: the point is tracked in this sample      1
    3 x u8 reserved    zero                                                                               3
    9 x f32            shoulder xyz, elbow xyz, wrist xyz, tracker frame [m]                             36
    u32 CRC-32         zlib/IEEE 802.3 of every byte before it                                            4

A datagram is refused (DatagramError, `reason` one of DROP_REASONS, which the driver counts) when it has the
wrong length, magic, version or type, a CRC that does not match, or a position that is not finite. A sample
whose `valid` bits are not all set is a valid datagram of a sample the tracker could not take whole: the
driver keeps it out of the swivel (the arm is not fully seen) but it is not a wire error.

Real-time safe: the layout is one struct.Struct compiled at import; packing goes into a preallocated buffer.
"""

from __future__ import annotations

import math
import struct
import zlib
from typing import NamedTuple

MAGIC = 0x4554
VERSION = 1
TYPE_ARM = 1

VALID_SHOULDER = 0x01
VALID_ELBOW = 0x02
VALID_WRIST = 0x04
VALID_ALL = VALID_SHOULDER | VALID_ELBOW | VALID_WRIST

_BODY = struct.Struct("<HBBIQB3x9f")
_CRC = struct.Struct("<I")
SIZE = _BODY.size + _CRC.size
DROP_REASONS = ("truncated", "oversized", "bad_magic", "bad_version", "bad_type", "bad_crc", "not_finite")

Vec3 = tuple[float, float, float]


class DatagramError(ValueError):
    """A datagram that is not a valid arm sample; `reason` is one of DROP_REASONS."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


class ArmSample(NamedTuple):
    """One tracker sample, as on the wire (tracker frame, [m])."""

    seq: int
    time_ns: int  # the tracker's clock [ns]
    valid: int  # VALID_* bits
    p_shoulder_m: Vec3
    p_elbow_m: Vec3
    p_wrist_m: Vec3

    @property
    def complete(self) -> bool:
        """All three points tracked."""
        return self.valid & VALID_ALL == VALID_ALL


_buf = bytearray(SIZE)


def pack(sample: ArmSample) -> bytes:
    """The datagram of `sample` (seq wrapped to 32 bits; positions rounded to f32)."""
    (sx, sy, sz), (ex, ey, ez), (wx, wy, wz) = sample.p_shoulder_m, sample.p_elbow_m, sample.p_wrist_m
    _BODY.pack_into(_buf, 0, MAGIC, VERSION, TYPE_ARM, sample.seq & 0xFFFFFFFF, sample.time_ns, sample.valid & 0xFF,
                    sx, sy, sz, ex, ey, ez, wx, wy, wz)
    _CRC.pack_into(_buf, _BODY.size, zlib.crc32(memoryview(_buf)[:_BODY.size]))
    return bytes(_buf)


def unpack(data) -> ArmSample:
    """The sample in `data` (bytes-like), or DatagramError naming why it is refused."""
    n = len(data)
    if n < SIZE:
        raise DatagramError("truncated", f"{n} bytes, expected {SIZE}")
    if n > SIZE:
        raise DatagramError("oversized", f"{n} bytes, expected {SIZE}")
    (crc,) = _CRC.unpack_from(data, _BODY.size)
    if crc != zlib.crc32(memoryview(data)[:_BODY.size]):
        raise DatagramError("bad_crc", f"CRC 0x{crc:08x} does not match the content")
    magic, version, kind, seq, time_ns, valid, sx, sy, sz, ex, ey, ez, wx, wy, wz = _BODY.unpack_from(data, 0)
    if magic != MAGIC:
        raise DatagramError("bad_magic", f"magic 0x{magic:04x}, expected 0x{MAGIC:04x}")
    if version != VERSION:
        raise DatagramError("bad_version", f"version {version}, expected {VERSION}")
    if kind != TYPE_ARM:
        raise DatagramError("bad_type", f"type {kind}, expected {TYPE_ARM}")
    if not math.isfinite(sx + sy + sz + ex + ey + ez + wx + wy + wz):
        raise DatagramError("not_finite", "a position is NaN or infinite")
    return ArmSample(seq, time_ns, valid, (sx, sy, sz), (ex, ey, ez), (wx, wy, wz))
