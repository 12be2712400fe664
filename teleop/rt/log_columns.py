"""A protobuf channel's messages decoded all at once into numpy columns, one pass per field over every message.

What it gives is the values `log_decode.decoder` gives message by message, as columns: {field name: column} in
the type's field order, a scalar field an (n,) column of its protobuf type (double float64, float float32,
int32/int64/uint32/uint64 the same, bool bool), a packed repeated scalar field an (n, w) column, a nested
message a dict of its own columns and a google.protobuf.Timestamp or Duration {"sec": int64, "nsec": int32}
(log_decode's {"sec", "nsec"}). Fields the message leaves out (proto3 writes no zero scalar, no empty row) are
0, False, or rows of width 0 as the general decoder has them.

How: the messages are laid side by side in one buffer with a cursor each; the type's fields are taken in
number order (the order protobuf writes them), and a field is present in a message where the bytes at its
cursor are the field's tag. Values are gathered for all messages at once: fixed32/fixed64 by a byte gather,
varints a byte of all of them at a time (then of those that go on), a packed row by its length and payload, a
nested message by walking its fields over the sub-ranges the same way. Nothing is taken from beyond a
message's own length.

It handles the flat types teleop.rt.proto_types builds (the recorder's channels) and nested messages of such
fields. `decode_columns` gives None, and the caller decodes the channel with the general decoder, whenever
anything is not as expected: a JSON or other non-protobuf channel, an unusable schema, a field type it does not
handle (string, bytes, enum, sint/fixed integers, a map, a repeated message, a field with presence (proto3
`optional`, oneof, proto2), a recursive type), a nested message missing in some message, a varint longer than
10 bytes or beyond 64 bits, a row whose width differs between messages or does not divide into its values, a
value running past its message, and any message whose cursor does not end at its length after the last field
(an unknown or repeated tag, fields out of number order, a truncated message, a non-packed row).
"""

from __future__ import annotations

import numpy as np

from teleop.rt.mcap_log import LogChannel

_TIME_TYPES = frozenset({"google.protobuf.Timestamp", "google.protobuf.Duration"})
_WIRE_VARINT, _WIRE_FIXED64, _WIRE_LEN, _WIRE_FIXED32 = 0, 1, 2, 5
_MAX_VARINT = 10
_PAD = 16  # zero bytes after the buffer: reading a varint or a tag never runs past it (ends are checked apart)


class _NotAsExpected(Exception):
    """The messages are not of the layout handled here: decode the channel message by message instead."""


def _scalar_kinds():
    from google.protobuf.descriptor import FieldDescriptor as F

    # protobuf type -> (wire type, numpy dtype of the column)
    return {F.TYPE_DOUBLE: (_WIRE_FIXED64, np.dtype("<f8")), F.TYPE_FLOAT: (_WIRE_FIXED32, np.dtype("<f4")),
            F.TYPE_INT32: (_WIRE_VARINT, np.dtype(np.int32)), F.TYPE_INT64: (_WIRE_VARINT, np.dtype(np.int64)),
            F.TYPE_UINT32: (_WIRE_VARINT, np.dtype(np.uint32)), F.TYPE_UINT64: (_WIRE_VARINT, np.dtype(np.uint64)),
            F.TYPE_BOOL: (_WIRE_VARINT, np.dtype(np.bool_))}


def _tag(number: int, wire: int) -> np.ndarray:
    from teleop.rt.proto_batch import varint_bytes

    return np.frombuffer(varint_bytes(number << 3 | wire), np.uint8)


