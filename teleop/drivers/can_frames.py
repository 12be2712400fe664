"""Frames as (id, flags, data) tuples on any python-can bus: the real-time path of the CAN transport and of
the device simulators.

`frame_reader(bus)` returns next_frame() -> (arbitration id, FLAG_* bits, data) | None without waiting,
`pending_frames(bus)` pending() -> every such frame pending now (a bus's drain in one call), and
`frame_sender(bus)` returns send_frame(id, data) for a classic data frame with an 11-bit id, and
`burst_sender(bus)` send_burst([(id, data), ...]) for the frames of one cycle back to back, and
`layout_sender(bus, slots, tail)` send(payloads) for bursts of one fixed layout (ids and lengths). On a bus that
has recv_raw/recv_raw_pending/send_raw/send_raw_burst/raw_burst_sender (teleop_ipc) they are those methods, which
build no can.Message (2.8 -> 0.9 us per frame received) and send a burst as one message (one system call and one
wake-up of the receiver per bus and cycle); on any other bus they wrap python-can's recv(timeout=0)/send, one
frame at a time.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import can

from teleop.drivers.can_ipc_bus import FLAG_ERROR, FLAG_EXTENDED, FLAG_FD, FLAG_REMOTE

__all__ = ["FLAG_ERROR", "FLAG_EXTENDED", "FLAG_FD", "FLAG_REMOTE", "burst_sender", "frame_reader", "frame_sender",
           "layout_sender", "pending_frames"]


def frame_reader(bus: can.BusABC) -> Callable[[], tuple[int, int, bytes] | None]:
    raw = getattr(bus, "recv_raw", None)
    if raw is not None:
        return raw
    recv = bus.recv

    def next_frame():
        msg = recv(timeout=0)
        if msg is None:
            return None
        flags = ((FLAG_EXTENDED if msg.is_extended_id else 0) | (FLAG_REMOTE if msg.is_remote_frame else 0)
                 | (FLAG_ERROR if msg.is_error_frame else 0) | (FLAG_FD if msg.is_fd else 0))
        return msg.arbitration_id, flags, bytes(msg.data)
    return next_frame


def pending_frames(bus: can.BusABC) -> Callable[[], Iterable[tuple[int, int, bytes]]]:
    """pending() -> the frames pending on the bus now, (arbitration id, FLAG_* bits, data) each, in order,
    without waiting: the bus's recv_raw_pending where it has one (teleop_ipc: one list per drain), else a
    generator over frame_reader's frames (a receive error raises where it happens, after the frames before it)."""
    raw = getattr(bus, "recv_raw_pending", None)
    if raw is not None:
        return raw
    next_frame = frame_reader(bus)

    def pending():
        while True:
            frame = next_frame()
            if frame is None:
                return
            yield frame
    return pending


def frame_sender(bus: can.BusABC) -> Callable[[int, bytes], None]:
    raw = getattr(bus, "send_raw", None)
    if raw is not None:
        return raw
    send, message = bus.send, can.Message

    def send_frame(arbitration_id: int, data: bytes) -> None:
        send(message(arbitration_id=arbitration_id, data=data, is_extended_id=False))
    return send_frame


def burst_sender(bus: can.BusABC) -> Callable[[list[tuple[int, bytes]]], None]:
    raw = getattr(bus, "send_raw_burst", None)
    if raw is not None:
        return raw
    send_frame = frame_sender(bus)

    def send_burst(frames) -> None:
        for cid, data in frames:
            send_frame(cid, data)
    return send_burst


def layout_sender(bus: can.BusABC, slots, tail=()) -> Callable[[list[bytes]], None]:
    """send(payloads): the burst [(id, payload) per slot (id, length)] + tail [(id, data), ...], as burst_sender
    sends it; ValueError, and nothing sent, when a payload's length is not its slot's. The bus's
    raw_burst_sender where it has one (teleop_ipc: the headers packed once, not per send)."""
    raw = getattr(bus, "raw_burst_sender", None)
    if raw is not None:
        return raw(slots, tail)
    send_burst = burst_sender(bus)
    ids, lengths, tail = [cid for cid, _ in slots], tuple(n for _, n in slots), list(tail)

    def send(payloads) -> None:
        if tuple(map(len, payloads)) != lengths:
            raise ValueError(f"payloads of {[len(p) for p in payloads]} bytes for slots of {list(lengths)}")
        send_burst([*zip(ids, payloads), *tail])
    return send
