"""`teleop_ipc`: a python-can interface joining processes of one machine on a simulated CAN bus.

Why (README, "CAN: drives, JR3 bridge, and the bus between processes"): python-can's `udp_multicast` spends
~20 us per send (msgpack of a dict, `settimeout`, `sendto` to a group every member receives, the sender
included) and a select + recvmsg + ancillary timestamp per receive, and each node also receives and discards
its own frames. This interface sends
packed frames (`struct`, 7 bytes + data each) over Unix SOCK_SEQPACKET connections, one message per send() or
per burst (send_raw_burst), and reads with one non-blocking recv per message.

Semantics, as on a real bus (and as SocketCAN by default):
- every OTHER node on the channel receives every frame, once, in the order its sender sent them (frames from
  two senders may interleave differently at different receivers; there is no arbitration);
- the sender does not receive its own frames, unless opened with receive_own_messages=True, in which case
  recv() returns each sent frame back (is_rx False), as SocketCAN's CAN_RAW_RECV_OWN_MSGS does;
- a node that joins sees the traffic from then on; a receiver that does not read fast enough loses the frames
  that do not fit its socket buffer (a controller overrun): send() never blocks, the loss is counted in
  `tx_overruns`;
- send_raw_burst() puts several frames on the bus back to back: each peer receives all of them, in order, or
  (overrun) none;
- bitrate is accepted and ignored (no bus timing is simulated); the bus state is always ERROR_ACTIVE
  (python-can's default `state`, not overridden: a reader that polls the state of the interfaces that report
  one, as the CAN transport does each cycle, has nothing to poll here).

Mechanics: a channel is a directory (base directory: $TELEOP_CAN_IPC_DIR, default /tmp/teleop-can-ipc-<uid>);
each bus listens on a socket file there and, at open, connects to every listener present (under an flock on
the directory, so two nodes joining at once connect exactly once). Connections from later joiners are
accepted in send() and recv() (a poll of the listener, no exception, when nothing is pending). A peer that
closed (or died) is dropped on the first failed send or recv; a socket file left by a killed process refuses
connection and is removed. No thread: recv() polls the peer sockets itself.

Wire format: a SOCK_SEQPACKET message holds one or more frames back to back, each id u32, flags u8, dlc u8,
data length u8, then the data bytes; little-endian, `_HEADER` below. A receiver returns them one by one.
"""

from __future__ import annotations

import collections
import fcntl
import os
import re
import select
import socket
import struct
import threading
import time

from can import BusABC, CanInitializationError, CanOperationError, Message

INTERFACE_NAME = "teleop_ipc"

_HEADER = struct.Struct("<IBBB")  # arbitration id, flags, dlc, data bytes that follow
FLAG_EXTENDED = _FLAG_EXTENDED = 0x01
FLAG_REMOTE = _FLAG_REMOTE = 0x02
FLAG_ERROR = _FLAG_ERROR = 0x04
FLAG_FD = _FLAG_FD = 0x08
_FLAG_BRS = 0x10
_FLAG_ESI = 0x20
# header and data of a frame by one pack, by data length (a frame's data is at most 255 bytes on the wire)
_PACK_FRAME = tuple(struct.Struct(f"<IBBB{n}s").pack for n in range(256))
_MAX_MESSAGE = 16384  # a burst of up to ~200 frames in one message
_SEND_BUFFER_BYTES = 4 << 20  # capped by net.core.wmem_max (doubled by the kernel)
_CHANNEL_RE = re.compile(r"[A-Za-z0-9_.-]{1,40}")
_counter = 0


def base_directory() -> str:
    """Directory holding one sub-directory per channel."""
    return os.environ.get("TELEOP_CAN_IPC_DIR") or f"/tmp/teleop-can-ipc-{os.getuid()}"


def _flags_of(msg: Message) -> int:
    return ((_FLAG_EXTENDED if msg.is_extended_id else 0) | (_FLAG_REMOTE if msg.is_remote_frame else 0)
            | (_FLAG_ERROR if msg.is_error_frame else 0) | (_FLAG_FD if msg.is_fd else 0)
            | (_FLAG_BRS if msg.bitrate_switch else 0) | (_FLAG_ESI if msg.error_state_indicator else 0))


