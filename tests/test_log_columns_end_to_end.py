"""`teleop log export` and `teleop log plot` with numpy columns from the decoder to the CSV text and the panels
give what the per-value implementations they replace gave (kept here as the reference): the same table values,
the same numeric columns bit for bit, the same CSV bytes and the same PNG bytes, on recordings made here with
NaN, -0.0, large integers (beyond int64 and beyond 64 bits), booleans, fields absent in some messages, text that
must be quoted, a JSON channel, channels the column decoder declines, and a whole lockstep recording."""

from __future__ import annotations

import csv
import io
import json
import struct

import numpy as np
import pytest
from log_files import PERIOD_NS, write_cycles, write_json_channel, write_protobuf_node_log
from mcap.writer import Writer

from teleop.rt import log_plot
from teleop.rt.csv_cells import column_cells, write_table
from teleop.rt.log_decode import UndecodableChannel
from teleop.rt.log_export import csv_name, export_csv
from teleop.rt.log_table import _column_name, build_table
from teleop.rt.mcap_log import load_all, messages_by_channel, select_channels
from teleop.rt.proto_types import build_message_class, file_descriptor_set
from tests.test_log_columns import NESTED, _nested_messages, _old_build_table


# --- the per-value implementations, as they were ---------------------------------------------------------------

def _old_columns(channel, messages) -> tuple[dict[str, list], int]:
    by_path, undecodable = _old_build_table(channel, messages)
    columns = {(p if p in ("log_time_ns", "sequence") else _column_name(channel, p)): v for p, v in by_path.items()}
    return columns, undecodable


def _old_numeric(values: list) -> np.ndarray | None:
    if any(isinstance(v, str) for v in values):
        return None
    return np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)


def _old_cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _old_csv(columns: dict[str, list]) -> str:
    out = io.StringIO(newline="")
    writer = csv.writer(out)
    writer.writerow(list(columns))
    writer.writerows([_old_cell(v) for v in row] for row in zip(*columns.values()))
    return out.getvalue()


def _old_export(path, out_dir) -> None:
    contents, messages = load_all(path)
    by_channel = messages_by_channel(messages)
    for channel in select_channels(contents, None):
        try:
            columns, _ = _old_columns(channel, by_channel.get(channel.channel_id, []))
        except UndecodableChannel:
            continue
        (out_dir / csv_name(channel.topic)).write_bytes(_old_csv(columns).encode())


def _old_panels_of(channel, columns: dict[str, list], t0_ns: int) -> list[log_plot.Panel]:
    t_s = (np.asarray(columns["log_time_ns"], dtype=np.int64) - t0_ns) / 1e9
    groups: dict = {}
    for name in columns:
        if name in ("log_time_ns", "sequence"):
            continue
        values = _old_numeric(columns[name])
        if values is None or log_plot._is_counter(values):
            continue
        group, label = log_plot._group(name)
        groups.setdefault(group, []).append((label if group else name, values))
    for lines in groups.values():
        log_plot._continuous_quaternion(lines)
    topic = channel.topic
    return [log_plot.Panel(f"{topic} {g}".strip() if g else topic, t_s, lines) for g, lines in groups.items()]


# --- recordings ------------------------------------------------------------------------------------------------

JSON_MESSAGES = [
    {"x": 1.5, "n": 2**70, "big": 2**63 + 1, "flag": True, "s": "plain", "both": 1, "nan": float("nan")},
    {"x": -0.0, "n": -(2**70), "big": 2**64 - 1, "flag": False, "s": 'a,"quoted"\r\nline', "both": 2.5,
     "nan": float("-inf"), "late": [1, 2]},
    "not an object",
    {"x": float("nan"), "n": 3, "big": 0, "flag": True, "s": "", "both": "text", "nan": 1e300},
    {"x": 1e16, "big": 7, "flag": False, "s": " lead", "both": None, "nan": 5e-324, "late": [3, None]},
]


def _write_protobuf(path, cls, data: list[bytes], topic="/nested") -> None:
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="tests")
        schema = w.register_schema(cls.DESCRIPTOR.full_name, "protobuf", file_descriptor_set(cls))
        ch = w.register_channel(topic, "protobuf", schema)
        for k, d in enumerate(data):
            w.add_message(ch, (2**62 if k == 3 else k * PERIOD_NS), d, k * PERIOD_NS, k)  # a late log time
        w.finish()


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    root = tmp_path_factory.mktemp("fast")
    write_cycles(root / "cycles.mcap", 300)
    write_json_channel(root / "json.mcap", "/node/json", JSON_MESSAGES)
    write_protobuf_node_log(root / "tf.mcap", 40, faults=[(5, "boom, at once"), (9, 'said "no"')], corrupt=2)
    cls = build_message_class("teleop.test.NestedEndToEnd", NESTED,  # a name of its own: one class per name
                              lambda node: (node,) if isinstance(node, str) else (node[0], np.dtype(node[1])))
    _write_protobuf(root / "nested.mcap", cls, _nested_messages(cls, 200, seed=7))
    return {name: root / f"{name}.mcap" for name in ("cycles", "json", "tf", "nested")}


