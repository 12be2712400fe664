"""An MCAP file's messages read straight out of its chunks, for bulk reads: `scan_topics` the data and log times
of some topics' channels (no object per message, none for the other channels), `scan_all` every message as the
LogMessage read_log would give (mcap_log.load_all), `scan_channels` every message as columns of its channel
(mcap_log.load_by_channel).

The file's records are read by mcap's own StreamReader (magic, record lengths, the data section's CRC), with
its chunks handed over whole; each chunk is decompressed as mcap does (zstd, lz4 or none), its CRC checked when
it has one, and its records walked with struct.unpack_from: a message record of a wanted channel gives its log
time and data, one of another known channel is stepped over, a schema or channel record is read by mcap's
record classes and taken as `mcap_log.read_log` takes it.

Both give None, and the caller reads the file message by message (read_log) instead, whenever the file is not
one read here exactly as read_log reads it: any error of the reader (a file that is not MCAP, truncated, a bad
CRC, an unknown compression), a chunk record that runs past its chunk or is shorter than its kind, a channel id
defined twice with different values; scan_topics also for a message of a channel not defined before it and for
two wanted channels of one topic.
"""

from __future__ import annotations

import struct
import zlib
from array import array
from io import BytesIO
from pathlib import Path

from teleop.rt.mcap_log import ChannelMessages, LogContents, LogMessage, take_record

_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x03, 0x04, 0x05
_RECORD = struct.Struct("<BQ")  # opcode, length of what follows
# a message record: opcode, length, channel id, sequence, log time (then the publish time, then the data)
_MESSAGE_RECORD = struct.Struct("<BQHIQ")
_FULL_MESSAGE_RECORD = struct.Struct("<BQHIQQ")  # and the publish time: 31 bytes, then the data
_MESSAGE_HEADER = 22  # bytes of a message record's content before its data


class _NotRead(Exception):
    """The file is not one read here as read_log reads it: read it message by message instead."""


def _decompressed(chunk) -> bytes:
    if chunk.compression == "zstd":
        import zstandard

        data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise _NotRead(f"compression {chunk.compression!r}")
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise _NotRead("chunk CRC")
    return data


