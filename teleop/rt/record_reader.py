"""A node's recording read back as the records its loop pushed: the TelemetrySchema rebuilt from the file's
`/telemetry` metadata and one structured record per recorded cycle (teleop.rt.recorder writes them).

Each cycle's record is recovered whole: per-cycle channels hold a message for every cycle, and an on-change
channel's value in a cycle is its newest message at or before that cycle. Floats read back as the recording keeps
them (teleop.controllers.telemetry_schema.quantised), everything else exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from teleop.controllers.telemetry_schema import TelemetryChannel, TelemetryField, TelemetrySchema, key
from teleop.rt.mcap_log import ChannelMessages, LogFileError, load_by_channel

TELEMETRY_METADATA = "/telemetry"


def recorded_schema(metadata: dict[str, str], schema_names: dict[str, str]) -> TelemetrySchema:
    """The schema a recording's /telemetry metadata states; `schema_names` (topic -> protobuf name) for files
    written before the metadata named them."""
    fields = json.loads(metadata["fields"])
    channels_info = json.loads(metadata.get("channels", "{}"))
    by_topic: dict[str, list[TelemetryField]] = {}
    for name, f in fields.items():
        topic, _, field = name.rpartition(":")
        by_topic.setdefault(topic, []).append(TelemetryField(field, f["dtype"], tuple(f["shape"]), f["unit"],
                                                             f.get("doc", "")))
    channels = []
    for topic, fs in by_topic.items():
        info = channels_info.get(topic, {})
        channels.append(TelemetryChannel(topic, info.get("schema_name", schema_names.get(topic, "teleop.Unknown")),
                                         tuple(fs), bool(info.get("on_change", False))))
    return TelemetrySchema(metadata.get("side", ""), tuple(channels))


def read_records(path: Path | str) -> tuple[TelemetrySchema, np.ndarray]:
    """(schema, records) of a node recording; LogFileError when it is no node recording or a per-cycle channel
    lacks a cycle that another holds."""
    contents, by_channel, _ = load_by_channel(path)
    if TELEMETRY_METADATA not in contents.metadata:
        raise LogFileError(f"{path}: no {TELEMETRY_METADATA!r} metadata: not a node recording")
    by_topic = {c.topic: c for c in contents.channels.values()}
    schema = recorded_schema(contents.metadata[TELEMETRY_METADATA], {t: c.schema_name for t, c in by_topic.items()})
    msgs = {ch.topic: _by_sequence(by_channel.get(by_topic[ch.topic].channel_id, ChannelMessages()))
            if ch.topic in by_topic else ChannelMessages() for ch in schema.channels}
    periodic = [ch for ch in schema.channels if not ch.on_change]
    ref = msgs[periodic[0].topic] if periodic else ChannelMessages()
    cycles = np.array(ref.sequence, dtype=np.int64)
    records = np.zeros(len(cycles), schema.record_dtype)
    records["cycle"] = cycles
    records["t_ns"] = ref.log_time_ns
    for ch in schema.channels:
        got = msgs[ch.topic]
        seq = np.array(got.sequence, dtype=np.int64)
        if ch.on_change:
            idx = np.searchsorted(seq, cycles, side="right") - 1  # the newest message at or before each cycle
            if len(cycles) and (idx < 0).any():
                raise LogFileError(f"{path}: {ch.topic} has no message at or before cycle {int(cycles[0])}")
        else:
            if not np.array_equal(seq, cycles):
                raise LogFileError(f"{path}: {ch.topic} holds {len(seq)} cycles, {periodic[0].topic} {len(cycles)}: "
                                   "the per-cycle channels differ")
            idx = np.arange(len(cycles))
        if not len(cycles):
            continue
        columns = _field_columns(by_topic[ch.topic], ch, got)
        for f in ch.fields:
            records[key(ch, f)] = columns[f.name][idx]
    return schema, records


def _by_sequence(messages: ChannelMessages) -> ChannelMessages:
    """A channel's messages ordered by sequence number (a stable sort: ties keep their file order)."""
    order = np.argsort(np.array(messages.sequence, dtype=np.int64), kind="stable").tolist()
    return ChannelMessages([messages.log_time_ns[i] for i in order], [messages.sequence[i] for i in order],
                           [messages.data[i] for i in order])


def _field_columns(channel, ch, messages) -> dict[str, np.ndarray]:
    """{field name: (n,) + shape column of its dtype} of a channel's messages: decoded all at once
    (log_columns.decode_columns) where that gives every field as the parser would, else message by message with
    protobuf's parser; the same arrays."""
    columns = _decoded_columns(channel, ch, messages)
    if columns is not None:
        return columns
    from teleop.rt.log_decode import _message_class

    parse = _message_class(channel).FromString
    bodies = [parse(data) for data in messages.data]
    out = {}
    for f in ch.fields:
        values = [getattr(b, f.name) for b in bodies]
        out[f.name] = np.array([list(v) for v in values] if f.shape else values, dtype=f.dtype)
    return out


def _decoded_columns(channel, ch, messages) -> dict[str, np.ndarray] | None:
    """The fields' columns from log_columns.decode_columns cast to their dtypes, or None where it declines, a
    field is not an array of the field's shape, or an integer does not fit its dtype (numpy refuses such a
    Python integer; a cast would wrap it)."""
    from teleop.rt.log_columns import decode_columns

    decoded = decode_columns(channel, messages.data)
    if decoded is None:
        return None
    out = {}
    for f in ch.fields:
        column = decoded.get(f.name)
        shape = (len(messages),) + tuple(f.shape)
        if not isinstance(column, np.ndarray) or column.size != int(np.prod(shape, dtype=np.int64)):
            return None
        converted = column.astype(f.dtype).reshape(shape)
        if column.dtype.kind in "iu" and converted.dtype.kind in "iu" and not np.array_equal(
                converted.reshape(column.shape).astype(column.dtype), column):
            return None
        out[f.name] = converted
    return out