class _Plan:
    """One message type's fields in number order: (output name, tag bytes, kind, dtype or nested plan), and the
    output order (the type's field order, as log_decode gives them)."""

    def __init__(self, descriptor, nested_in: tuple[str, ...] = ()):
        from google.protobuf.descriptor import FieldDescriptor as F

        from teleop.rt.log_decode import _repeated

        kinds = _scalar_kinds()
        time = bool(nested_in) and descriptor.full_name in _TIME_TYPES  # a time field is {sec, nsec}
        if descriptor.full_name in nested_in:
            raise _NotAsExpected(f"{descriptor.full_name}: a recursive type")
        self.steps = []
        for field in sorted(descriptor.fields, key=lambda f: f.number):
            name = {"seconds": "sec", "nanos": "nsec"}.get(field.name, field.name) if time else field.name
            repeated = _repeated(field)
            if field.type == F.TYPE_MESSAGE:
                if repeated or field.message_type.GetOptions().map_entry:
                    raise _NotAsExpected(f"{field.name}: a repeated message or map")
                nested = _Plan(field.message_type, nested_in + (descriptor.full_name,))
                self.steps.append((name, _tag(field.number, _WIRE_LEN), "message", nested))
            elif field.type in kinds and (repeated or not field.has_presence):
                wire, dtype = kinds[field.type]
                if repeated:
                    self.steps.append((name, _tag(field.number, _WIRE_LEN), "row", dtype))
                else:
                    self.steps.append((name, _tag(field.number, wire), "scalar", dtype))
            else:
                raise _NotAsExpected(f"{field.name}: type {field.type} (presence {field.has_presence})")
        by_number = {f.number: i for i, f in enumerate(sorted(descriptor.fields, key=lambda f: f.number))}
        self.order = [by_number[f.number] for f in descriptor.fields]


def _at(buf: np.ndarray, pos: np.ndarray, width: int) -> np.ndarray:
    """(len(pos), width) bytes from each position (the buffer is padded: never past its end)."""
    return np.lib.stride_tricks.sliding_window_view(buf, width)[pos]