def encode_frame(msg: Message) -> bytes:
    """The wire bytes of one frame."""
    data = bytes(msg.data)
    return _HEADER.pack(msg.arbitration_id, _flags_of(msg), msg.dlc, len(data)) + data


def split_frames(wire: bytes) -> list[tuple[int, int, int, bytes]]:
    """(id, flags, dlc, data) of each frame of one message, in order; a truncated tail is left out."""
    frames = []
    offset, end, size = 0, len(wire), _HEADER.size
    while offset + size <= end:
        arbitration_id, flags, dlc, n = _HEADER.unpack_from(wire, offset)
        offset += size
        if offset + n > end:
            break
        frames.append((arbitration_id, flags, dlc, wire[offset:offset + n]))
        offset += n
    return frames


def split_raw_frames(wire: bytes) -> list[tuple[int, int, bytes]]:
    """split_frames without the dlc: (id, flags, data) of each frame, recv_raw's tuples."""
    frames = []
    unpack, size = _HEADER.unpack_from, _HEADER.size
    offset, end = 0, len(wire)
    while offset + size <= end:
        arbitration_id, flags, _, n = unpack(wire, offset)
        start = offset + size
        offset = start + n
        if offset > end:
            break
        frames.append((arbitration_id, flags, wire[start:offset]))
    return frames


def _message(frame: tuple[int, int, int, bytes], channel: str | None, timestamp: float) -> Message:
    arbitration_id, flags, dlc, data = frame
    return Message(timestamp=timestamp, arbitration_id=arbitration_id, is_extended_id=bool(flags & _FLAG_EXTENDED),
                   is_remote_frame=bool(flags & _FLAG_REMOTE), is_error_frame=bool(flags & _FLAG_ERROR),
                   is_fd=bool(flags & _FLAG_FD), bitrate_switch=bool(flags & _FLAG_BRS),
                   error_state_indicator=bool(flags & _FLAG_ESI), dlc=dlc, data=data, channel=channel, is_rx=True)


def decode_frame(wire: bytes, channel: str | None, timestamp: float) -> Message:
    """The received can.Message (is_rx True) of the wire bytes of one frame; ValueError when they hold none."""
    frames = split_frames(wire)
    if not frames:
        raise ValueError(f"{len(wire)} bytes hold no complete frame")
    return _message(frames[0], channel, timestamp)


