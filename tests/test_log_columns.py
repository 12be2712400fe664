"""The columnar decoder gives, field for field, what the general per-message decoder gives: over every channel
the shipped cores record and one of every dtype, on records of random bits with the edge cases (zeros left out,
-0.0, NaN, infinities, negative and large integers, times before and at 0); it declines (None) whatever is not
as it expects, and its users then give the general decoder's values. read_channels and `teleop log`'s tables
on real recordings equal the message-by-message implementations they replace."""

from __future__ import annotations

import io
import json
import struct

import numpy as np
import pytest
from log_files import write_cycles, write_json_channel, write_protobuf_node_log
from mcap.writer import CompressionType, Writer

from teleop.rt import demo_metrics
from teleop.rt.log_columns import decode_columns
from teleop.rt.log_decode import decoder
from teleop.rt.log_table import build_table, flatten
from teleop.rt.mcap_log import LogChannel, LogContents, LogMessage, load_all, messages_by_channel, read_log
from teleop.rt.mcap_scan import scan_topics
from teleop.rt.proto_batch import BatchEncoder, varint_bytes
from teleop.rt.proto_types import build_message_class, file_descriptor_set
from teleop.rt.recorder import message_class
from tests.test_proto_batch import ALL_DTYPES, CHANNELS, random_records


def _channel(cls, topic="/test") -> LogChannel:
    return LogChannel(1, topic, "protobuf", cls.DESCRIPTOR.full_name, "protobuf", None, file_descriptor_set(cls))


def _messages(channel, n: int, seed: int) -> list[bytes]:
    buffer, offsets = BatchEncoder(channel).encode(random_records(channel, n, seed))
    return [buffer[a:b] for a, b in zip(offsets[:-1].tolist(), offsets[1:].tolist())]


def _assert_same(columns, plain: list, path: str = "") -> None:
    """Column by column, the general decoder's values: the same keys in the same order, the same Python types
    and values once a column's entries are Python objects (floats bit for bit: -0.0 and NaN too)."""
    if isinstance(columns, dict):
        for value in plain:
            assert isinstance(value, dict) and list(value) == list(columns), path
        for key, column in columns.items():
            _assert_same(column, [v[key] for v in plain], f"{path}.{key}")
        return
    assert isinstance(columns, np.ndarray) and len(columns) == len(plain), path
    for i, (got, want) in enumerate(zip(columns.tolist(), plain)):
        assert _bits(got) == _bits(want), (path, i, got, want)


def _bits(value):
    """A value with its type, floats as their 64 bits (so -0.0 differs from 0.0 and NaN equals NaN)."""
    if isinstance(value, list):
        return [_bits(v) for v in value]
    if isinstance(value, float):
        return ("float", struct.pack("<d", value))
    return (type(value).__name__, value)


@pytest.mark.parametrize("channel", CHANNELS, ids=lambda c: c.topic)
def test_every_recorder_channel_decodes_to_the_general_decoders_values(channel):
    ch = _channel(message_class(channel), channel.topic)
    data = _messages(channel, 400, seed=len(channel.topic) + 1)
    columns = decode_columns(ch, data)
    assert columns is not None
    assert list(columns) == ["timestamp", "cycle"] + [f.name for f in channel.fields]
    _assert_same(columns, [decoder(ch)(d) for d in data])


def test_the_edge_values_are_there_to_compare():
    ch = _channel(message_class(ALL_DTYPES))
    columns = decode_columns(ch, _messages(ALL_DTYPES, 400, seed=2))
    floats = columns["s_float32"]
    assert np.any(floats == 0) and np.any(np.signbit(floats) & (floats == 0)) and np.any(np.isnan(floats))
    assert columns["s_int64"].min() < -(2**40) and columns["s_uint32"].max() > 2**31
    assert columns["s_bool"].any() and not columns["s_bool"].all()
    assert columns["timestamp"]["sec"].min() < 0 and columns["cycle"].max() == 2**62
    assert columns["r_int64"].shape == (400, 3) and columns["r_bool"].dtype == np.bool_


def test_varints_wider_than_their_field_read_as_protobuf_reads_them():
    cls = message_class(ALL_DTYPES)
    ch = _channel(cls)
    fields = cls.DESCRIPTOR.fields_by_name
    data = []
    for v in (2**40 + 5, 2**32 - 1, 2**63 + 7, 2**64 - 1, 2, 1):  # 32-bit fields keep the low bits, a bool is != 0
        body = b"".join(varint_bytes(fields[name].number << 3) + varint_bytes(v)
                        for name in ("s_int8", "s_int32", "s_uint16", "s_uint32", "s_bool"))
        data.append(b"\x0a\x00" + body)
    columns = decode_columns(ch, data)
    assert columns is not None
    _assert_same(columns, [decoder(ch)(d) for d in data])


