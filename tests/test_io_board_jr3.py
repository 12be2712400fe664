"""The JR3 behind the I/O board: its command and answer datagrams, the board simulator answering them, the host
starting the sensor with the configured cut-off, reading its full scales from the board and zeroing it."""

import dataclasses
import socket
import zlib

import numpy as np
import pytest

from hil_rigs import P, LockstepBoardRig
from teleop.drivers import io_board_codec as codec
from teleop.drivers.io_board_transport import IoBoardTransport
from teleop.errors import HardwareError


def test_jr3_command_round_trip_for_every_op_and_cutoff_step():
    rng = np.random.default_rng(3)
    for op in codec.JR3_OPS:
        for _ in range(20):
            seq, t = int(rng.integers(0, 2**32)), int(rng.integers(0, 2**63))
            cutoff = int(rng.integers(0, 65536)) * 0.01
            data = codec.pack_jr3_command(seq, t, op, cutoff)
            assert len(data) == codec.JR3_COMMAND_SIZE == 16 + 3 + 4
            assert codec.datagram_type(data) == codec.TYPE_JR3_COMMAND
            out = codec.unpack_jr3_command(data)
            assert (out.seq, out.host_time_ns, out.op) == (seq, t, op)
            assert out.cutoff_hz == pytest.approx(cutoff, abs=1e-9)


def test_jr3_answer_round_trip():
    rng = np.random.default_rng(4)
    for _ in range(50):
        fields = dict(seq=int(rng.integers(0, 2**32)), host_time_ns=int(rng.integers(0, 2**63)),
                      command_seq=int(rng.integers(0, 2**32)), op=int(rng.integers(1, 6)),
                      result=int(rng.integers(0, 2)), running=bool(rng.integers(0, 2)),
                      cutoff_hz=int(rng.integers(0, 65536)) * 0.01,
                      full_scale_force_n=tuple(int(v) for v in rng.integers(0, 65536, 3)),
                      full_scale_moment_dnm=tuple(int(v) for v in rng.integers(0, 65536, 3)))
        data = codec.pack_jr3_answer(**fields)
        assert len(data) == codec.JR3_ANSWER_SIZE == 16 + 21 + 4
        out = codec.unpack_jr3_answer(data)
        for key, value in fields.items():
            assert getattr(out, key) == pytest.approx(value, abs=1e-9), key


def _with_header(data: bytes, offset: int, value: int) -> bytes:
    """data with one header byte replaced and the CRC made right again."""
    body = bytearray(data[:-4])
    body[offset] = value
    return bytes(body) + codec.CRC.pack(zlib.crc32(body))


@pytest.mark.parametrize("unpack,good", [
    (codec.unpack_jr3_command, codec.pack_jr3_command(1, 2, codec.JR3_ZERO)),
    (codec.unpack_jr3_answer, codec.pack_jr3_answer(1, 2, 3, codec.JR3_ZERO, 0, True, 0, (1, 1, 1), (1, 1, 1)))])
def test_bad_jr3_datagrams_are_refused_with_their_reason(unpack, good):
    cases = {"truncated": good[:-1], "oversized": good + b"\0", "bad_crc": good[:-1] + bytes([good[-1] ^ 1]),
             "bad_magic": _with_header(good, 0, 0x45), "bad_version": _with_header(good, 2, codec.VERSION + 1),
             "bad_type": _with_header(good, 3, codec.TYPE_STATE)}
    for reason, data in cases.items():
        with pytest.raises(codec.DatagramError) as e:
            unpack(data)
        assert e.value.reason == reason
    assert codec.datagram_type(good[:15]) is None


def test_bad_jr3_command_arguments_name_what_is_allowed():
    with pytest.raises(ValueError, match=r"JR3 op 9: allowed 1 \(STOP\)"):
        codec.pack_jr3_command(1, 0, 9)
    with pytest.raises(ValueError, match=r"cut-off 700 Hz: allowed 0..655.35 Hz"):
        codec.pack_jr3_command(1, 0, codec.JR3_START, 700)
    with pytest.raises(ValueError, match="full scales"):
        codec.pack_jr3_answer(1, 0, 1, 1, 0, True, 0, (1, 1, 70000), (1, 1, 1))