def _tables(path):
    contents, messages = load_all(path)
    for cid, msgs in messages_by_channel(messages).items():
        yield contents.channels[cid], msgs


def _bits(values: list) -> list:
    return [(type(v).__name__, struct.pack("<d", v) if isinstance(v, float) else v) for v in values]


# --- the comparisons -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["cycles", "json", "tf", "nested"])
def test_tables_numeric_columns_and_csv_text_are_the_per_value_ones(recordings, name):
    for channel, msgs in _tables(recordings[name]):
        table = build_table(channel, msgs)
        want, undecodable = _old_columns(channel, msgs)
        assert table.undecodable == undecodable and table.names == list(want)
        assert list(table.columns) == list(want)
        for column, values in want.items():
            assert _bits(table.columns[column]) == _bits(values), (channel.topic, column)
            got, ref = table.numeric(column), _old_numeric(values)
            assert (got is None) == (ref is None), (channel.topic, column)
            if ref is not None:
                assert got.dtype == np.float64 and got.tobytes() == ref.tobytes(), (channel.topic, column)
        out = io.StringIO(newline="")
        write_table(out, table.names, [table.column(n) for n in table.names])
        assert out.getvalue() == _old_csv(want), channel.topic


def test_numeric_columns_are_kept_as_arrays_and_mixed_ones_as_lists(recordings):
    tables = {c.topic: build_table(c, m) for c, m in _tables(recordings["json"])}
    table = tables["/node/json"]
    kept = {n: type(table.column(n)) for n in table.names}
    assert kept["log_time_ns"] is np.ndarray and kept["sequence"] is np.ndarray
    assert table.column("big").dtype == np.uint64  # beyond int64, within 64 bits
    assert table.column("flag").dtype == np.bool_ and table.column("x").dtype == np.float64
    assert kept["n"] is list  # beyond 64 bits: Python's integers
    assert kept["both"] is list and kept["s"] is list and kept["late[0]"] is list  # mixed, text, absent
    assert table.numeric("both") is None and table.numeric("flag").tolist() == [1.0, 0.0, 1.0, 0.0]
    nested = next(build_table(c, m) for c, m in _tables(recordings["nested"]))
    assert isinstance(nested.column("timestamp_ns"), list)  # seconds of 2**40: beyond 64-bit nanoseconds
    assert all(isinstance(nested.column(n), np.ndarray) for n in nested.names if n != "timestamp_ns")
    assert np.shares_memory(nested.numeric("pose.p[0]"), nested.column("pose.p[0]"))  # float64: no copy
    with pytest.raises(ValueError):
        nested.numeric("pose.p[0]")[0] = 1.0  # read-only: the table's own values


@pytest.mark.parametrize("name", ["cycles", "json", "tf", "nested"])
def test_export_writes_the_bytes_the_per_value_export_wrote(recordings, name, tmp_path):
    export_csv(recordings[name], tmp_path / "new")
    (tmp_path / "old").mkdir()
    _old_export(recordings[name], tmp_path / "old")
    files = sorted(p.name for p in (tmp_path / "old").iterdir())
    assert files and sorted(p.name for p in (tmp_path / "new").iterdir()) == files
    for f in files:
        assert (tmp_path / "new" / f).read_bytes() == (tmp_path / "old" / f).read_bytes(), f


def test_text_cells_are_quoted_as_the_csv_writer_quotes_them():
    texts = [chr(c) for c in range(0x2100) if not 0xD800 <= c < 0xE000] + ["", ",", '"', '""', "a\r\nb", " x ", "é,ü"]
    cells = [f"a{t}b" for t in texts] + texts
    want = io.StringIO(newline="")
    csv.writer(want).writerows([c, 1] for c in cells)
    got = io.StringIO(newline="")
    write_table(got, ["h"], [cells, np.ones(len(cells), np.int64)])
    assert got.getvalue() == "h\r\n" + want.getvalue()


def test_numbers_are_formatted_as_repr_and_str_of_their_python_values():
    rng = np.random.default_rng(11)
    floats = np.concatenate([rng.standard_normal(3000) * 10.0 ** rng.integers(-30, 30, 3000),
                             rng.integers(0, 2**64, 3000, dtype=np.uint64).view(np.float64),  # any bits
                             [0.0, -0.0, np.nan, -np.nan, np.inf, -np.inf, 1e16, 1e-5, 1e-4, 5e-324, 0.1]])
    repeated = np.repeat(np.concatenate([floats[:40], floats[-11:]]), 40)  # -0.0 beside 0.0, NaNs of two signs
    with np.errstate(over="ignore", invalid="ignore"):
        single = floats.astype(np.float32)
    for column in (floats, repeated, single):
        assert column_cells(column) == [_old_cell(v) for v in column.tolist()]
    for dtype in (np.int8, np.int32, np.int64, np.uint32, np.uint64):
        info = np.iinfo(dtype)
        ints = np.concatenate([np.array([info.min, info.max, 0], dtype),
                               rng.integers(info.min, info.max, 500, dtype=dtype)])
        assert ints.dtype == dtype and column_cells(ints) == [_old_cell(v) for v in ints.tolist()]
    bools = rng.random(100) < 0.5
    assert column_cells(bools) == [_old_cell(v) for v in bools.tolist()]
    assert column_cells(floats[::3]) == [_old_cell(v) for v in floats[::3].tolist()]  # a strided view


