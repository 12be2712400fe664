"""The recorder process: a side's loop hands it one fixed-size record per cycle through a shared-memory ring
(teleop.rt.record_ring), and it encodes them as protobuf and writes MCAP, off the loop's process.

What a message keeps of each value is the schema's (teleop.controllers.telemetry_schema): floats as float32 to
their unit's step, an on-change channel only in the cycles where its values changed; teleop.rt.record_reader
reads every cycle's record back.

The loop's side (`Recorder`) only copies the record into the ring (`push`, never blocking; a full ring drops
the record and counts it, and the stop's report says why: RecorderStats.loss_reason). The recorder process
reads the ring every POLL_S and encodes what it holds in batches, each channel's messages at once
(teleop.rt.proto_batch, teleop.rt.mcap_bulk); when it is behind by more than a batch it first takes all the
ring holds into its own backlog (a copy: a recorder given little CPU still empties the ring). At a fault (`fault(reason, cycle)`) the recorder first writes everything the loop
pushed before it, then the black box: the last `black_box_cycles` cycles on the same channels in their own file
`<recording>.blackbox-<cycle>.mcap`, with a `/blackbox` message giving the reason and the cycle range, and the
same `/blackbox` message in the recording. `stop()` drains the ring, finishes the file and returns the counts:
after a normal run `records == cycles` and `dropped == 0`. When the loop's process dies without stopping it
(SIGKILL, the OOM killer), the recorder sees it orphaned, writes what was pushed, finishes the file and exits,
so that a crashed node leaves a readable recording and no process behind.

Live view (off by default): with `live="HOST:PORT"` the recorder process also serves the same channels through
the Foxglove SDK's WebSocket server (protocol foxglove.websocket.v1), which the Foxglove app connects to.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop.controllers.telemetry_schema import TelemetryChannel, TelemetrySchema, key, quantised
from teleop.errors import TeleopError
from teleop.rt.mcap_bulk import BulkWriter
from teleop.rt.proto_batch import BatchEncoder, Header
from teleop.rt.proto_types import INDEXES, WRITER_OPTIONS, build_message_class, file_descriptor_set
from teleop.rt.record_ring import RecordRing

BLACKBOX_TOPIC = "/blackbox"
TELEMETRY_METADATA = "/telemetry"
_TIME, _CYCLE = object(), object()
# The recorder's sleep once it has drained the ring: it then encodes ~100 records at a time. Each wake-up and
# batch has a fixed cost (about 0.5 ms of numpy calls): at 2 ms the recorder took several times the CPU per record
# (README, "Recording"). It bounds how late a fault's black box is begun. With the live view on, LIVE_POLL_S: the
# app's plots move at 100 Hz, and a client's close handshake was seen to wait for its 10 s timeout when the
# recorder slept 50 ms or more between its sends (foxglove-sdk 0.30).
POLL_S = 0.1
LIVE_POLL_S = 0.01
# the recorder's own backlog (teleop.rt.recorder._Spill) holds this many rings' worth of records
SPILL_RING_FACTOR = 8
_BATCH = 512


class RecorderError(TeleopError):
    """The recorder process could not start, write its file or stop in time."""


@dataclass(frozen=True)
class RecorderStats:
    records: int  # cycles written to the recording
    cycles: int  # cycles the loop pushed (written + dropped)
    dropped: int  # records the full ring refused
    black_boxes: tuple[str, ...]  # files written at faults
    backlog_max: int = 0  # the most records not yet written when the recorder came to read (its longest lag)
    ring_cycles: int = 0  # the ring's capacity

    @property
    def loss_reason(self) -> str:
        """Why records were lost ("" when none were)."""
        if self.dropped == 0:
            return ""
        return (f"{self.dropped} records dropped: the record ring ({self.ring_cycles} cycles, "
                "node.recording.ring_cycles) was full: the recorder process got no CPU for that long, or its own "
                f"backlog ({SPILL_RING_FACTOR} rings) was full")


# ---- message types from a schema ------------------------------------------------------------------------------

def _kind(node) -> tuple:
    if node is _TIME:
        return ("time",)
    if node is _CYCLE:
        return ("cycle",)
    if isinstance(node, str):
        return ("string",)
    dtype = np.dtype(np.float32) if node.dtype.startswith("float") else np.dtype(node.dtype)  # see quantised()
    return ("repeated" if node.shape else "scalar", dtype)


def message_class(channel: TelemetryChannel):
    layout = {"timestamp": _TIME, "cycle": _CYCLE} | {f.name: f for f in channel.fields}
    return build_message_class(channel.schema_name, layout, _kind)


def _blackbox_class():
    return build_message_class("teleop.BlackBox", {"timestamp": _TIME, "reason": "", "fault_cycle": _CYCLE,
                                                   "first_cycle": _CYCLE, "last_cycle": _CYCLE}, _kind)


class _Channel:
    """One channel's writing state: its id, its batch encoder, its live channel, and (on-change channels) the
    bytes of the values it recorded last."""

    def __init__(self, ch: TelemetryChannel, channel_id: int, live):
        self.channel_id, self.encoder, self.live = channel_id, BatchEncoder(ch), live
        self.on_change = ch.on_change
        self.slots = [(key(ch, f), f.dtype.startswith("float"), f.step) for f in ch.fields]
        self.last: np.ndarray | None = None  # on-change: the recorded values' bytes of the last cycle seen

    def changed(self, records: np.ndarray) -> np.ndarray | None:
        """The indexes of the batch's records to write (None: every one); an on-change channel's are those whose
        recorded values differ from the record before (the batch's first against the last one seen)."""
        if not self.on_change:
            return None
        n = len(records)
        rows = np.concatenate([np.ascontiguousarray(quantised(records[name], step) if is_float else records[name])
                               .reshape(n, -1).view(np.uint8).reshape(n, -1) for name, is_float, step in self.slots],
                              axis=1)
        before = np.concatenate([rows[:1] if self.last is None else self.last, rows[:-1]])
        differs = (rows != before).any(axis=1)
        if self.last is None:
            differs[0] = True
        self.last = rows[-1:].copy()
        return np.flatnonzero(differs)


class _Encoder:
    """Writes records to one MCAP file: a message per channel per record (an on-change channel's only when its
    values changed), log time the record's t_ns, sequence its cycle, in cycle order and within a cycle in the
    schema's channel order. Each channel's messages of a batch are serialised at once (teleop.rt.proto_batch) and
    the batch's messages appended to the file at once (teleop.rt.mcap_bulk)."""

    def __init__(self, schema: TelemetrySchema, classes: dict, blackbox_class, stream, metadata: dict[str, str],
                 live_context=None):
        from mcap.writer import Writer

        self.writer = Writer(stream, index_types=INDEXES, **WRITER_OPTIONS)
        self.writer.start(profile="", library="teleop.rt.recorder")
        self.channels = []
        for ch in schema.channels:
            cls = classes[ch.topic]
            sid = self.writer.register_schema(cls.DESCRIPTOR.full_name, "protobuf", file_descriptor_set(cls))
            cid = self.writer.register_channel(ch.topic, "protobuf", sid)
            self.channels.append(_Channel(ch, cid, _live_channel(live_context, ch.topic, cls)))
        sid = self.writer.register_schema("teleop.BlackBox", "protobuf", file_descriptor_set(blackbox_class))
        self.blackbox_channel = self.writer.register_channel(BLACKBOX_TOPIC, "protobuf", sid)
        self.blackbox_class = blackbox_class
        self.writer.add_metadata(TELEMETRY_METADATA, metadata)
        self.bulk = BulkWriter(self.writer)
        self.channel_ids = np.array([c.channel_id for c in self.channels], np.uint16)
        self.live = any(c.live is not None for c in self.channels)
        self.records = 0

    def write(self, records: np.ndarray) -> None:
        n, k = len(records), len(self.channels)
        if n == 0:
            return
        buffers, keys, starts, lengths = [], [], [], []
        base = 0
        header = Header(records)  # every channel's timestamp and cycle
        for c_index, c in enumerate(self.channels):
            rows = c.changed(records)
            if rows is not None and len(rows) == 0:
                continue
            if rows is None:
                buffer, offsets = c.encoder.encode(records, header)
            else:
                buffer, offsets = c.encoder.encode(records[rows], header.rows(rows))
            buffers.append(buffer)
            starts.append(base + offsets[:-1])
            lengths.append(np.diff(offsets))
            base += len(buffer)
            keys.append((np.arange(n) if rows is None else rows) * k + c_index)  # cycle-major, then channel order
        keys = np.concatenate(keys)
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        row, c_of = keys // k, keys % k
        data = np.frombuffer(b"".join(buffers), np.uint8)
        starts, lengths = np.concatenate(starts)[order], np.concatenate(lengths)[order]
        t_ns = records["t_ns"][row]
        self.bulk.add_messages(self.channel_ids[c_of], t_ns, records["cycle"][row], data, starts, lengths)
        if self.live:
            for c_index, t, a, m in zip(c_of.tolist(), t_ns.tolist(), starts.tolist(), lengths.tolist()):
                live = self.channels[c_index].live
                if live is not None:
                    live.log(data[a:a + m].tobytes(), log_time=t)
        self.records += n

    def blackbox(self, reason: str, fault_cycle: int, first: tuple, last: tuple) -> None:
        """The /blackbox message: the reason and the cycle range (first and last are (cycle, t_ns))."""
        m = self.blackbox_class(reason=reason, fault_cycle=fault_cycle, first_cycle=first[0], last_cycle=last[0])
        m.timestamp.seconds, m.timestamp.nanos = divmod(last[1], 1_000_000_000)
        self.writer.add_message(self.blackbox_channel, last[1], m.SerializeToString(), last[1], fault_cycle)

    def finish(self, info: dict[str, str]) -> None:
        self.writer.add_metadata("/recorder", info)
        self.writer.finish()


def _live_channel(context, topic: str, cls):
    if context is None:
        return None
    import foxglove

    schema = foxglove.Schema(name=cls.DESCRIPTOR.full_name, encoding="protobuf", data=file_descriptor_set(cls))
    return foxglove.Channel(topic, schema=schema, message_encoding="protobuf", context=context)


def parse_live(text: str) -> tuple[str, int]:
    """HOST:PORT of the live view (port 0: any free port; an IPv6 host in brackets, [::1]:8765, or bare, ::1:8765);
    (host without brackets, port); ValueError naming --live otherwise."""
    host, sep, port = str(text).rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise ValueError(f"--live {text!r}: HOST:PORT wanted, e.g. 127.0.0.1:8765 or [::1]:8765 (port 0..65535)")
    return host, int(port)


def check_live(text: str, what: str) -> None:
    """Bind the live view's address and release it, as its server binds (SO_REUSEADDR: a port a finished run
    left in TIME_WAIT is free to it); ConfigError naming `what` (the option or key that gave it) when the host
    does not resolve or the address cannot be served on (a port another process holds, an address not this
    host's). The recorder process, which serves it, would otherwise find out only once started."""
    import socket

    from teleop.errors import ConfigError

    host, port = parse_live(text)
    try:
        family, _, _, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                                      flags=socket.AI_PASSIVE)[0]
    except socket.gaierror as exc:
        raise ConfigError(f"{what}: host {host!r} does not resolve ({exc.strerror})") from None
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(address)
        except OSError as exc:
            where = f"port {port}" if port else "a free port"
            raise ConfigError(f"{what}: cannot serve on {host}, {where}: {exc.strerror or exc}") from None