class _Scan:
    """One read of a file: what read_log would put in `contents`, and the wanted channels' messages."""

    def __init__(self, topics: set[str]):
        self.topics = topics
        self.contents = LogContents()
        self.schemas: dict = {}
        self.found: dict[int, tuple[list[int], list[bytes]]] = {}  # channel id -> (log times, data)

    def take(self, record) -> None:
        """A record other than a message, as read_log takes it; a channel's id must keep its values."""
        from mcap.records import Channel

        before = self.contents.channels.get(record.id) if isinstance(record, Channel) else None
        take_record(record, self.contents, self.schemas)
        if isinstance(record, Channel):
            channel = self.contents.channels[record.id]
            if before is not None and before != channel:
                raise _NotRead(f"channel {record.id} defined twice")
            if channel.topic in self.topics:
                if any(self.contents.channels[c].topic == channel.topic for c in self.found if c != record.id):
                    raise _NotRead(f"two channels of topic {channel.topic}")  # which one a reader keeps: read_log's
                self.found.setdefault(record.id, ([], []))

    def message(self, channel_id: int, log_time: int, data: bytes) -> None:
        sink = self.found.get(channel_id)
        if sink is not None:
            sink[0].append(log_time)
            sink[1].append(data)
        elif channel_id not in self.contents.channels:
            raise _NotRead(f"a message of channel {channel_id} before its definition")

    def chunk(self, data: bytes) -> None:
        """The records of a decompressed chunk, as mcap's breakup_chunk reads them."""
        sinks = self._sinks()
        known = self.contents.channels
        message, pos, size = _MESSAGE_RECORD.unpack_from, 0, len(data)
        while pos < size:
            if pos + _MESSAGE_RECORD.size <= size:  # a message's fields (or any other record's first bytes)
                opcode, length, channel_id, _, log_time = message(data, pos)
                end = pos + 9 + length
                if opcode == _OP_MESSAGE and end <= size and length >= _MESSAGE_HEADER:
                    sink = sinks.get(channel_id)
                    if sink is not None:
                        sink[0](log_time)
                        sink[1](data[pos + 9 + _MESSAGE_HEADER:end])
                    elif channel_id not in known:
                        raise _NotRead(f"a message of channel {channel_id} before its definition")
                    pos = end
                    continue
            pos = self._other_record(data, pos, size)
            sinks = self._sinks()  # a channel record may have added one

    def chunk_messages(self, data: bytes, out: list) -> None:
        """Every message record of a decompressed chunk as a LogMessage onto `out`, as breakup_chunk reads them."""
        full, pos, size = _FULL_MESSAGE_RECORD.unpack_from, 0, len(data)
        append = out.append
        while pos < size:
            if pos + _FULL_MESSAGE_RECORD.size <= size:
                opcode, length, channel_id, sequence, log_time, publish_time = full(data, pos)
                end = pos + 9 + length
                if opcode == _OP_MESSAGE and end <= size and length >= _MESSAGE_HEADER:
                    append(LogMessage(channel_id, sequence, log_time, publish_time, data[pos + 31:end]))
                    pos = end
                    continue
            pos = self._other_record(data, pos, size)

    def chunk_channels(self, data: bytes, by_channel: dict, order) -> None:
        """Every message record of a decompressed chunk onto its channel's ChannelMessages in `by_channel`
        (made at its first message), its channel id onto `order`; as chunk_messages reads them."""
        full, pos, size = _FULL_MESSAGE_RECORD.unpack_from, 0, len(data)
        sinks = {cid: m.appenders() for cid, m in by_channel.items()}
        note = order.append
        while pos < size:
            if pos + _FULL_MESSAGE_RECORD.size <= size:
                opcode, length, channel_id, sequence, log_time, _ = full(data, pos)
                end = pos + 9 + length
                if opcode == _OP_MESSAGE and end <= size and length >= _MESSAGE_HEADER:
                    sink = sinks.get(channel_id)
                    if sink is None:
                        sink = sinks[channel_id] = by_channel.setdefault(channel_id, ChannelMessages()).appenders()
                    sink[0](log_time)
                    sink[1](sequence)
                    sink[2](data[pos + 31:end])
                    note(channel_id)
                    pos = end
                    continue
            pos = self._other_record(data, pos, size)

    def _sinks(self) -> dict:
        return {cid: (times.append, data.append) for cid, (times, data) in self.found.items()}

    def _other_record(self, data: bytes, pos: int, size: int) -> int:
        """A chunk record that is no well-formed message: a schema or channel is taken, others stepped over;
        the position after it."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Schema

        if pos + 9 > size:
            raise _NotRead("a chunk record header past the chunk's end")
        opcode, length = _RECORD.unpack_from(data, pos)
        end = pos + 9 + length
        if end > size or opcode == _OP_MESSAGE:
            raise _NotRead("a chunk record past the chunk's end, or a message shorter than its header")
        if opcode in (_OP_SCHEMA, _OP_CHANNEL):
            stream = ReadDataStream(BytesIO(data[pos + 9:end]))
            self.take((Schema if opcode == _OP_SCHEMA else Channel).read(stream))
            if stream.count != length:  # breakup_chunk reads on from where the record's fields end
                raise _NotRead("a schema or channel record with padding")
        return end


def _read(path: Path | str, scan: _Scan, chunk, message) -> bool:
    """The file's records through `scan` (chunk(data) for each decompressed chunk, message(record) for each
    message outside chunks); False at any error (the file is then read by read_log)."""
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader

    try:
        with Path(path).open("rb") as stream:
            for record in StreamReader(stream, emit_chunks=True, validate_crcs=True).records:
                if isinstance(record, Chunk):
                    chunk(_decompressed(record))
                elif isinstance(record, Message):
                    message(record)
                else:
                    scan.take(record)
    except Exception:  # noqa: BLE001 - any error of the reader: read_log says what it is, as it would have
        return False
    return True


def scan_topics(path: Path | str, topics: set[str]) -> tuple[LogContents, dict[int, tuple[list, list]]] | None:
    """(contents, {channel id: (log times [ns], message data)}) of the channels of `path` whose topic is in
    `topics`, messages in file order; None when the file is not read here (see the module docstring)."""
    scan = _Scan(topics)
    if not _read(path, scan, scan.chunk, lambda m: scan.message(m.channel_id, m.log_time, m.data)):
        return None
    return scan.contents, scan.found


def scan_all(path: Path | str) -> tuple[LogContents, list[LogMessage]] | None:
    """(contents, every message as a LogMessage in file order): what load_all gives, read from the chunks; None
    when the file is not read here (see the module docstring)."""
    scan, messages = _Scan(set()), []
    if not _read(path, scan, lambda data: scan.chunk_messages(data, messages), lambda m: messages.append(
            LogMessage(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data))):
        return None
    return scan.contents, messages


def scan_channels(path: Path | str) -> tuple[LogContents, dict[int, ChannelMessages], array] | None:
    """(contents, {channel id: its messages as columns, in file order}, every message's channel id in file
    order as array('H')): what load_by_channel gives, read from the chunks without an object per message; None
    when the file is not read here (see the module docstring)."""
    scan, by_channel, order = _Scan(set()), {}, array("H")

    def message(m) -> None:
        by_channel.setdefault(m.channel_id, ChannelMessages()).append(m.log_time, m.sequence, m.data)
        order.append(m.channel_id)

    if not _read(path, scan, lambda data: scan.chunk_channels(data, by_channel, order), message):
        return None
    return scan.contents, by_channel, order