NESTED = {"timestamp": "time", "cycle": "cycle", "pose": {"p": ("repeated", "f8"), "gain": ("scalar", "f4"),
                                                          "inner": {"k": ("scalar", "i8")}},
          "count": ("scalar", "u8"), "flags": ("repeated", "b1"), "ticks": ("repeated", "i4")}


def _nested_class():
    def kind(node):
        return (node,) if isinstance(node, str) else (node[0], np.dtype(node[1]))

    return build_message_class("teleop.test.Nested", NESTED, kind)


def _nested_messages(cls, n: int, seed: int) -> list[bytes]:
    rng = np.random.default_rng(seed)

    def pick(options):
        return options[int(rng.integers(len(options)))]

    out = []
    for k in range(n):
        m = cls()
        m.timestamp.seconds = pick([-5, 0, 3, 2**40, -(2**62)])  # beyond int64 nanoseconds too
        m.timestamp.nanos = int(rng.integers(0, 10**9)) * (k % 3 > 0)
        m.cycle = k
        m.pose.p.extend(rng.choice([0.0, -0.0, np.nan, 1e300, -3.5], 3).tolist())
        m.pose.gain = pick([0.0, -0.0, 1.5])
        m.pose.inner.k = pick([0, -1, 2**62, -(2**63)])
        m.count = pick([0, 1, 2**64 - 1])
        m.flags.extend(rng.random(2) < 0.5)
        m.ticks.extend(rng.choice([0, -1, 2**31 - 1, -(2**31)], 4).tolist())
        out.append(m.SerializeToString())
    return out


def test_nested_messages_decode_as_dicts_of_columns():
    cls = _nested_class()
    ch = _channel(cls)
    data = _nested_messages(cls, 200, seed=5)
    columns = decode_columns(ch, data)
    assert columns is not None and isinstance(columns["pose"]["inner"], dict)
    _assert_same(columns, [decoder(ch)(d) for d in data])
    messages = [LogMessage(1, k, 10 * k, 10 * k, d) for k, d in enumerate(data)]
    _assert_same_table(ch, messages)
    assert "pose.inner.k" in build_table(ch, messages).columns


def _flat_channel_data():
    ch = _channel(message_class(ALL_DTYPES))
    return ch, _messages(ALL_DTYPES, 50, seed=7)


def _declines(ch, data) -> None:
    assert decode_columns(ch, data) is None


def test_a_truncated_message_declines():
    ch, data = _flat_channel_data()
    _declines(ch, data[:10] + [data[10][:-1]] + data[11:])


def test_an_extra_unknown_field_declines_though_protobuf_reads_the_message():
    ch, data = _flat_channel_data()
    extra = data[3] + b"\xf8\x07" + varint_bytes(5)  # field 127, a varint: unknown to the type
    assert decoder(ch)(extra) is not None
    _declines(ch, data[:3] + [extra] + data[4:])


def test_fields_out_of_order_or_repeated_decline():
    cls = message_class(ALL_DTYPES)
    ch = _channel(cls)
    m = cls(s_int8=3, s_int16=4)
    m.timestamp.seconds = 1
    assert m.SerializeToString() == b"\x0a\x02\x08\x01\x18\x03\x20\x04"  # the time, fields 3 and 4
    swapped = b"\x0a\x02\x08\x01\x20\x04\x18\x03"  # fields 4 then 3: protobuf reads it
    assert decoder(ch)(swapped)["s_int8"] == 3 and decode_columns(ch, [m.SerializeToString()]) is not None
    _declines(ch, [m.SerializeToString(), swapped])
    _declines(ch, [m.SerializeToString() + b"\x18\x05"])  # field 3 again: protobuf keeps the last


def test_a_row_of_varying_width_or_unpacked_declines():
    cls = message_class(ALL_DTYPES)
    ch = _channel(cls)
    a, b = cls(), cls()
    a.timestamp.seconds = b.timestamp.seconds = 1
    a.r_float32.extend([1.0, 2.0, 3.0])
    b.r_float32.extend([1.0, 2.0, 3.0])
    assert decode_columns(ch, [a.SerializeToString(), b.SerializeToString()])["r_float32"].shape == (2, 3)
    del b.r_float32[2]
    _declines(ch, [a.SerializeToString(), b.SerializeToString()])
    number = cls.DESCRIPTOR.fields_by_name["r_int64"].number
    packed = cls(r_int64=[1, 2, 3], timestamp={"seconds": 1}).SerializeToString()
    assert decode_columns(ch, [packed])["r_int64"].tolist() == [[1, 2, 3]]
    unpacked = b"\x0a\x02\x08\x01" + b"".join(varint_bytes(number << 3) + varint_bytes(v) for v in (1, 2, 3))
    assert decoder(ch)(unpacked)["r_int64"] == [1, 2, 3]  # legal, not packed
    _declines(ch, [unpacked])