def live_url(host: str, port: int) -> str:
    """The WebSocket URL a client opens for the live view at host:port (an IPv6 host in brackets)."""
    return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"


def _metadata(schema: TelemetrySchema) -> dict[str, str]:
    """The schema as the recording states it: each field's dtype, shape, unit, doc and recorded step (null: kept
    exactly, or float32 only), each channel's schema name and whether it is on-change (read_records rebuilds the
    records from these)."""
    return {"side": schema.side,
            "fields": json.dumps({key(c, f): {"dtype": f.dtype, "shape": list(f.shape), "unit": f.unit, "doc": f.doc,
                                              "step": f.step} for c in schema.channels for f in c.fields}),
            "channels": json.dumps({c.topic: {"schema_name": c.schema_name, "on_change": c.on_change}
                                    for c in schema.channels})}


def write_records(schema: TelemetrySchema, records: np.ndarray, path: Path | str,
                  metadata: dict[str, dict[str, str]] | None = None) -> int:
    """Records of `schema` (a structured array, one per cycle, with at least the schema's fields) to an MCAP file
    as the recorder process writes them, in this process (for runs with no loop to protect: the lockstep
    simulation); `metadata`: further metadata records (name -> {key: text}). Returns the records."""
    classes = {ch.topic: message_class(ch) for ch in schema.channels}
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    with tmp.open("wb") as stream:
        encoder = _Encoder(schema, classes, _blackbox_class(), stream, _metadata(schema))
        for name, values in (metadata or {}).items():
            encoder.writer.add_metadata(name, values)
        for b0 in range(0, len(records), _BATCH):
            encoder.write(records[b0:b0 + _BATCH])
        n = str(len(records))
        encoder.finish({"records": n, "cycles": n, "dropped": "0"})
    os.replace(tmp, path)
    return len(records)