class _BoardClient:
    """Commands to a board simulator from a plain socket, the simulator stepped by hand."""

    def __init__(self, rig):
        self.rig, self.t = rig, P
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(rig.sim_sock.getsockname())
        self.sock.settimeout(1.0)

    def jr3(self, seq: int, op: int, cutoff_hz: float = 0.0) -> codec.Jr3Answer:
        if op in codec.JR3_OPS:
            self.sock.send(codec.pack_jr3_command(seq, self.t, op, cutoff_hz))
        else:  # what a newer host might send: the codec packs only the ops it knows
            body = codec.JR3_COMMAND.pack(codec.MAGIC, codec.VERSION, codec.TYPE_JR3_COMMAND, seq, self.t, op, 0)
            self.sock.send(body + codec.CRC.pack(zlib.crc32(body)))
        self.rig.board.step(self.t)
        return codec.unpack_jr3_answer(self.sock.recv(2048))

    def state(self) -> codec.State:
        self.rig.io.step(self.t)
        c = self.rig.board.codec
        self.sock.send(c.pack_command(0, self.t, np.zeros(c.n_amp, bool), np.zeros(c.n_amp), 0))
        self.rig.board.step(self.t)
        return c.unpack_state(self.sock.recv(2048))

    def close(self):
        self.sock.close()
        self.rig.close()


@pytest.fixture
def client():
    c = _BoardClient(LockstepBoardRig("slave"))
    yield c
    c.close()


def test_board_starts_stops_and_reports_its_full_scales(client):
    hw = client.rig.hw
    a = client.jr3(1, codec.JR3_START, 125.5)
    assert (a.command_seq, a.op, a.result, a.running) == (1, codec.JR3_START, codec.JR3_DONE, True)
    assert a.cutoff_hz == pytest.approx(125.5)
    assert a.full_scale_force_n == tuple(hw.jr3.full_scale_force_n)
    assert a.full_scale_moment_dnm == tuple(hw.jr3.full_scale_moment_dnm)
    a = client.jr3(2, codec.JR3_SET_FILTER, 31.25)
    assert a.cutoff_hz == pytest.approx(31.25) and a.running
    first = client.state().jr3_frame_counter
    client.t += 10 * P
    assert client.state().jr3_frame_counter - first == (10 * P) // 128_500  # the sensor's frames, not requests
    assert not client.jr3(3, codec.JR3_STOP).running
    assert client.state().jr3_frame_counter == 0  # STOP restarts the counter
    client.t += P
    assert client.state().jr3_frame_counter == P // 128_500
    a = client.jr3(4, 77)
    assert a.result == codec.JR3_UNKNOWN_OP and a.op == 77


def test_board_zero_takes_the_next_frame_and_a_repeated_seq_acts_once(client):
    client.state()
    client.t += P  # the sensor's first samples
    loaded = client.state().jr3_counts
    assert np.abs(loaded).max() > 100  # the tool's weight on the sensor
    client.jr3(5, codec.JR3_ZERO)
    assert np.abs(client.state().jr3_counts).max() == 0  # the frame the offset was taken on reads 0
    client.t += P
    assert np.abs(client.state().jr3_counts.astype(int)).max() < 20  # noise only
    # the host's retry of seq 5 (its answer lost) is answered again, the offset not taken again
    offset = client.rig.board.jr3.offset.copy()
    again = client.jr3(5, codec.JR3_ZERO)
    assert again.command_seq == 5 and client.rig.board.counters["jr3_repeats"] == 1
    client.t += P
    client.state()
    np.testing.assert_array_equal(client.rig.board.jr3.offset, offset)
    client.jr3(6, codec.JR3_STOP)  # the offset is lost on STOP
    client.t += P
    assert np.abs(client.state().jr3_counts).max() > 100