def test_a_string_field_or_a_json_channel_declines():
    from teleop.rt.recorder import _blackbox_class

    box = _blackbox_class()
    _declines(_channel(box), [box(reason="x").SerializeToString()])
    json_channel = LogChannel(2, "/j", "json", "", "", None)
    _declines(json_channel, [json.dumps({"a": 1.0}).encode()])


def test_an_unusable_schema_declines():
    bad = LogChannel(3, "/bad", "protobuf", "test.Raw", "protobuf", None, b"\x00\x01")
    _declines(bad, [b""])


def _old_read_channels(path, topics):
    """read_channels as it was: read_log and the general decoder, message by message."""
    contents = LogContents()
    rows, times, decoders = {}, {}, {}
    for m in read_log(path, contents):
        ch = contents.channels[m.channel_id]
        if ch.topic not in topics:
            continue
        decode = decoders.setdefault(m.channel_id, decoder(ch))
        value = decode(m.data)
        if isinstance(value, dict):
            rows.setdefault(m.channel_id, []).append(value)
            times.setdefault(m.channel_id, []).append(m.log_time_ns)
    out = {}
    for cid, values in rows.items():
        columns = {"log_time_ns": np.array(times[cid], dtype=np.int64)}
        for name in values[0]:
            if name not in ("timestamp", "cycle"):
                columns[name] = np.array([v[name] for v in values], dtype=float)
        out[contents.channels[cid].topic] = columns
    return out


def _assert_same_channels(got: dict, want: dict) -> None:
    assert sorted(got) == sorted(want)
    for topic, columns in want.items():
        assert list(got[topic]) == list(columns), topic
        for name, column in columns.items():
            assert got[topic][name].dtype == column.dtype and got[topic][name].shape == column.shape, (topic, name)
            assert got[topic][name].tobytes() == column.tobytes(), (topic, name)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("columns") / "run.mcap"
    write_cycles(path, n=300)
    return path


def test_read_channels_of_a_recording_gives_the_columns_it_gave_message_by_message(recording):
    contents, _ = load_all(recording)
    topics = {c.topic for c in contents.channels.values()}
    assert scan_topics(recording, topics) is not None  # read from the chunks, decoded in columns
    _assert_same_channels(demo_metrics.read_channels(recording, topics), _old_read_channels(recording, topics))
    wanted = {t for _, t, _ in demo_metrics.FROM_RECORDINGS.values()}
    _assert_same_channels(demo_metrics.read_channels(recording, wanted), _old_read_channels(recording, wanted))


def _old_build_table(channel, messages):
    by_path = {"log_time_ns": [], "sequence": []}
    undecodable, n = 0, 0
    decode = decoder(channel)
    for m in messages:
        message = decode(m.data)
        if not isinstance(message, dict):
            undecodable += 1
            continue
        row = {"log_time_ns": m.log_time_ns, "sequence": m.sequence}
        flatten(message, "", row)
        for path, value in row.items():
            by_path.setdefault(path, [None] * n).append(value)
        n += 1
        for column in by_path.values():
            if len(column) < n:
                column.append(None)
    return by_path, undecodable


def _assert_same_table(channel, messages):
    table = build_table(channel, messages)
    by_path, undecodable = _old_build_table(channel, messages)
    assert table.undecodable == undecodable
    assert [len(v) for v in table.columns.values()] == [len(v) for v in by_path.values()]
    for (name, got), want in zip(table.columns.items(), by_path.values()):
        assert [type(v) for v in got] == [type(v) for v in want], name
        assert repr(got) == repr(want), name  # repr: floats bit for bit, -0.0 and nan included


def test_log_tables_of_a_recording_are_those_built_message_by_message(recording):
    contents, messages = load_all(recording)
    for cid, msgs in messages_by_channel(messages).items():
        _assert_same_table(contents.channels[cid], msgs)


def test_log_tables_of_channels_it_declines_are_those_built_message_by_message(tmp_path):
    write_protobuf_node_log(tmp_path / "tf.mcap", 20, faults=[(5, "boom")], corrupt=2)  # strings; bad payloads
    write_json_channel(tmp_path / "j.mcap", "/node/j", [{"a": k * 0.5, "b": [k, -k]} for k in range(10)])
    for name in ("tf.mcap", "j.mcap"):
        contents, messages = load_all(tmp_path / name)
        for cid, msgs in messages_by_channel(messages).items():
            assert decode_columns(contents.channels[cid], [m.data for m in msgs]) is None
            _assert_same_table(contents.channels[cid], msgs)