# ---- the process ----------------------------------------------------------------------------------------------

class _Spill:
    """The recorder's own FIFO of records taken out of the shared ring and not yet encoded, used only while the
    recorder is behind by more than a batch. Taking them is one copy per ring read (no encoding), so a recorder
    given little CPU still empties the ring and the loop's ring does not overflow while it catches up; the backlog
    waits here, in the recorder's memory (not the node's), in arrays allocated as it grows and freed as it is
    written (a ring of its own would touch all its pages in one pass: 135 MB of RSS for the demo's)."""

    _TAKE = 4096  # records per array taken

    def __init__(self, dtype, limit: int):
        self.dtype, self.limit = dtype, limit
        self.chunks: deque[np.ndarray] = deque()
        self.held = 0

    def take(self, ring: RecordRing) -> None:
        """Everything the ring holds, as far as the limit allows."""
        while self.held < self.limit:
            n = min(ring.pending, self.limit - self.held, self._TAKE)
            if n <= 0:
                return
            chunk = np.empty(n, self.dtype)
            got = ring.pop(chunk)
            if got == 0:
                return
            self.chunks.append(chunk[:got])
            self.held += got

    def oldest(self, n: int) -> np.ndarray:
        """Up to n of the oldest held records, contiguous (a view; give them back with `release`)."""
        return self.chunks[0][:n] if self.chunks else np.empty(0, self.dtype)

    def release(self, n: int) -> None:
        if n == 0:
            return
        first = self.chunks[0]
        if n >= len(first):
            self.chunks.popleft()
        else:
            self.chunks[0] = first[n:]
        self.held -= n