def test_board_drops_and_counts_a_corrupt_jr3_command(client):
    data = codec.pack_jr3_command(1, 0, codec.JR3_ZERO)
    client.sock.send(data[:-1] + bytes([data[-1] ^ 0xFF]))
    client.rig.board.step(0)
    assert client.rig.board.counters["dropped_bad_crc"] == 1
    assert client.rig.board.counters["jr3_commands"] == 0
    client.sock.settimeout(0.05)
    with pytest.raises(socket.timeout):  # no answer to a command the board could not read
        client.sock.recv(2048)


def test_host_starts_the_jr3_with_the_configured_cutoff_and_takes_the_boards_full_scales():
    rig = LockstepBoardRig("slave")
    try:
        # the host's config says other full scales than the sensor has: the device's win
        host_jr3 = dataclasses.replace(rig.hw.jr3, full_scale_force_n=(1, 1, 1), filter_cutoff_hz=62.5)
        transport = IoBoardTransport(dataclasses.replace(rig.hw, jr3=host_jr3), idle=rig._idle)
        transport.configure()
        try:
            board = rig.board
            assert board.jr3.started and board.jr3.cutoff_hz == pytest.approx(62.5)
            assert transport.jr3_cutoff_hz == pytest.approx(62.5)
            np.testing.assert_array_equal(transport.jr3_full_scales, tuple(rig.hw.jr3.full_scale_force_n)
                                          + tuple(rig.hw.jr3.full_scale_moment_dnm))
            assert board.counters["jr3_commands"] == 2  # STOP, START
            assert transport.read(0, P).joints_fresh.all()  # the state of configure() is the first read's
        finally:
            transport.close()
    finally:
        rig.close()


class _FakeBoard:
    """A board on a plain socket that answers states, and JR3 commands only as told (drop the first n, or all)."""

    def __init__(self, rig, drop_jr3: int):
        self.rig, self.drop = rig, drop_jr3
        self.jr3_seqs = []

    def step(self):
        sock, c = self.rig.sim_sock, self.rig.board.codec
        sock.setblocking(False)
        while True:
            try:
                data, addr = sock.recvfrom(2048)
            except BlockingIOError:
                return
            if codec.datagram_type(data) == codec.TYPE_JR3_COMMAND:
                cmd = codec.unpack_jr3_command(data)
                self.jr3_seqs.append(cmd.seq)
                if len(self.jr3_seqs) > self.drop:
                    sock.sendto(codec.pack_jr3_answer(1, cmd.host_time_ns, cmd.seq, cmd.op, 0, True, 0,
                                                      (100, 100, 100), (10, 10, 10)), addr)
                continue
            cmd = c.unpack_command(data)
            sock.sendto(c.pack_state(1 + len(self.jr3_seqs), cmd.host_time_ns, cmd.seq, 0, np.zeros(c.n_enc),
                                     np.zeros(c.n_amp), np.zeros(c.n_amp), np.zeros(6), 0, 0), addr)


def test_a_lost_jr3_answer_is_asked_again_with_the_same_seq():
    rig = LockstepBoardRig("slave")
    fake = _FakeBoard(rig, drop_jr3=2)
    transport = IoBoardTransport(rig.hw, idle=fake.step)
    try:
        transport.configure()
        stop_seq = fake.jr3_seqs[0]
        assert fake.jr3_seqs[:3] == [stop_seq] * 3  # STOP sent three times, the first two answers lost
        assert fake.jr3_seqs[3] == stop_seq + 1  # then START
        np.testing.assert_array_equal(transport.jr3_full_scales, (100, 100, 100, 10, 10, 10))
    finally:
        transport.close()
        rig.close()


def test_a_board_that_never_answers_jr3_commands_fails_configure_naming_the_command():
    rig = LockstepBoardRig("slave")
    fake = _FakeBoard(rig, drop_jr3=10**6)
    transport = IoBoardTransport(rig.hw, idle=fake.step)
    try:
        with pytest.raises(HardwareError, match=r"io_board JR3 STOP: no answer within 1 s"):
            transport.configure()
    finally:
        transport.close()
        rig.close()
