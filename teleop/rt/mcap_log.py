"""Any MCAP recording read generically: its channels, schemas, metadata and messages, in file order.

Nothing here knows the topics of `teleop.rt.recording`: `teleop log` works on the recordings `teleop sim` writes
and on any future node recording alike. The file is read linearly (mcap's StreamReader), so a recording whose
writer died before the summary (a crashed node) still gives every message up to the last complete chunk; such a
file is reported as truncated rather than refused. A file that is not MCAP at all, or is unreadable, raises
LogFileError with one line naming the path and what was wrong.
"""

from __future__ import annotations

import json
from array import array
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from teleop.errors import TeleopError


class LogFileError(TeleopError):
    """A recording is missing, unreadable or not an MCAP file (raised before any figure is reported)."""


@dataclass(frozen=True)
class LogChannel:
    """One channel of a recording; `schema` is the parsed JSON Schema for jsonschema channels, else None;
    `schema_data` the schema record's bytes as stored (a protobuf FileDescriptorSet, ...)."""

    channel_id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema: dict | None
    schema_data: bytes = field(default=b"", repr=False)


@dataclass(frozen=True)
class LogMessage:
    channel_id: int
    sequence: int
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class ChannelMessages:
    """One channel's messages as columns, in file order: log times [ns], sequence numbers, payloads."""

    log_time_ns: list[int] = field(default_factory=list)
    sequence: list[int] = field(default_factory=list)
    data: list[bytes] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.data)

    def append(self, log_time_ns: int, sequence: int, data: bytes) -> None:
        self.log_time_ns.append(log_time_ns)
        self.sequence.append(sequence)
        self.data.append(data)

    def appenders(self) -> tuple:
        """The three columns' bound append methods (log time, sequence, data), for a reader's inner loop."""
        return self.log_time_ns.append, self.sequence.append, self.data.append

    @classmethod
    def of(cls, messages: list[LogMessage]) -> ChannelMessages:
        return cls([m.log_time_ns for m in messages], [m.sequence for m in messages], [m.data for m in messages])


@dataclass
class LogContents:
    """What a linear read of the file found besides the messages."""

    channels: dict[int, LogChannel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)  # metadata record name -> its map
    attachments: list[tuple[str, int, int]] = field(default_factory=list)  # (name, log_time_ns, size_bytes)
    truncated: str | None = None  # why the read stopped early (a file without its end), else None


def _parse_schema(encoding: str, data: bytes) -> dict | None:
    if encoding != "jsonschema":
        return None
    try:
        schema = json.loads(data)
    except ValueError:
        return None
    return schema if isinstance(schema, dict) else None


def read_log(path: Path | str, contents: LogContents) -> Iterator[LogMessage]:
    """Every message of `path` in file order; fills `contents` (channels, metadata, attachments) as it goes.

    Raises LogFileError for a missing file or one that is not MCAP; a file that ends early stops the iteration
    and sets `contents.truncated`.
    """
    from mcap.exceptions import EndOfFile
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    path = Path(path)
    try:
        stream = path.open("rb")
    except OSError as exc:
        raise LogFileError(f"{path}: cannot open ({exc.strerror}); give the path of a .mcap recording") from None
    schemas: dict = {}
    with stream:
        records = StreamReader(stream, validate_crcs=True).records
        n_read = 0
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except EndOfFile:
                if n_read == 0:
                    raise LogFileError(f"{path}: empty or not an MCAP file (no MCAP header)") from None
                contents.truncated = "the file ends before its footer (the writer did not finish)"
                return
            except Exception as exc:  # bad magic, CRC, record length; struct, zstd and lz4 errors on garbage
                if n_read == 0:
                    raise LogFileError(f"{path}: not an MCAP file ({type(exc).__name__}: {exc})") from None
                contents.truncated = f"unreadable after {n_read} records ({type(exc).__name__}: {exc})"
                return
            n_read += 1
            if isinstance(record, Message):
                yield LogMessage(record.channel_id, record.sequence, record.log_time, record.publish_time,
                                 record.data)
            else:
                take_record(record, contents, schemas)


def take_record(record, contents: LogContents, schemas: dict) -> None:
    """What a record other than a message adds to `contents` (schemas: id -> Schema record, kept for the
    channels that name them)."""
    from mcap.records import Attachment, Channel, Metadata, Schema

    if isinstance(record, Schema):
        schemas[record.id] = record
    elif isinstance(record, Channel):
        schema = schemas.get(record.schema_id)
        contents.channels[record.id] = LogChannel(
            record.id, record.topic, record.message_encoding,
            schema.name if schema else "", schema.encoding if schema else "",
            _parse_schema(schema.encoding, schema.data) if schema else None,
            bytes(schema.data) if schema else b"")
    elif isinstance(record, Metadata):
        contents.metadata[record.name] = dict(record.metadata)
    elif isinstance(record, Attachment):
        contents.attachments.append((record.name, record.log_time, len(record.data)))


def load_all(path: Path | str) -> tuple[LogContents, list[LogMessage]]:
    """The whole file at once (for plotting and export, which need every message anyway): read from its chunks
    (teleop.rt.mcap_scan.scan_all), or message by message (read_log) where that declines; the same result."""
    from teleop.rt.mcap_scan import scan_all

    scanned = scan_all(path)
    if scanned is not None:
        return scanned
    contents = LogContents()
    messages = list(read_log(path, contents))
    return contents, messages


def load_by_channel(path: Path | str) -> tuple[LogContents, dict[int, ChannelMessages], array]:
    """load_all's result grouped by channel: (contents, {channel id: its messages as columns, in file order},
    every message's channel id in file order as array('H')); read from the chunks without an object per message
    (teleop.rt.mcap_scan.scan_channels), or from load_all's messages where that declines."""
    from teleop.rt.mcap_scan import scan_channels

    scanned = scan_channels(path)
    if scanned is not None:
        return scanned
    contents, messages = load_all(path)
    by_channel: dict[int, ChannelMessages] = {}
    for m in messages:
        by_channel.setdefault(m.channel_id, ChannelMessages()).append(m.log_time_ns, m.sequence, m.data)
    return contents, by_channel, array("H", [m.channel_id for m in messages])


def json_metadata_value(text: str):
    """A metadata value as `teleop.rt.recording` writes it (JSON text), or the text itself."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def select_channels(contents: LogContents, names: list[str] | None) -> list[LogChannel]:
    """The channels named (a topic, with or without its leading "/"; commas separate names too), in file order;
    all channels when `names` is empty or None. An unknown name raises LogFileError listing the topics there."""
    channels = sorted(contents.channels.values(), key=lambda c: c.channel_id)
    wanted = [n.strip() for name in (names or []) for n in name.split(",") if n.strip()]
    if not wanted:
        return channels
    by_topic = {c.topic: c for c in channels}
    by_topic.update({c.topic.lstrip("/"): c for c in channels if c.topic.lstrip("/") not in by_topic})
    unknown = [n for n in wanted if n not in by_topic]
    if unknown:
        raise LogFileError(f"--channels: no channel {', '.join(map(repr, unknown))} in this recording; "
                           f"available: {', '.join(c.topic for c in channels) or '(none)'}")
    chosen = {by_topic[n].channel_id for n in wanted}
    return [c for c in channels if c.channel_id in chosen]


def messages_by_channel(messages: list[LogMessage]) -> dict[int, list[LogMessage]]:
    out: dict[int, list[LogMessage]] = {}
    for m in messages:
        out.setdefault(m.channel_id, []).append(m)
    return out