class IpcCanBus(BusABC):
    """One node on a simulated CAN bus shared by the processes of this machine (see the module docstring).

    channel: the bus name, 1-40 characters of [A-Za-z0-9_.-]; buses with the same channel are connected.
    receive_own_messages: recv() also returns the frames this node sent (default False, as on SocketCAN).
    """

    def __init__(self, channel: str, can_filters=None, receive_own_messages: bool = False, **kwargs):
        global _counter
        if not isinstance(channel, str) or not _CHANNEL_RE.fullmatch(channel):
            raise CanInitializationError(
                f"{INTERFACE_NAME} channel {channel!r}: allowed 1-40 characters of letters, digits, '_', '.', '-'")
        self.channel = channel
        self.channel_info = f"{INTERFACE_NAME} channel '{channel}'"
        self._receive_own = bool(receive_own_messages)
        self._own: collections.deque[Message] = collections.deque()
        self._rx: collections.deque[tuple[int, int, int, bytes]] = collections.deque()  # split, not yet read
        self._peers: list[socket.socket] = []
        self._next_peer = 0
        self.tx_overruns = 0
        """Frames a peer could not take (its receive buffer was full); that peer lost them."""
        self._closed = False
        # python-can buses may be sent on from one thread while another receives (canopen's notifier does):
        # joining and dropping peers is serialised; the frame path itself takes this lock once per call
        self._lock = threading.Lock()
        directory = os.path.join(base_directory(), channel)
        try:
            os.makedirs(directory, mode=0o700, exist_ok=True)
        except OSError as exc:
            raise CanInitializationError(f"{INTERFACE_NAME}: cannot create {directory}: {exc}") from exc
        _counter += 1
        self._path = os.path.join(directory, f"{os.getpid()}-{_counter}.sock")
        self._listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        lock_fd = os.open(directory, os.O_RDONLY)
        try:
            fcntl.flock(lock_fd, fcntl.LOCK_EX)  # join atomically: each pair of nodes connects exactly once
            self._listener.bind(self._path)
            self._listener.listen(64)
            self._listener.setblocking(False)
            self._joiners = select.poll()  # readable when a node joined: polled (no exception) before each send
            self._joiners.register(self._listener, select.POLLIN)
            self._ready = select.epoll()  # every socket of this node: fileno() and recv(timeout) wait on it
            self._ready.register(self._listener, select.EPOLLIN)
            for entry in os.scandir(directory):
                if entry.name.endswith(".sock") and entry.path != self._path:
                    self._connect(entry.path)
        except OSError as exc:
            for p in self._peers:
                p.close()
            self._listener.close()
            raise CanInitializationError(f"{INTERFACE_NAME}: cannot join {directory}: {exc}") from exc
        finally:
            fcntl.flock(lock_fd, fcntl.LOCK_UN)
            os.close(lock_fd)
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    def _connect(self, path: str) -> None:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            s.connect(path)
        except (ConnectionRefusedError, FileNotFoundError):
            s.close()
            try:
                os.unlink(path)  # left by a process that died without closing its bus
            except OSError:
                pass
            return
        s.setblocking(False)
        self._add_peer(s)

    def _add_peer(self, s: socket.socket) -> None:
        # the send buffer bounds how many frames a peer that does not read may fall behind before it loses
        # them (~1 kB of kernel memory per frame): as large as the kernel allows without privileges
        s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, _SEND_BUFFER_BYTES)
        self._peers.append(s)
        self._ready.register(s, select.EPOLLIN)

    def _accept_pending(self) -> None:
        while True:
            try:
                s, _ = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            s.setblocking(False)
            self._add_peer(s)

    def _drop_peer(self, s: socket.socket) -> None:
        with self._lock:
            if s in self._peers:
                self._peers.remove(s)
                self._ready.unregister(s)
                s.close()

    def _check_joiners(self) -> None:
        with self._lock:
            if self._joiners.poll(0):
                self._accept_pending()

    def _next_frame(self) -> tuple[int, int, int, bytes] | None:
        """The next received frame (id, flags, dlc, data), or None when nothing is pending."""
        rx = self._rx
        while not rx:
            wire = self._poll_wire()
            if wire is None:
                return None
            rx.extend(split_frames(wire))  # a message without a complete frame adds nothing
        return rx.popleft()

    def _poll_peers(self) -> Message | None:
        """The next frame pending on any peer, or None; fair across peers (round robin)."""
        frame = self._next_frame()
        return None if frame is None else _message(frame, self.channel, time.time())

    def _poll_wire(self) -> bytes | None:
        """The wire bytes of the next frame pending on any peer, or None; fair across peers (round robin)."""
        if len(self._peers) == 1:  # the common case, a host and its simulator: no round robin to keep
            return self._recv_only_peer(self._peers[0])
        peers = tuple(self._peers)
        n = len(peers)
        for i in range(n):
            k = (self._next_peer + i) % n
            s = peers[k]
            try:
                data = s.recv(_MAX_MESSAGE)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                self._drop_peer(s)
                return self._poll_wire()
            if not data:  # the peer closed its end
                self._drop_peer(s)
                return self._poll_wire()
            self._next_peer = k
            return data
        return None

    def _recv_only_peer(self, s) -> bytes | None:
        """The next message of this node's only peer `s`, or None when none is pending (or the peer left: it is
        dropped)."""
        try:
            data = s.recv(_MAX_MESSAGE)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:
            self._drop_peer(s)
            return None
        if not data:  # the peer closed its end
            self._drop_peer(s)
            return None
        return data

    def _recv_internal(self, timeout: float | None):
        if self._closed:
            raise CanOperationError(f"{self.channel_info} is shut down")
        if self._own and not self._rx:
            return self._own.popleft(), False
        msg = self._poll_peers()
        if msg is not None:
            return msg, False
        self._check_joiners()
        if timeout is not None and timeout <= 0:
            return None, False
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            self._ready.poll(-1 if wait is None else wait)
            self._check_joiners()
            msg = self._poll_peers()
            if msg is not None:
                return msg, False
            if deadline is not None and time.monotonic() >= deadline:
                return None, False

    def send(self, msg: Message, timeout: float | None = None) -> None:
        """Hand the frame to every other node; never blocks (a full receiver loses it, counted in tx_overruns)."""
        if self._closed:
            raise CanOperationError(f"{self.channel_info} is shut down")
        self._check_joiners()
        data = encode_frame(msg)
        for s in tuple(self._peers):
            try:
                s.send(data)
            except (BlockingIOError, InterruptedError):
                self.tx_overruns += 1
            except OSError:  # the peer went away
                self._drop_peer(s)
        if self._receive_own:
            own = Message(timestamp=time.time(), arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                          is_remote_frame=msg.is_remote_frame, is_error_frame=msg.is_error_frame, is_fd=msg.is_fd,
                          bitrate_switch=msg.bitrate_switch, error_state_indicator=msg.error_state_indicator,
                          dlc=msg.dlc, data=bytes(msg.data), channel=self.channel, is_rx=False)
            self._own.append(own)

    # --- the real-time fast path: the same frames, without can.Message objects ----------------------------

    def recv_raw(self) -> tuple[int, int, bytes] | None:
        """The next pending frame as (arbitration id, FLAG_* bits, data), or None at once (never waits).

        The frames recv() would return, in the same order, but not filtered by can_filters: for a real-time
        reader that dispatches on the id itself (the HAL's CAN transport). A python-can can.Message costs
        ~2 us to build and check; this path does not build one.
        """
        if self._rx:
            f = self._rx.popleft()
            return f[0], f[1], f[3]
        if self._own:
            m = self._own.popleft()
            return m.arbitration_id, _flags_of(m), bytes(m.data)
        f = self._next_frame()
        if f is None:
            self._check_joiners()
            return None
        return f[0], f[1], f[3]

    def recv_raw_pending(self) -> list[tuple[int, int, bytes]]:
        """Every frame pending now, as recv_raw() would return them one by one and in the same order, in one
        list ([] at once when none; never waits): a real-time reader drains a bus per cycle in one call, with
        one recv per message of frames instead of a call per frame."""
        rx = self._rx
        out = []
        if rx:
            out = [(f[0], f[1], f[3]) for f in rx]
            rx.clear()
        if self._own:
            out.extend((m.arbitration_id, _flags_of(m), bytes(m.data)) for m in self._own)
            self._own.clear()
        if len(self._peers) == 1:  # the common case, a host and its simulator
            return self._drain_one_peer(out)
        while True:
            wire = self._poll_wire()
            if wire is None:
                break
            out.extend(split_raw_frames(wire))
        self._check_joiners()
        return out

    def _drain_one_peer(self, out: list) -> list:
        """recv_raw_pending's drain of the only peer: out, then the peer's frames, then the joiner check. After
        each message one poll(0) of every socket of this node (the peer and the listener) says whether anything
        is left: when nothing is, the drain is over and no node is joining, without the recv that would end in
        EAGAIN (an exception) and the joiner poll, one system call instead of two per bus and cycle."""
        s = self._peers[0]
        ready = self._ready.poll
        while True:
            wire = self._recv_only_peer(s)
            if wire is None:
                break
            if out:
                out.extend(split_raw_frames(wire))
            else:
                out = split_raw_frames(wire)  # the common case: one message, its list as it is
            if not ready(0, 1):
                return out
        self._check_joiners()
        return out

    def send_raw(self, arbitration_id: int, data: bytes) -> None:
        """Send a classic data frame with an 11-bit id (what send() does for such a can.Message, without one).

        Nodes that joined are taken in by recv_raw() when it finds nothing pending (once per drain), not here:
        a fast-path user drains its bus every cycle."""
        self.send_raw_burst(((arbitration_id, data),))

    def send_raw_burst(self, frames) -> None:
        """Send classic data frames [(11-bit id, data), ...] back to back, as one message to each peer: every
        peer receives all of them, in order, or (overrun) none, counted per frame. One system call and one
        wake-up of each peer per burst instead of per frame: the cycle's RPDOs and SYNC of one bus, or a
        simulator's answers to one SYNC."""
        if self._closed:
            raise CanOperationError(f"{self.channel_info} is shut down")
        pack = _PACK_FRAME
        wire = b"".join([pack[n](cid, 0, n, n, d) if (n := len(d)) < 256 else _HEADER.pack(cid, 0, n, n) + d
                         for cid, d in frames])  # longer: struct.error from _HEADER, as ever
        self._send_wire(wire, len(frames), frames)

    def raw_burst_sender(self, slots, tail=()):
        """send(payloads): send_raw_burst of [(id, payload) per slot (id, length)] + tail [(id, data), ...], the
        frames' headers and the tail packed once, here: for a real-time sender whose bursts keep one layout (the
        CAN transport's RPDOs of a bus, then the SYNC). ValueError, and nothing sent, when a payload's length is
        not its slot's."""
        slots, tail = [(cid, n) for cid, n in slots], [(cid, bytes(d)) for cid, d in tail]
        lengths = tuple(n for _, n in slots)
        ids = [cid for cid, _ in slots]
        # the wire as parts: each slot's header, its payload (filled per send), ..., then the tail's frames
        parts: list = [None] * (2 * len(slots))
        parts[0::2] = [_HEADER.pack(cid, 0, n, n) for cid, n in slots]
        parts.append(b"".join(_HEADER.pack(cid, 0, len(d), len(d)) + d for cid, d in tail))
        payload_parts = slice(1, 2 * len(slots), 2)
        n_frames = len(slots) + len(tail)
        join, send_wire = b"".join, self._send_wire

        def send(payloads) -> None:
            if self._closed:
                raise CanOperationError(f"{self.channel_info} is shut down")
            if tuple(map(len, payloads)) != lengths:
                raise ValueError(f"payloads of {[len(p) for p in payloads]} bytes for slots of {list(lengths)}")
            parts[payload_parts] = payloads
            send_wire(join(parts), n_frames, [*zip(ids, payloads), *tail] if self._receive_own else ())
        return send

    def _send_wire(self, wire: bytes, n_frames: int, frames) -> None:
        """The wire bytes of n_frames frames to every peer, as one message (a peer that cannot take it loses them
        all); `frames` [(id, data), ...] also to this node's own queue when it receives its own."""
        for s in tuple(self._peers):
            try:
                s.send(wire)
            except (BlockingIOError, InterruptedError):
                self.tx_overruns += n_frames
            except OSError:
                self._drop_peer(s)
        if self._receive_own:
            now = time.time()
            for cid, d in frames:
                self._own.append(Message(timestamp=now, arbitration_id=cid, is_extended_id=False, data=d,
                                         channel=self.channel, is_rx=False))

    @property
    def peer_count(self) -> int:
        """Other nodes this bus is connected to (after the last recv() accepted newcomers)."""
        return len(self._peers)

    def fileno(self) -> int:
        """A descriptor (an epoll of every socket of this node) that select/poll report readable when a frame is
        pending or a node joins: one select over the fileno() of several buses waits on all of them."""
        return self._ready.fileno()

    def shutdown(self) -> None:
        """Leave the bus: close every connection and remove the socket file. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        with self._lock:
            for s in self._peers:
                s.close()
            self._peers.clear()
        self._listener.close()
        self._ready.close()
        try:
            os.unlink(self._path)
        except OSError:
            pass
        super().shutdown()

    @staticmethod
    def _detect_available_configs():
        try:
            names = sorted(e.name for e in os.scandir(base_directory()) if e.is_dir())
        except OSError:
            return []
        return [{"interface": INTERFACE_NAME, "channel": name} for name in names]
