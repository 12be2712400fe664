"""The master<->slave packets (DESIGN.md section 7): the one definition of their bytes.

Every packet is fixed size and little-endian: a 32-byte header, the payload of its type, a 16-byte tag.

  header  magic b"TL", version u8, type u8, flags u8, state u8, reserved u16 (0),
          seq u32 (from 1), echo_seq u32 (the peer's newest seq received, 0: none yet),
          sender_time_ns u64, echo_age_ns u32 (time from that packet's arrival to this send, saturated),
          reserved u32 (0)
  command (master -> slave)   p_master_m 3 f64, quat_master 4 f64 [w, x, y, z], twist_master 6 f64
                              [v m/s, w rad/s], psi_rad f64 (valid with FLAG_PSI), quat_head 4 f64 [w, x, y, z]
                              (the operator's head, master base; valid with FLAG_HEAD, else identity),
                              energy_in_j 6 f64, engage u8, 7 pad
  feedback (slave -> master)  wrench_n 6 f64 (h_r, master base), p_tool_m 3 + quat_tool 4 f64 (measured),
                              p_compliant_m 3 + quat_compliant 4 f64, energy_in_j 6 f64, status u32, 4 pad

`energy_in_j` is the sender's cumulative input energy at its port of the two-port passivity observer, per axis
[x, y, z, rx, ry, rz] [J]: monotone non-decreasing and >= 0 (a negative or non-finite value is malformed), so that
a lost or late packet only makes the receiver's check conservative; zeros when the sender runs no observer.
Version 2 added quat_head and energy_in_j; a version-1 peer is refused as 'version'.
  tag     16 bytes: HMAC-SHA256 of everything before it, truncated (FLAG_HMAC), or CRC-32 u32 + 12 zero bytes

`state` is the sender's view of the link (the freshness stage code), so each side can show the other's.
Sending is two steps: pack (header and payload, once the values are known), then stamp (seq, echo, times)
and sign just before the send. Decoding never raises: `decode` returns None and names a reason; the floats of a decoded packet are
read-only views of its bytes (no copy).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

from teleop.controllers.messages import (  # noqa: F401  (the status bits are part of this wire format)
    STATUS_CLIPPED,
    STATUS_ENGAGED,
    STATUS_FAULT,
    STATUS_IK_CONVERGED,
    CommandMessage,
    FeedbackMessage,
)

MAGIC = b"TL"
VERSION = 2
TYPE_COMMAND = 1
TYPE_FEEDBACK = 2
FLAG_HMAC = 0x01  # the tag is an HMAC (else a CRC-32)
FLAG_PSI = 0x02  # the command carries psi
FLAG_HEAD = 0x04  # the command carries the operator's head orientation
KNOWN_FLAGS = FLAG_HMAC | FLAG_PSI | FLAG_HEAD

HEADER = struct.Struct("<2sBBBBHIIQII")
COMMAND_FLOATS, FEEDBACK_FLOATS = 24, 26
COMMAND_BODY = struct.Struct(f"<{COMMAND_FLOATS}dB7x")  # the payload read at once, for the checks
FEEDBACK_BODY = struct.Struct(f"<{FEEDBACK_FLOATS}dI4x")
TAG_BYTES = 16
COMMAND_SIZE = HEADER.size + COMMAND_BODY.size + TAG_BYTES
FEEDBACK_SIZE = HEADER.size + FEEDBACK_BODY.size + TAG_BYTES
SIZES = {TYPE_COMMAND: COMMAND_SIZE, TYPE_FEEDBACK: FEEDBACK_SIZE}
ECHO_AGE_MAX_NS = 2**32 - 1
QUAT_NORM_TOLERANCE = 1e-6  # |q|^2 of a sent orientation is 1 within this, else the packet is malformed

# the payloads are the cores' messages, defined once in teleop/controllers/messages.py
Command = CommandMessage
Feedback = FeedbackMessage


class Header(NamedTuple):
    type: int
    flags: int
    state: int
    seq: int
    echo_seq: int
    sender_time_ns: int
    echo_age_ns: int


class Packet(NamedTuple):
    header: Header
    payload: Command | Feedback


COMMAND_PACK = struct.Struct(HEADER.format + f"{COMMAND_FLOATS}dB7x")  # header and payload, before the tag
FEEDBACK_PACK = struct.Struct(HEADER.format + f"{FEEDBACK_FLOATS}dI4x")
# a whole packet read at once, the tag as CRC-32 + padding (an HMAC tag is compared as bytes)
COMMAND_UNPACK = struct.Struct(COMMAND_PACK.format + "I12s")
FEEDBACK_UNPACK = struct.Struct(FEEDBACK_PACK.format + "I12s")
STAMP = struct.Struct("<IIQI")  # seq, echo_seq, sender_time_ns, echo_age_ns: written last, just before the tag
STAMP_OFFSET = 8


def pack_command(buf: bytearray, flags: int, state: int, p_master_m, quat_master, v_master_m_s, omega_master_rad_s,
                 psi_rad: float | None, engage: bool, quat_head=None, energy_in_j=None) -> None:
    """Header (without its stamp) and command payload into buf (COMMAND_SIZE); psi None is sent as 0
    without FLAG_PSI, quat_head None as the identity without FLAG_HEAD, energy_in_j None as zeros. Arrays are
    numpy (3,)/(4,)/(3,)/(3,)/(4,)/(6,). Real-time safe: one struct call."""
    if psi_rad is not None:
        flags |= FLAG_PSI
    if quat_head is not None:
        flags |= FLAG_HEAD
    COMMAND_PACK.pack_into(buf, 0, MAGIC, VERSION, TYPE_COMMAND, flags, state, 0, 0, 0, 0, 0, 0,
                           *p_master_m.tolist(), *quat_master.tolist(), *v_master_m_s.tolist(),
                           *omega_master_rad_s.tolist(), 0.0 if psi_rad is None else psi_rad,
                           *(_IDENTITY if quat_head is None else quat_head.tolist()),
                           *(_ZERO6 if energy_in_j is None else energy_in_j.tolist()), 1 if engage else 0)


def pack_feedback(buf: bytearray, flags: int, state: int, wrench_n, p_tool_m, quat_tool, p_compliant_m,
                  quat_compliant, status: int, energy_in_j=None) -> None:
    """Header (without its stamp) and feedback payload into buf (FEEDBACK_SIZE); energy_in_j None is sent as
    zeros. Real-time safe."""
    FEEDBACK_PACK.pack_into(buf, 0, MAGIC, VERSION, TYPE_FEEDBACK, flags, state, 0, 0, 0, 0, 0, 0,
                            *wrench_n.tolist(), *p_tool_m.tolist(), *quat_tool.tolist(), *p_compliant_m.tolist(),
                            *quat_compliant.tolist(), *(_ZERO6 if energy_in_j is None else energy_in_j.tolist()),
                            status)


_IDENTITY = (1.0, 0.0, 0.0, 0.0)
_ZERO6 = (0.0,) * 6


def stamp_into(buf: bytearray, seq: int, echo_seq: int, sender_time_ns: int, echo_age_ns: int) -> None:
    """The header's stamp: written after the payload so that the sender time is as close to the send as the
    tag allows (the round trip then holds only the tag and the system call of each side, not the packing)."""
    STAMP.pack_into(buf, STAMP_OFFSET, seq, echo_seq, sender_time_ns, min(echo_age_ns, ECHO_AGE_MAX_NS))


def decode_header(data: bytes) -> tuple[Header | None, str]:
    """The header of a datagram of any length, checked for size, magic, version, type and flags; or
    (None, reason) with reason one of 'short', 'oversized', 'magic', 'version', 'type', 'malformed'."""
    n = len(data)
    if n < HEADER.size:
        return None, "short"
    magic, version, kind, flags, state, reserved, seq, echo_seq, t_ns, age_ns, reserved2 = HEADER.unpack_from(data)
    if magic != MAGIC:
        return None, "magic"
    if version != VERSION:
        return None, "version"
    size = SIZES.get(kind)
    if size is None:
        return None, "type"
    if n < size:
        return None, "short"
    if n > size:
        return None, "oversized"
    if flags & ~KNOWN_FLAGS or reserved or reserved2 or seq == 0:
        return None, "malformed"
    return Header(kind, flags, state, seq, echo_seq, t_ns, age_ns), ""


def decode(data: bytes, rx_type: int, tagger) -> tuple[Header | None, Command | Feedback | None, str]:
    """(header, payload, "") of a valid packet of rx_type whose tag `tagger` (auth.Tagger) accepts, or
    (None, None, reason): 'short', 'oversized', 'magic', 'version', 'type', 'malformed', 'tag'. Checks in that
    order (the tag before the values: a corrupted packet is 'tag', a well-signed bad one 'malformed'). The
    common case is one struct call; never raises."""
    if rx_type == TYPE_COMMAND:
        if len(data) != COMMAND_SIZE or data[:4] != _COMMAND_PREFIX:
            return _classify(data, rx_type)
        t = COMMAND_UNPACK.unpack_from(data)
    else:
        if len(data) != FEEDBACK_SIZE or data[:4] != _FEEDBACK_PREFIX:
            return _classify(data, rx_type)
        t = FEEDBACK_UNPACK.unpack_from(data)
    flags = t[3]
    if flags & ~KNOWN_FLAGS or t[5] or t[10] or t[6] == 0:
        return None, None, "malformed"
    if not tagger.verify_unpacked(data, flags, t[-2], t[-1]):
        return None, None, "tag"
    header = Header(rx_type, flags, t[4], t[6], t[7], t[8], t[9])
    off = HEADER.size
    if rx_type == TYPE_COMMAND:
        s = sum(t[11:35])  # a nan or inf in any makes s - s nan
        w, x, y, z = t[14:18]
        hw, hx, hy, hz = t[25:29]
        if (t[35] > 1 or s - s != 0.0 or abs(w * w + x * x + y * y + z * z - 1.0) > QUAT_NORM_TOLERANCE
                or abs(hw * hw + hx * hx + hy * hy + hz * hz - 1.0) > QUAT_NORM_TOLERANCE or min(t[29:35]) < 0.0):
            return None, None, "malformed"
        v = np.frombuffer(data, _F8, COMMAND_FLOATS, off)  # positional: half the cost of keywords
        return header, Command(v[0:3], v[3:7], t[24] if flags & FLAG_PSI else None, t[35] == 1, v[7:13],
                               v[14:18] if flags & FLAG_HEAD else None, v[18:24]), ""
    s = sum(t[11:37])
    w, x, y, z, a, b, c, d = t[20:24] + t[27:31]
    if (s - s != 0.0 or abs(w * w + x * x + y * y + z * z - 1.0) > QUAT_NORM_TOLERANCE
            or abs(a * a + b * b + c * c + d * d - 1.0) > QUAT_NORM_TOLERANCE or min(t[31:37]) < 0.0):
        return None, None, "malformed"
    v = np.frombuffer(data, _F8, FEEDBACK_FLOATS, off)
    return header, Feedback(v[0:6], v[6:9], v[9:13], v[13:16], v[16:20], t[37], v[20:26]), ""


_F8 = np.dtype("<f8")
_COMMAND_PREFIX = MAGIC + bytes((VERSION, TYPE_COMMAND))
_FEEDBACK_PREFIX = MAGIC + bytes((VERSION, TYPE_FEEDBACK))


def _classify(data: bytes, rx_type: int) -> tuple[None, None, str]:
    """The reason a datagram that is not a packet of rx_type's size and prefix is refused."""
    header, reason = decode_header(data)
    return None, None, reason if header is None else "type"
