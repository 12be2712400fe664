"""load_all read from the chunks (teleop.rt.mcap_scan.scan_all) gives what read_log gives message by message:
the same messages in the same order (channel, sequence, times, data) and the same contents (channels, metadata,
attachments), over the recordings `teleop log` is tested on; a file it declines is read by read_log."""

from __future__ import annotations

import io

import pytest
from log_files import PERIOD_NS, write_cycles, write_node_log, write_protobuf_node_log
from mcap.writer import CompressionType, Writer

from teleop.rt.mcap_log import LogContents, LogFileError, load_all, read_log
from teleop.rt.mcap_scan import scan_all


def _by_read_log(path):
    contents = LogContents()
    return contents, list(read_log(path, contents))


def _assert_same(got, want) -> None:
    (c1, m1), (c2, m2) = got, want
    assert m1 == m2  # LogMessage is a dataclass: field for field
    assert c1 == c2


def _files(d):
    write_cycles(d / "run.mcap", n=120)
    times = [k * PERIOD_NS for k in range(50)]
    write_node_log(d / "node.mcap", list(range(50)), times, faults=[(times[7], {"code": 3})], black_boxes=[times[9]],
                   attachment="box.bin", binary_messages=4, metadata={"side": "slave"})
    write_protobuf_node_log(d / "tf.mcap", 30, faults=[(5, "boom")], corrupt=2)
    for chunked, compression, name in ((False, CompressionType.NONE, "flat"), (True, CompressionType.LZ4, "lz4")):
        stream = io.BytesIO()
        w = Writer(stream, use_chunking=chunked, compression=compression, chunk_size=300)
        w.start(profile="", library="test")
        ch = w.register_channel("/t", "json", 0)
        for k in range(40):
            w.add_message(ch, 1000 + k, b'{"k": %d}' % k, 2000 + k, k)
        w.add_metadata("/m", {"a": "1"})
        w.finish()
        (d / f"{name}.mcap").write_bytes(stream.getvalue())
    return ["run.mcap", "node.mcap", "tf.mcap", "flat.mcap", "lz4.mcap"]


def test_scan_all_gives_what_read_log_gives(tmp_path):
    for name in _files(tmp_path):
        scanned = scan_all(tmp_path / name)
        assert scanned is not None, name
        assert scanned[1], name
        _assert_same(scanned, _by_read_log(tmp_path / name))
        _assert_same(load_all(tmp_path / name), _by_read_log(tmp_path / name))


def test_a_truncated_or_foreign_file_is_read_by_read_log(tmp_path):
    write_cycles(tmp_path / "run.mcap", n=3000)  # several chunks: the first ones whole in the cut file
    data = (tmp_path / "run.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[:len(data) // 2])
    assert scan_all(tmp_path / "cut.mcap") is None
    got = load_all(tmp_path / "cut.mcap")
    assert got[0].truncated and got[1]
    _assert_same(got, _by_read_log(tmp_path / "cut.mcap"))
    (tmp_path / "text.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(LogFileError, match="not an MCAP file"):
        load_all(tmp_path / "text.mcap")