def _run(schema: TelemetrySchema, ring: RecordRing, path: str, black_box_cycles: int, live, conn,
         parent_pid: int | None = None) -> None:
    classes = {ch.topic: message_class(ch) for ch in schema.channels}
    bb_class = _blackbox_class()
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    batch = np.empty(_BATCH, schema.record_dtype)  # read straight from the ring when not behind
    batch.view(np.uint8).fill(0)
    spill = _Spill(schema.record_dtype, SPILL_RING_FACTOR * ring.capacity)
    # the last cycles, oldest at `seen % len`: the black box's N and the rest of the batch that brought the
    # fault's cycle (at a fault the recorder writes up to that cycle, then the box)
    window = np.empty(black_box_cycles + _BATCH, schema.record_dtype)
    window.view(np.uint8).fill(0)  # its pages touched now: the recorder's RSS does not grow as it fills
    seen = 0
    last_cycle = -1  # the newest cycle written
    backlog_max = 0
    black_boxes = []

    def take() -> None:
        """Behind by more than a batch: the ring's records into the recorder's own backlog."""
        nonlocal backlog_max
        pending = ring.pending
        backlog_max = max(backlog_max, pending + spill.held)
        if spill.held or pending > _BATCH:
            spill.take(ring)

    def write_some(encoder) -> int:
        """One batch of the oldest records (the backlog's, else the ring's) to the file and the window; how
        many."""
        nonlocal seen, last_cycle
        if spill.held:
            records = spill.oldest(_BATCH)
        else:
            records = batch[:ring.pop(batch)]
        n = len(records)
        if n:
            last_cycle = int(records["cycle"][n - 1])
            encoder.write(records)
            # keep the black box's window: at most two slice copies (the batch is never longer than the window)
            start = seen % len(window)
            head = min(n, len(window) - start)
            window[start:start + head] = records[:head]
            window[:n - head] = records[head:n]
            seen += n
            if spill.held:
                spill.release(n)
        return n

    def write_all(encoder) -> None:
        while True:
            take()
            if write_some(encoder) == 0:
                return

    poll_s = POLL_S if live is None else LIVE_POLL_S
    try:
        server, context = _start_live(schema, live)
    except RuntimeError as exc:  # FoxgloveError: Failed to bind port: ...
        _refuse_start(conn, f"live view on {live_url(*live)}: {exc}")
    try:
        stream = tmp.open("wb")
    except OSError as exc:
        _refuse_start(conn, f"cannot write {tmp}: {exc.strerror or exc}")
    with stream:
        encoder = _Encoder(schema, classes, bb_class, stream, _metadata(schema), context)
        conn.send(("ready", None if server is None else server.port))
        while True:
            take()  # before each batch is encoded: the ring is emptied every batch's time at most
            while conn.poll():
                _, reason, fault_cycle = conn.recv()
                # everything up to the fault's cycle first, not the whole backlog: the box's cycles stay in the
                # window while the loop pushes on
                while last_cycle < fault_cycle:
                    take()
                    if write_some(encoder) == 0:
                        break
                black_boxes.append(_write_black_box(schema, classes, bb_class, path, window, seen, reason,
                                                    fault_cycle, black_box_cycles, encoder))
            if write_some(encoder) < _BATCH and not spill.held:  # caught up: only what came in meanwhile is left
                if ring.closed and ring.pending == 0:
                    break
                if parent_pid is not None and os.getppid() != parent_pid:  # the loop's process is gone
                    write_all(encoder)
                    break
                time.sleep(poll_s)
        write_all(encoder)
        cycles = ring.written + ring.dropped
        encoder.finish({"records": str(encoder.records), "cycles": str(cycles), "dropped": str(ring.dropped),
                        "backlog_max": str(backlog_max), "ring_cycles": str(ring.capacity)})
    os.replace(tmp, path)
    if server is not None:
        server.stop()
    try:
        conn.send(("stats", encoder.records, cycles, ring.dropped, tuple(black_boxes), backlog_max))
    except OSError:  # orphaned: nobody is left to tell
        pass
    ring.release()


