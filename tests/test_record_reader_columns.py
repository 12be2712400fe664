"""read_records with the fields decoded all at once gives the records its message-by-message implementation gave
(kept here as the reference), byte for byte: on a lockstep recording and on a stream with NaN, infinities, large
and negative integers and booleans; a field whose integers do not fit its dtype is read by protobuf's parser."""

from __future__ import annotations

import numpy as np
from log_files import write_cycles

from teleop.controllers.telemetry_schema import key
from teleop.rt import record_reader
from teleop.rt.log_columns import decode_columns
from teleop.rt.log_decode import _message_class
from teleop.rt.mcap_log import ChannelMessages, load_all, messages_by_channel
from teleop.rt.record_reader import read_records
from teleop.rt.recorder import write_records
from tests.test_recording_size import SCHEMA, stream


def _old_read_records(path):
    contents, messages = load_all(path)
    by_topic = {c.topic: c for c in contents.channels.values()}
    schema = record_reader.recorded_schema(contents.metadata[record_reader.TELEMETRY_METADATA],
                                           {t: c.schema_name for t, c in by_topic.items()})
    grouped = messages_by_channel(messages)
    msgs = {ch.topic: sorted(grouped.get(by_topic[ch.topic].channel_id, []), key=lambda m: m.sequence)
            if ch.topic in by_topic else [] for ch in schema.channels}
    periodic = [ch for ch in schema.channels if not ch.on_change]
    ref = msgs[periodic[0].topic] if periodic else []
    cycles = np.array([m.sequence for m in ref], dtype=np.int64)
    records = np.zeros(len(cycles), schema.record_dtype)
    records["cycle"] = cycles
    records["t_ns"] = [m.log_time_ns for m in ref]
    for ch in schema.channels:
        got = msgs[ch.topic]
        seq = np.array([m.sequence for m in got], dtype=np.int64)
        idx = np.searchsorted(seq, cycles, side="right") - 1 if ch.on_change else np.arange(len(cycles))
        if not len(cycles):
            continue
        parse = _message_class(by_topic[ch.topic]).FromString
        bodies = [parse(m.data) for m in got]
        for f in ch.fields:
            values = [getattr(b, f.name) for b in bodies]
            records[key(ch, f)] = np.array([list(v) for v in values] if f.shape else values, dtype=f.dtype)[idx]
    return schema, records


def _assert_same(path):
    schema, records = read_records(path)
    old_schema, old_records = _old_read_records(path)
    assert schema == old_schema and records.dtype == old_records.dtype and len(records)
    assert records.tobytes() == old_records.tobytes()  # NaN and -0.0 bit for bit


def test_records_of_a_lockstep_recording_are_those_parsed_message_by_message(tmp_path):
    write_cycles(tmp_path / "run.mcap", 300)
    contents, messages = load_all(tmp_path / "run.mcap")
    for cid, msgs in messages_by_channel(messages).items():  # the columns are indeed what is read
        assert decode_columns(contents.channels[cid], [m.data for m in msgs]) is not None
    _assert_same(tmp_path / "run.mcap")


def test_records_of_edge_values_are_those_parsed_message_by_message(tmp_path):
    write_records(SCHEMA, stream(1500), tmp_path / "master.mcap")
    _assert_same(tmp_path / "master.mcap")


def test_integers_beyond_their_dtype_are_left_to_the_parser(tmp_path, monkeypatch):
    from teleop.rt import log_columns

    write_records(SCHEMA, stream(50), tmp_path / "master.mcap")
    real = log_columns.decode_columns

    def widened(channel, data):  # as if the uint8 field `state` had been written with values beyond 255
        decoded = real(channel, data)
        if "state" in decoded:
            decoded["state"] = decoded["state"].astype(np.uint32) + 300
        return decoded

    monkeypatch.setattr(log_columns, "decode_columns", widened)
    contents, messages = load_all(tmp_path / "master.mcap")
    state = next(c for c in contents.channels.values() if c.topic == "/master/state")
    ch = next(c for c in SCHEMA.channels if c.topic == "/master/state")
    msgs = ChannelMessages.of(messages_by_channel(messages)[state.channel_id])
    assert record_reader._decoded_columns(state, ch, msgs) is None  # not wrapped to 300 % 256
    _, records = read_records(tmp_path / "master.mcap")
    _, old_records = _old_read_records(tmp_path / "master.mcap")
    assert records.tobytes() == old_records.tobytes()  # the parser's values


def test_records_of_a_file_whose_messages_are_out_of_sequence_order_are_those_parsed_message_by_message(tmp_path):
    from mcap.reader import make_reader
    from mcap.writer import Writer

    write_records(SCHEMA, stream(400), tmp_path / "master.mcap")
    with (tmp_path / "master.mcap").open("rb") as f:
        reader = make_reader(f)
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        messages = list(reader.iter_messages(log_time_order=False))
    rng = np.random.default_rng(4)
    with (tmp_path / "shuffled.mcap").open("wb") as f:
        w = Writer(f, chunk_size=4096)
        w.start(profile="", library="tests")
        ids: dict = {}
        for schema, channel, _ in messages:
            if channel.id not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid)
        for name, values in metadata:
            w.add_metadata(name, values)
        for i in rng.permutation(len(messages)).tolist():
            _, channel, m = messages[i]
            w.add_message(ids[channel.id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    _assert_same(tmp_path / "shuffled.mcap")
    assert read_records(tmp_path / "shuffled.mcap")[1].tobytes() == read_records(tmp_path / "master.mcap")[1].tobytes()
