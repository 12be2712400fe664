"""A channel's messages decoded into plain values (dicts, lists, scalars) from what the recording itself holds.

JSON channels are parsed as they are. Protobuf channels are decoded with the FileDescriptorSet stored as their
schema (no generated code, no types known in advance: a node recording of any protobuf type reads the same).
A protobuf message becomes a dict in field-number order with every field, defaults included (proto3 sends
none), so that all rows of a channel share their columns; a google.protobuf.Timestamp or Duration becomes
{"sec", "nsec"}, as in JSON recordings, which `log_table` turns into one integer `_ns` column; an enum its
value's name; bytes their hex text. A message that does not decode gives None (the caller counts it).
"""

from __future__ import annotations

import json
from collections.abc import Callable

from teleop.rt.mcap_log import LogChannel

DECODED_ENCODINGS = ("json", "protobuf")
_TIME_TYPES = frozenset({"google.protobuf.Timestamp", "google.protobuf.Duration"})


class UndecodableChannel(ValueError):
    """A channel whose messages cannot be decoded at all (its encoding or its schema); the text says why."""


def _json(data: bytes):
    try:
        return json.loads(data)
    except ValueError:
        return None


def _message_class(channel: LogChannel):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from google.protobuf.message import DecodeError

    fds = descriptor_pb2.FileDescriptorSet()
    try:
        fds.ParseFromString(channel.schema_data)
        pool = descriptor_pool.DescriptorPool()  # one per channel: two recordings' types never clash
        for file in fds.file:
            pool.Add(file)
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel.schema_name))
    except (DecodeError, TypeError, KeyError, ValueError) as exc:
        raise UndecodableChannel(f"protobuf schema {channel.schema_name!r} is not a usable FileDescriptorSet "
                                 f"({type(exc).__name__}: {exc})") from None


def _repeated(field) -> bool:
    """protobuf 7 has is_repeated only, protobuf 5 label only (3 = LABEL_REPEATED)."""
    is_repeated = getattr(field, "is_repeated", None)
    return bool(is_repeated) if is_repeated is not None else field.label == 3


def _to_plain(message) -> dict:
    from google.protobuf.descriptor import FieldDescriptor

    out = {}
    for field in message.DESCRIPTOR.fields:
        if field.has_presence and not _repeated(field) and not message.HasField(field.name):
            continue  # an unset optional or oneof member: an empty cell, not a made-up default
        value = getattr(message, field.name)
        if field.type == FieldDescriptor.TYPE_MESSAGE and field.message_type.GetOptions().map_entry:
            value_field = field.message_type.fields_by_name["value"]
            out[field.name] = {str(k): _plain_value(value_field, value[k]) for k in sorted(value)}
        elif _repeated(field):
            out[field.name] = [_plain_value(field, v) for v in value]
        else:
            out[field.name] = _plain_value(field, value)
    return out


def _plain_value(field, value):
    from google.protobuf.descriptor import FieldDescriptor

    if field.type == FieldDescriptor.TYPE_MESSAGE:
        if field.message_type.full_name in _TIME_TYPES:
            return {"sec": int(value.seconds), "nsec": int(value.nanos)}
        return _to_plain(value)
    if field.type == FieldDescriptor.TYPE_ENUM:
        named = field.enum_type.values_by_number.get(value)
        return named.name if named is not None else int(value)
    if field.type == FieldDescriptor.TYPE_BYTES:
        return value.hex()
    return value


def decoder(channel: LogChannel) -> Callable[[bytes], object]:
    """bytes -> plain value (None when a message does not decode); raises UndecodableChannel when the channel's
    encoding is not decoded or its schema is unusable."""
    if channel.message_encoding == "json":
        return _json
    if channel.message_encoding != "protobuf":
        raise UndecodableChannel(f"message encoding {channel.message_encoding!r} is not decoded "
                                 f"(only {', '.join(DECODED_ENCODINGS)})")
    if channel.schema_encoding != "protobuf":
        raise UndecodableChannel(f"protobuf channel with schema encoding {channel.schema_encoding!r} "
                                 "(a FileDescriptorSet of encoding 'protobuf' is needed)")
    from google.protobuf.message import DecodeError

    parse = _message_class(channel).FromString

    def decode(data: bytes):
        try:
            return _to_plain(parse(data))
        except (DecodeError, RuntimeError, ValueError):
            return None

    return decode