def _start_live(schema: TelemetrySchema, live):
    """(server, context) of the live view at live = (host, port), or (None, None) without one."""
    if live is None:
        return None, None
    import foxglove

    context = foxglove.Context()
    return foxglove.start_server(name=f"teleop {schema.side}", host=live[0], port=live[1], context=context), context


def _refuse_start(conn, reason: str):
    """End the recorder process at its start with `reason` told to the loop's process (Recorder.start raises it
    in its error): no traceback, which would repeat it."""
    conn.send(("error", reason))
    raise SystemExit(1)


def _write_black_box(schema, classes, bb_class, path: Path, window: np.ndarray, seen: int, reason: str,
                     fault_cycle: int, black_box_cycles: int, encoder: _Encoder) -> str:
    if seen < len(window):
        ordered = window[:seen]
    else:  # the oldest is where the next one would go
        start = seen % len(window)
        ordered = np.concatenate([window[start:], window[:start]])
    last_n = ordered[ordered["cycle"] <= fault_cycle][-black_box_cycles:]
    n = len(last_n)
    if n == 0:  # a fault before any record: the reason alone, at the fault's cycle
        encoder.blackbox(reason, fault_cycle, (fault_cycle, 0), (fault_cycle, 0))
        return ""
    out = path.with_name(f"{path.stem}.blackbox-{fault_cycle}.mcap")
    first, last = (int(last_n[0]["cycle"]), int(last_n[0]["t_ns"])), (int(last_n[-1]["cycle"]), int(last_n[-1]["t_ns"]))
    with out.open("wb") as stream:
        box = _Encoder(schema, classes, bb_class, stream, _metadata(schema))
        box.write(last_n)
        box.blackbox(reason, fault_cycle, first, last)
        box.finish({"records": str(n), "reason": reason})
    encoder.blackbox(reason, fault_cycle, first, last)
    return str(out)