def _edited_recording(tmp_path, recording, edit):
    """The recording's messages rewritten (uncompressed chunks) with edit(topic, k, data) -> data."""
    contents, messages = load_all(recording)
    out = tmp_path / "edited.mcap"
    with out.open("wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start(profile="", library="test")
        ids = {}
        for cid, ch in sorted(contents.channels.items()):
            sid = w.register_schema(ch.schema_name, ch.schema_encoding, ch.schema_data)
            ids[cid] = w.register_channel(ch.topic, ch.message_encoding, sid)
        for k, m in enumerate(messages):
            data = edit(contents.channels[m.channel_id].topic, k, m.data)
            w.add_message(ids[m.channel_id], m.log_time_ns, data, m.publish_time_ns, m.sequence)
        w.finish()
    return out


def test_read_channels_with_a_channel_it_declines_gives_the_general_decoders_columns(tmp_path, recording):
    topics = {t for _, t, _ in demo_metrics.FROM_RECORDINGS.values()}

    def extra_field(topic, k, data):  # an unknown field in one message of /slave/tool: protobuf reads it
        return data + b"\xf8\x07\x01" if topic == "/slave/tool" and k % 50 == 7 else data

    path = _edited_recording(tmp_path, recording, extra_field)
    assert scan_topics(path, topics) is not None
    _assert_same_channels(demo_metrics.read_channels(path, topics), _old_read_channels(path, topics))

    def truncated(topic, k, data):  # a message that does not decode: left out as before
        return data[:-3] if topic == "/slave/wrench" and k % 70 == 5 else data

    path = _edited_recording(tmp_path, recording, truncated)
    _assert_same_channels(demo_metrics.read_channels(path, topics), _old_read_channels(path, topics))


def test_a_file_the_scan_does_not_read_is_read_message_by_message(tmp_path):
    write_cycles(tmp_path / "run.mcap", n=3000)  # several chunks
    data = (tmp_path / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) // 2])  # a writer that died: read_log stops at the last whole chunk
    topics = {t for _, t, _ in demo_metrics.FROM_RECORDINGS.values()}
    assert scan_topics(cut, topics) is None
    got = demo_metrics.read_channels(cut, topics)
    assert got and _assert_same_channels(got, _old_read_channels(cut, topics)) is None


def test_the_scan_reads_messages_outside_chunks_and_lz4_chunks_as_read_log_does(tmp_path):
    cls = message_class(ALL_DTYPES)
    data = _messages(ALL_DTYPES, 30, seed=9)
    for chunked, compression in ((False, CompressionType.NONE), (True, CompressionType.LZ4)):
        stream = io.BytesIO()
        w = Writer(stream, use_chunking=chunked, compression=compression, chunk_size=200)
        w.start(profile="", library="test")
        ch = w.register_channel("/t", "protobuf", w.register_schema(cls.DESCRIPTOR.full_name, "protobuf",
                                                                   file_descriptor_set(cls)))
        for k, d in enumerate(data):
            w.add_message(ch, 1000 + k, d, 1000 + k, k)
        w.finish()
        path = tmp_path / f"t{chunked}.mcap"
        path.write_bytes(stream.getvalue())
        contents, found = scan_topics(path, {"/t"})
        assert found[ch] == (list(range(1000, 1030)), data)
        _assert_same_channels(demo_metrics.read_channels(path, {"/t"}), _old_read_channels(path, {"/t"}))


def test_a_channel_of_timestamps_keeps_their_field_names_as_the_general_decoder_does():
    from google.protobuf import timestamp_pb2

    cls = timestamp_pb2.Timestamp
    ch = _channel(cls)
    data = [cls(seconds=s, nanos=n).SerializeToString() for s, n in ((5, 7), (0, 0), (-3, 999_999_999))]
    columns = decode_columns(ch, data)
    assert list(columns) == ["seconds", "nanos"]  # only a Timestamp field is {sec, nsec}
    _assert_same(columns, [decoder(ch)(d) for d in data])
    _assert_same_table(ch, [LogMessage(1, k, k, k, d) for k, d in enumerate(data)])


def test_two_channels_of_one_topic_are_read_as_before(tmp_path):
    cls = message_class(ALL_DTYPES)
    data = _messages(ALL_DTYPES, 20, seed=11)
    path = tmp_path / "twice.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        sid = w.register_schema(cls.DESCRIPTOR.full_name, "protobuf", file_descriptor_set(cls))
        first, second = w.register_channel("/t", "protobuf", sid), w.register_channel("/t", "protobuf", sid)
        for k, d in enumerate(data):
            w.add_message(second if k < 5 else first, k, d, k, k)  # the second channel's messages come first
        w.finish()
    assert scan_topics(path, {"/t"}) is None
    _assert_same_channels(demo_metrics.read_channels(path, {"/t"}), _old_read_channels(path, {"/t"}))