def test_panels_are_the_per_value_panels(recordings):
    for name in ("cycles", "tf", "json", "nested"):
        for channel, msgs in _tables(recordings[name]):
            try:
                table = build_table(channel, msgs)
            except UndecodableChannel:
                continue
            got = log_plot.panels_of(table, 123)
            want = _old_panels_of(channel, _old_columns(channel, msgs)[0], 123)
            assert [p.title for p in got] == [p.title for p in want], channel.topic
            for a, b in zip(got, want):
                assert a.t_s.tobytes() == b.t_s.tobytes()
                assert [lb for lb, _ in a.lines] == [lb for lb, _ in b.lines]
                assert all(np.asarray(x).tobytes() == y.tobytes() for (_, x), (_, y) in zip(a.lines, b.lines))


@pytest.mark.parametrize("name", ["cycles", "tf"])
def test_plot_png_is_the_one_drawn_from_the_per_value_panels(recordings, name, tmp_path, monkeypatch):
    new = log_plot.plot_log(recordings[name], tmp_path / "new.png")
    tables = {c.channel_id: _old_columns(c, m)[0] for c, m in _tables(recordings[name])}
    monkeypatch.setattr(log_plot, "panels_of", lambda t, t0: _old_panels_of(t.channel, tables[t.channel.channel_id],
                                                                             t0))
    old = log_plot.plot_log(recordings[name], tmp_path / "old.png")
    assert new == {**old, "out": new["out"]}
    assert (tmp_path / "new.png").read_bytes() == (tmp_path / "old.png").read_bytes()
    if name == "tf":
        contents, messages = load_all(recordings[name])
        faults = [m for m in messages if contents.channels[m.channel_id].topic == "/node/faults"]
        assert new["fault_marks"] == len(faults) == 2


# --- the messages read by channel ------------------------------------------------------------------------------

def _write_marked(path, chunked: bool) -> None:
    """Data, a fault channel and a black box interleaved (two marked channels), a message of an undefined channel
    the earliest of all, log times out of file order."""
    with path.open("wb") as f:
        w = Writer(f, use_chunking=chunked, chunk_size=700)
        w.start(profile="", library="tests")
        data, fault, box = (w.register_channel(t, "json", 0) for t in ("/node/state", "/node/faults", "/blackbox"))
        for k in range(60):
            ch = box if k % 7 == 3 else fault if k % 5 == 1 else data
            w.add_message(ch, (60 - k) * PERIOD_NS if k % 11 == 0 else k * PERIOD_NS, json.dumps({"v": k}).encode(),
                          0, k)
        w.add_message(99, 5, b"{}", 0, 0)
        w.finish()


@pytest.mark.parametrize("chunked", [True, False])
def test_messages_by_channel_and_fault_marks_are_those_of_load_all(tmp_path, chunked):
    from teleop.rt.mcap_log import load_by_channel

    path = tmp_path / "marked.mcap"
    _write_marked(path, chunked)
    contents, messages = load_all(path)
    by_contents, by_channel, order = load_by_channel(path)
    assert by_contents == contents and list(order) == [m.channel_id for m in messages]
    assert {cid: (m.log_time_ns, m.sequence, m.data) for cid, m in by_channel.items()} == {
        cid: ([m.log_time_ns for m in ms], [m.sequence for m in ms], [m.data for m in ms])
        for cid, ms in messages_by_channel(messages).items()}
    t0_ns = min(m.log_time_ns for m in messages)
    want = [(m.log_time_ns - t0_ns) / 1e9 for m in messages
            if m.channel_id in contents.channels and contents.channels[m.channel_id].topic != "/node/state"]
    assert log_plot._marks(by_contents, by_channel, order, t0_ns) == want and len(want) == 9 + 11
    assert log_plot.plot_log(path, tmp_path / "p.png")["fault_marks"] == len(want)


def test_a_truncated_recording_is_read_by_channel_as_load_all_reads_it(tmp_path):
    from teleop.rt.mcap_log import load_by_channel

    write_cycles(tmp_path / "whole.mcap", 100)
    (tmp_path / "cut.mcap").write_bytes((tmp_path / "whole.mcap").read_bytes()[:-3000])
    contents, messages = load_all(tmp_path / "cut.mcap")
    by_contents, by_channel, order = load_by_channel(tmp_path / "cut.mcap")
    assert contents.truncated and by_contents == contents and messages
    assert list(order) == [m.channel_id for m in messages]
    assert {cid: m.data for cid, m in by_channel.items()} == {
        cid: [m.data for m in ms] for cid, ms in messages_by_channel(messages).items()}