class Recorder:
    """The loop's handle on its recorder process. `push` is all the loop does per cycle."""

    def __init__(self, schema: TelemetrySchema, path: Path | str, *, capacity: int = 4096,
                 black_box_cycles: int = 2000, live: str | None = None):
        for name, value in (("capacity", capacity), ("black_box_cycles", black_box_cycles)):
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"Recorder: {name} must be an integer >= 1, got {value!r}")
        self.schema = schema
        self.path = Path(path)
        live_address = None if live is None else parse_live(live)
        self.live_port: int | None = None  # the live view's port once started (the one bound for port 0)
        self._ring = RecordRing(schema.record_dtype, capacity)
        # fork before the loop runs: the child inherits the ring's mapping (and no resource tracker is started)
        ctx = multiprocessing.get_context("fork")
        self._conn, self._child_conn = ctx.Pipe()
        self._process = ctx.Process(target=_run, name=f"teleop-recorder-{schema.side}",
                                    args=(schema, self._ring, str(self.path), black_box_cycles, live_address,
                                          self._child_conn, os.getpid()))
        self.stats: RecorderStats | None = None
        self._stopped = False

    def start(self, timeout_s: float = 30.0) -> Recorder:
        self._process.start()
        self._child_conn.close()  # the child's end lives in the child only: its exit is EOF here
        try:
            if not self._conn.poll(timeout_s):
                reason = f" within {timeout_s} s"
            else:
                kind, value = self._conn.recv()
                if kind == "ready":
                    self.live_port = value
                    return self
                reason = f": {value}"  # its start-up error, told instead of printed
                self._process.join(5.0)  # it ends itself after telling
        except EOFError:  # it died before a word: whatever it printed is above
            reason = None
        self._stopped = True
        self._kill()
        self._ring.release()
        if reason is None:
            reason = f" (exit code {self._process.exitcode}; its error is above)"
        raise RecorderError(f"recorder for {self.path} did not start{reason}")

    @property
    def pid(self) -> int | None:
        """The recorder process's id once started."""
        return self._process.pid

    def push(self, record: np.ndarray) -> bool:
        """Hand one cycle's record over (a copy into shared memory); False if the ring was full (counted)."""
        return self._ring.push(record)

    def fault(self, reason: str, cycle: int) -> None:
        """Write the black box for a fault at `cycle` (after the records pushed so far). A short pipe write."""
        self._conn.send(("fault", str(reason), int(cycle)))

    def stop(self, timeout_s: float = 30.0) -> RecorderStats:
        """Close the ring, wait until the recorder wrote everything and finished the file; the counts."""
        if self.stats is not None:
            return self.stats
        if self._stopped:
            raise RecorderError(f"recorder for {self.path} already stopped without finishing its file")
        self._stopped = True
        self._ring.close()
        try:
            if not self._conn.poll(timeout_s):
                raise RecorderError(f"recorder for {self.path} did not finish within {timeout_s} s "
                                    f"({self._ring.pending} records pending)")
            try:
                _, records, cycles, dropped, boxes, backlog_max = self._conn.recv()
            except EOFError:
                raise RecorderError(f"recorder for {self.path} exited without finishing the file "
                                    f"(exit code {self._process.exitcode})") from None
            self._process.join(timeout_s)
        finally:
            self._kill()
            self._ring.release()
            self._conn.close()
        self.stats = RecorderStats(records, cycles, dropped, tuple(b for b in boxes if b), backlog_max,
                                   self._ring.capacity)
        return self.stats

    def _kill(self) -> None:
        if self._process.is_alive():
            self._process.kill()
            self._process.join()

    def __enter__(self) -> Recorder:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