def _varints(buf: np.ndarray, pos: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(values uint64, lengths) of the varints at `pos`, each to end before its message's end: a byte of all
    of them at a time, then of those that go on."""
    values = np.zeros(len(pos), np.uint64)
    lengths = np.zeros(len(pos), np.int64)
    going = np.arange(len(pos))
    for k in range(_MAX_VARINT):
        byte = buf[pos[going] + k]
        values[going] |= (byte & 0x7F).astype(np.uint64) << np.uint64(7 * k)
        done = byte < 0x80
        lengths[going[done]] = k + 1
        if k == _MAX_VARINT - 1 and np.any(byte[done] > 1):
            raise _NotAsExpected("a varint beyond 64 bits")
        going = going[~done]
        if not len(going):
            break
    else:
        raise _NotAsExpected("a varint longer than 10 bytes")
    if np.any(pos + lengths > ends):
        raise _NotAsExpected("a varint past its message's end")
    return values, lengths


def _from_varint(values: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """A varint's 64 bits as protobuf reads them into a field of `dtype` (32-bit types keep the low 32 bits)."""
    if dtype == np.bool_:
        return values != 0
    if dtype.itemsize == 4:
        return (values & np.uint64(0xFFFFFFFF)).astype(np.uint32).view(dtype)
    return values.view(dtype)


def _present(buf: np.ndarray, cur: np.ndarray, ends: np.ndarray, tag: np.ndarray) -> np.ndarray:
    hit = cur + len(tag) <= ends
    for j, byte in enumerate(tag.tolist()):
        hit &= buf[cur + j] == byte
    return hit


def _packed_varints(buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray, dtype) -> np.ndarray:
    """(rows, width) values of the packed varint payloads buf[starts[i]:starts[i] + lengths[i]], each row the
    same count of varints."""
    rows, total = len(starts), int(lengths.sum())
    if total == 0:
        return np.zeros((rows, 0), dtype)
    if np.any(lengths == 0):
        raise _NotAsExpected("packed rows of varying width")
    before = np.cumsum(lengths) - lengths
    payload = buf[np.repeat(starts - before, lengths) + np.arange(total)]
    last = payload < 0x80
    if not last[before + lengths - 1].all():
        raise _NotAsExpected("a packed row ends inside a varint")
    counts = np.add.reduceat(last.astype(np.int64), before)
    width = int(counts[0])
    if np.any(counts != width):
        raise _NotAsExpected("packed rows of varying width")
    first = np.concatenate([[True], last[:-1]])  # the first byte of each varint
    starts_v = np.flatnonzero(first)
    within = np.arange(total) - np.repeat(starts_v, np.diff(np.append(starts_v, total)))
    if within.max() >= _MAX_VARINT or np.any((within == _MAX_VARINT - 1) & (payload > 1)):
        raise _NotAsExpected("a packed varint beyond 64 bits")
    groups = (payload & 0x7F).astype(np.uint64) << (7 * within).astype(np.uint64)
    values = np.bitwise_or.reduceat(groups, starts_v)
    return _from_varint(values, np.dtype(dtype)).reshape(rows, width)


def _walk(plan: _Plan, buf: np.ndarray, cur: np.ndarray, ends: np.ndarray) -> dict:
    """The columns of the messages buf[cur[i]:ends[i]]; every cursor must end at its message's end."""
    n = len(cur)
    cur = cur.copy()
    columns = []
    for name, tag, kind, spec in plan.steps:
        hit = _present(buf, cur, ends, tag)
        at = cur[hit] + len(tag)
        if kind == "scalar" and spec.kind == "f":
            size = spec.itemsize
            if np.any(at + size > ends[hit]):
                raise _NotAsExpected(f"{name}: a value past its message's end")
            column = np.zeros(n, spec)
            column[hit] = _at(buf, at, size).view(spec).reshape(-1)
            cur[hit] = at + size
        elif kind == "scalar":
            values, lengths = _varints(buf, at, ends[hit])
            column = np.zeros(n, spec)
            column[hit] = _from_varint(values, spec)
            cur[hit] = at + lengths
        else:  # a length-delimited field: a packed row or a nested message
            sizes, lengths = _varints(buf, at, ends[hit])
            body = at + lengths
            body_end = body + sizes.astype(np.int64)
            if np.any(sizes > np.uint64(1 << 40)) or np.any(body_end > ends[hit]):
                raise _NotAsExpected(f"{name}: a payload past its message's end")
            if kind == "message":
                if not hit.all():
                    raise _NotAsExpected(f"{name}: a nested message missing in some messages")
                column = _walk(spec, buf, body, body_end)
            elif spec.kind == "f":
                column = _fixed_rows(buf, body, body_end - body, hit, n, spec)
            else:
                if not hit.all() and hit.any():
                    raise _NotAsExpected(f"{name}: rows of varying width")
                column = _packed_varints(buf, body, body_end - body, spec) if hit.any() else np.zeros((n, 0), spec)
            cur[hit] = body_end
        columns.append((name, column))
    if np.any(cur != ends):
        raise _NotAsExpected("a message holds more than its fields in number order (unknown, repeated or out of "
                             "order tags) or ends inside a field")
    return dict(columns[i] for i in plan.order)


def _fixed_rows(buf, body, sizes, hit, n, dtype) -> np.ndarray:
    """(n, w) of packed fixed-width rows, every message's the same width (all present, or none: width 0)."""
    if not hit.any():
        return np.zeros((n, 0), dtype)
    if not hit.all() or np.any(sizes != sizes[0]) or sizes[0] % dtype.itemsize:
        raise _NotAsExpected("packed rows of varying width")
    return _at(buf, body, int(sizes[0])).view(dtype).reshape(n, -1) if sizes[0] else np.zeros((n, 0), dtype)


def column_plan(channel: LogChannel):
    """The plan of a protobuf channel's type, or None when the channel is not decoded here."""
    if channel.message_encoding != "protobuf" or channel.schema_encoding != "protobuf":
        return None
    from teleop.rt.log_decode import UndecodableChannel, _message_class

    try:
        return _Plan(_message_class(channel).DESCRIPTOR)
    except (UndecodableChannel, _NotAsExpected):
        return None


def decode_columns(channel: LogChannel, messages: list[bytes], plan=None) -> dict | None:
    """{field: column} of all `messages` of `channel` (see the module docstring), or None when the channel or
    any of its messages is not as expected here (decode it with log_decode.decoder then). `plan`: the channel's
    column_plan, made once for several calls."""
    plan = column_plan(channel) if plan is None else plan
    if plan is None:
        return None
    lengths = np.fromiter(map(len, messages), np.int64, len(messages))
    ends = np.cumsum(lengths)
    buf = np.frombuffer(b"".join(messages) + bytes(_PAD), np.uint8)
    try:
        return _walk(plan, buf, ends - lengths, ends)
    except _NotAsExpected:
        return None
