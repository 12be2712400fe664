"""The teleop_ipc python-can interface behaves as a CAN bus: every other node receives, the sender does not."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid

import can
import pytest

from teleop.drivers.can_ipc_bus import IpcCanBus, decode_frame, encode_frame


@pytest.fixture
def channel(tmp_path, monkeypatch):
    monkeypatch.setenv("TELEOP_CAN_IPC_DIR", str(tmp_path))
    return f"t-{uuid.uuid4().hex[:8]}"


def _msg(i: int, data: bytes = b"\x01\x02") -> can.Message:
    return can.Message(arbitration_id=i, data=data, is_extended_id=False)


def _drain(bus: can.BusABC) -> list[can.Message]:
    out = []
    while (m := bus.recv(timeout=0.05)) is not None:
        out.append(m)
    return out


def test_the_entry_point_opens_it_by_name(channel):
    with can.Bus(interface="teleop_ipc", channel=channel) as bus:
        assert isinstance(bus, IpcCanBus)


def test_every_other_node_receives_each_frame_once_and_the_sender_none(channel):
    with IpcCanBus(channel) as a, IpcCanBus(channel) as b, IpcCanBus(channel) as c:
        a.send(_msg(0x201))
        a.send(_msg(0x080, b""))
        for rx in (b, c):
            got = _drain(rx)
            assert [(m.arbitration_id, bytes(m.data), m.is_rx) for m in got] == [(0x201, b"\x01\x02", True),
                                                                                 (0x080, b"", True)]
        assert a.recv(timeout=0) is None


def test_receive_own_messages_returns_the_sent_frame_marked_tx(channel):
    with IpcCanBus(channel, receive_own_messages=True) as a, IpcCanBus(channel) as b:
        a.send(_msg(0x181))
        own = a.recv(timeout=0)
        assert own is not None and own.arbitration_id == 0x181 and not own.is_rx
        assert [m.arbitration_id for m in _drain(b)] == [0x181]


def test_a_node_that_joins_later_hears_from_then_on(channel):
    with IpcCanBus(channel) as a:
        a.send(_msg(0x101))  # nobody there: lost, as on an empty bus
        with IpcCanBus(channel) as b:
            a.send(_msg(0x102))
            b.send(_msg(0x103))
            assert [m.arbitration_id for m in _drain(b)] == [0x102]
            assert [m.arbitration_id for m in _drain(a)] == [0x103]


def test_a_peer_that_left_is_dropped_and_its_socket_file_removed(channel, tmp_path):
    a = IpcCanBus(channel)
    b = IpcCanBus(channel)
    a.send(_msg(0x1))
    assert _drain(b)
    b.shutdown()
    b.shutdown()  # twice is fine
    a.send(_msg(0x2))
    a.send(_msg(0x3))
    assert a.peer_count == 0
    a.shutdown()
    assert list((tmp_path / channel).iterdir()) == []


def test_every_frame_field_round_trips_through_the_wire_bytes():
    for msg in (can.Message(arbitration_id=0x7FF, data=bytes(range(8)), is_extended_id=False),
                can.Message(arbitration_id=0x1ABCDE0F, data=b"", is_extended_id=True, is_remote_frame=True, dlc=4),
                can.Message(arbitration_id=0x123, data=bytes(range(64)), is_fd=True, bitrate_switch=True,
                            error_state_indicator=True, is_extended_id=False)):
        back = decode_frame(encode_frame(msg), "c", 1.0)
        assert back.equals(msg, timestamp_delta=None, check_channel=False, check_direction=False)


def test_a_bad_channel_name_is_refused_naming_it(channel):
    with pytest.raises(can.CanInitializationError, match=r"'a/b'.*allowed"):
        IpcCanBus("a/b")


def test_frames_cross_processes_and_python_can_tools_can_join(channel, tmp_path):
    with IpcCanBus(channel) as host:
        code = ("import can\n"
                f"b = can.Bus(interface='teleop_ipc', channel='{channel}')\n"
                "m = b.recv(timeout=10)\n"
                "b.send(can.Message(arbitration_id=m.arbitration_id + 0x100, data=m.data, is_extended_id=False))\n"
                "b.shutdown()\n")
        child = subprocess.Popen([sys.executable, "-c", code], env={**os.environ, "TELEOP_CAN_IPC_DIR": str(tmp_path)})
        try:
            for _ in range(200):  # the child joins (its connection reaches host) before host sends
                host.recv(timeout=0.02)
                if host.peer_count:
                    break
            host.send(_msg(0x181, b"\xaa"))
            reply = host.recv(timeout=10)
            assert reply is not None and reply.arbitration_id == 0x281 and bytes(reply.data) == b"\xaa"
            assert child.wait(timeout=10) == 0
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()


def test_one_thread_may_receive_while_others_send_as_canopen_does(channel):
    import threading

    with IpcCanBus(channel) as a, IpcCanBus(channel) as b:
        got, errors = [], []

        def receive():
            try:
                while len(got) + b.tx_overruns < 400:
                    m = a.recv(timeout=5)
                    if m is None:
                        return
                    got.append(m.arbitration_id)
            except Exception as exc:  # the failure under test
                errors.append(exc)

        def send(base):
            for k in range(200):
                a.send(_msg(base))  # a sends too: its joiner poll races the receiver's
                b.send(_msg(base + 1))

        rx = threading.Thread(target=receive)
        rx.start()
        senders = [threading.Thread(target=send, args=(0x100 * (1 + i),)) for i in range(2)]
        for t in senders:
            t.start()
        for t in senders:
            t.join()
        rx.join(10)
        # every frame of b's is either received or, where the receiver fell behind, counted as lost at b
        assert errors == [] and sorted(set(got)) == [0x101, 0x201] and len(got) + b.tx_overruns == 400


def test_the_raw_path_carries_the_same_frames_as_the_message_path(channel):
    from teleop.drivers.can_ipc_bus import FLAG_ERROR, FLAG_EXTENDED, FLAG_REMOTE

    with IpcCanBus(channel) as a, IpcCanBus(channel) as b:
        assert a.recv_raw() is None  # a drains: it takes b in
        a.send_raw(0x185, b"\x37\x02\x01\x00\x00\x00")
        a.send(can.Message(arbitration_id=0x1ABCDEF, data=b"\x01", is_extended_id=True))
        a.send(can.Message(arbitration_id=0x040, data=bytes(8), is_error_frame=True, is_extended_id=False))
        a.send(can.Message(arbitration_id=0x201, is_remote_frame=True, dlc=4, is_extended_id=False))
        m = b.recv(timeout=1)
        assert (m.arbitration_id, bytes(m.data), m.is_extended_id) == (0x185, b"\x37\x02\x01\x00\x00\x00", False)
        assert b.recv_raw() == (0x1ABCDEF, FLAG_EXTENDED, b"\x01")
        assert b.recv_raw() == (0x040, FLAG_ERROR, bytes(8))
        assert b.recv_raw() == (0x201, FLAG_REMOTE, b"")
        assert b.recv_raw() is None


def test_a_raw_reader_takes_in_a_node_that_joined_when_it_drains(channel):
    with IpcCanBus(channel) as a:
        with IpcCanBus(channel) as b:
            assert a.recv_raw() is None and a.peer_count == 1  # b's connection accepted at the end of the drain
            a.send_raw(0x080, b"")
            assert b.recv_raw() == (0x080, 0, b"")


def test_a_node_that_joins_while_frames_are_pending_is_taken_in_after_them(channel):
    with IpcCanBus(channel) as a, IpcCanBus(channel) as b:
        assert a.recv_raw() is None  # a takes b in: its only peer
        b.send_raw_burst([(0x181, b"\x01"), (0x182, b"\x02")])
        b.send_raw(0x183, b"\x03")  # a second message
        with IpcCanBus(channel) as c:
            c.send_raw(0x184, b"\x04")  # c connected to a when it opened; a accepts it at the end of its drain
            assert a.recv_raw_pending() == [(0x181, 0, b"\x01"), (0x182, 0, b"\x02"), (0x183, 0, b"\x03")]
            assert a.peer_count == 2
            assert a.recv_raw_pending() == [(0x184, 0, b"\x04")]
            assert a.recv_raw_pending() == []


def test_a_drain_takes_the_frames_of_a_peer_that_left_then_drops_it(channel):
    with IpcCanBus(channel) as a:
        b = IpcCanBus(channel)
        assert a.recv_raw_pending() == [] and a.peer_count == 1
        b.send_raw(0x181, b"\x01")
        b.shutdown()
        assert a.recv_raw_pending() == [(0x181, 0, b"\x01")] and a.peer_count == 0
        assert a.recv_raw_pending() == []


def test_a_burst_reaches_every_other_node_in_order_frame_by_frame(channel):
    with IpcCanBus(channel) as a, IpcCanBus(channel) as b, IpcCanBus(channel) as c:
        assert a.recv_raw() is None  # a takes b and c in
        burst = [(0x201, b"\x0f\x00\x10\x00"), (0x202, b"\x0f\x00\xf0\xff"), (0x080, b"")]
        a.send_raw_burst(burst)
        assert [(m.arbitration_id, bytes(m.data)) for m in _drain(b)] == burst
        assert [c.recv_raw() for _ in range(4)] == [(i, 0, d) for i, d in burst] + [None]


@pytest.mark.parametrize("interface", ["teleop_ipc", "virtual"])
def test_a_layout_burst_puts_the_frames_a_burst_would_on_the_bus(channel, interface):
    from teleop.drivers.can_frames import burst_sender, layout_sender, pending_frames

    slots = [(0x201, 4), (0x202, 4), (0x203, 6)]
    tail = [(0x080, b""), (0x77F, b"\x05")]
    payloads = [b"\x0f\x00\x10\x00", b"\x0f\x00\xf0\xff", bytes(range(6))]
    with can.Bus(interface=interface, channel=channel) as a, can.Bus(interface=interface, channel=channel) as b:
        pending_frames(a)()  # a takes b in (teleop_ipc)
        send = layout_sender(a, slots, tail)
        send(payloads)
        send([bytes(4), bytes(4), bytes(6)])
        burst_sender(a)([(cid, p) for (cid, _), p in zip(slots, payloads)] + tail)
        got = list(pending_frames(b)())
        sent = [(cid, 0, p) for (cid, _), p in zip(slots, payloads)] + [(cid, 0, d) for cid, d in tail]
        assert got == sent + [(0x201, 0, bytes(4)), (0x202, 0, bytes(4)), (0x203, 0, bytes(6)), *sent[3:]] + sent
        for wrong in ([bytes(4), bytes(4)], [bytes(4), bytes(5), bytes(6)], [bytes(3), bytes(5), bytes(6)]):
            with pytest.raises(ValueError, match="slots of"):
                send(wrong)
        assert list(pending_frames(b)()) == []  # nothing of a refused burst was sent


def test_a_layout_burst_is_received_back_by_a_node_that_receives_its_own(channel):
    from teleop.drivers.can_frames import layout_sender

    with IpcCanBus(channel, receive_own_messages=True) as a:
        layout_sender(a, [(0x201, 2)], [(0x080, b"")])([b"\x01\x02"])
        assert [(m.arbitration_id, bytes(m.data), m.is_rx) for m in (a.recv(timeout=0), a.recv(timeout=0))] == [
            (0x201, b"\x01\x02", False), (0x080, b"", False)]
        assert a.recv(timeout=0) is None


@pytest.mark.parametrize("own", [False, True])
def test_draining_at_once_gives_the_frames_one_by_one_reads_give_in_their_order(channel, own):
    from teleop.drivers.can_frames import pending_frames

    def traffic(a, b):
        a.send_raw_burst([(0x181, b"\x01"), (0x182, b"\x02\x03")])
        b.send_raw(0x080, b"")  # b's own frame (seen back with receive_own_messages)
        a.send(can.Message(arbitration_id=0x1ABCDEF, data=b"\x04", is_extended_id=True))
        a.send_raw_burst([(0x183, bytes(8))])

    results = []
    for drain_at_once in (False, True):
        with IpcCanBus(channel) as a, IpcCanBus(channel, receive_own_messages=own) as b:
            assert a.recv_raw() is None and b.recv_raw() is None  # both take the other in
            traffic(a, b)
            if drain_at_once:
                frames = pending_frames(b)()
                assert pending_frames(b)() == []
            else:
                frames = list(iter(b.recv_raw, None))
            results.append(frames)
    assert results[0] == results[1] and len(results[0]) == (5 if own else 4)


def test_a_bus_without_a_raw_drain_is_drained_frame_by_frame_in_order():
    from teleop.drivers.can_frames import pending_frames

    name = f"v-{uuid.uuid4().hex[:8]}"
    with can.Bus(interface="virtual", channel=name) as a, can.Bus(interface="virtual", channel=name) as b:
        for i in range(5):
            a.send(_msg(0x180 + i, bytes([i])))
        assert list(pending_frames(b)()) == [(0x180 + i, 0, bytes([i])) for i in range(5)]
        assert list(pending_frames(b)()) == []


def test_bytes_that_hold_no_whole_frame_are_refused():
    with pytest.raises(ValueError, match="no complete frame"):
        decode_frame(b"\x01\x02\x00\x00\x00\x08\x08\x01", "c", 0.0)  # says 8 data bytes, has 1


def test_the_socket_file_of_a_killed_process_is_removed_by_the_next_node_that_joins(channel, tmp_path):
    code = ("import sys, can\n"
            f"b = can.Bus(interface='teleop_ipc', channel='{channel}')\n"
            "print('up', flush=True)\n"
            "sys.stdin.read()\n")
    child = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                             env={**os.environ, "TELEOP_CAN_IPC_DIR": str(tmp_path)})
    try:
        assert child.stdout.readline().strip() == "up"
        assert len(list((tmp_path / channel).iterdir())) == 1
    finally:
        child.kill()  # no shutdown(): its socket file stays behind
        child.wait()
    with IpcCanBus(channel) as bus:
        assert bus.peer_count == 0
        assert [p.name for p in (tmp_path / channel).iterdir()] == [os.path.basename(bus._path)]
