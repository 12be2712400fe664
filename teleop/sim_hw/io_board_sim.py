"""The Ethernet I/O board, simulated: answers each valid command datagram at once with a state datagram
(io_board_codec, the same bytes as the real board) on a UDP socket, over a SimulatedRobotIO.

Board-side watchdog: when no valid command arrived for the command's watchdog period (0 turns it off, and is
counted), every amplifier is disabled and reports AMP_WATCHDOG, latched, until the host re-arms the board with a
command that disables every channel: commands that come back after a trip do not power the joints again. Invalid datagrams (size, magic, version, type, CRC) are dropped and counted, as the board does.
The JR3 (jr3_electronics.py, as behind the CAN bridge): STOP, START with a cut-off, ZERO, SET_FILTER and
GET_STATE datagrams are answered with the sensor's state and full scales (hardware.jr3.full_scale_*); a repeated
command seq is answered again without acting twice; an unknown op is answered JR3_UNKNOWN_OP. The state
datagrams carry the sensor's counts minus the zero offset and the electronics' frame counter.
Injected faults (hardware.faults): amplifier_fault (the joint's channel reports AMP_FAULT and is off until the
host disables it), datagram_loss (that share of the replies is not sent), crc_corrupt (that share of the
replies goes out with a wrong CRC).

`step(t_ns)`: drain the socket, reply, apply the currents. No sleeping: the sim-hw process or a test drives it.
"""

from __future__ import annotations

import socket

import numpy as np

from teleop.drivers import io_board_codec as codec
from teleop.drivers.hardware_config import HardwareConfig
from teleop.drivers.transport import AMP_ENABLED, AMP_FAULT, AMP_WATCHDOG
from teleop.errors import HardwareError
from teleop.sim_hw.fault_schedule import FaultSchedule
from teleop.sim_hw.jr3_electronics import Jr3Electronics

MAX_DATAGRAMS_PER_STEP = 64


class IoBoardSimulator:
    """One side's I/O board on (hardware.io_board.host, port)."""

    def __init__(self, hw: HardwareConfig, io, faults: FaultSchedule | None = None, sock: socket.socket | None = None):
        b = hw.io_board
        self.hw = hw
        self.io = io
        self.codec = codec.IoBoardCodec(b.encoder_channels, b.amplifier_channels)
        self.faults = faults if faults is not None else FaultSchedule(hw.faults)
        self._enc = np.array(b.encoder_channel, dtype=np.intp)
        self._amp = np.array(b.amplifier_channel, dtype=np.intp)
        self._names = [j.name for j in hw.joints]
        if sock is None:
            try:
                family = socket.getaddrinfo(b.host, b.port, type=socket.SOCK_DGRAM)[0][0]
                sock = socket.socket(family, socket.SOCK_DGRAM)
            except OSError as exc:
                raise HardwareError(f"I/O board simulator: hardware.io_board.host = {b.host!r}: {exc}") from exc
            try:
                sock.bind((b.host, b.port))
            except OSError as exc:
                sock.close()
                raise HardwareError(f"I/O board simulator: cannot serve on udp {b.host}:{b.port} "
                                    f"(hardware.io_board.host, port): {exc.strerror or exc}") from exc
        sock.setblocking(False)
        self.sock = sock
        self._buf = bytearray(2048)
        self._seq = 0
        self._last_valid_ns: int | None = None
        self.host_cycle_ns: int | None = None  # when the newest valid command came (the host's cycle)
        self._watchdog_ns = b.watchdog_ms * 1_000_000
        self._tripped = False
        self._enable = np.zeros(self.codec.n_amp, dtype=bool)
        self._current = np.zeros(self.codec.n_amp)
        self._faulted = np.zeros(self.codec.n_amp, dtype=bool)
        self._t0_ns: int | None = None
        self._latched = False  # whether any channel's amplifier fault is latched (_faulted.any())
        self._applied = False  # whether the robot holds the board's present amplifier state (io.apply)
        # the usual wiring, channel i = joint i on every channel: no gather or scatter between joints and channels
        n = len(self._names)
        self._identity_amp = self.codec.n_amp == n and self._amp.tolist() == list(range(n))
        self._identity_enc = self.codec.n_enc == n and self._enc.tolist() == list(range(n))
        self._status_cache: dict[tuple, np.ndarray] = {}
        self.jr3 = Jr3Electronics()
        self._full_scales = (tuple(hw.jr3.full_scale_force_n), tuple(hw.jr3.full_scale_moment_dnm))
        self._jr3_last: tuple[int, bytes] | None = None  # (command seq, its answer): a repeat is answered again
        self.counters = {f"dropped_{r}": 0 for r in codec.DROP_REASONS}
        self.counters.update(commands=0, replies=0, replies_lost=0, replies_corrupted=0, watchdog_trips=0,
                             watchdog_off=0, jr3_commands=0, jr3_repeats=0)

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    @property
    def watchdog_tripped(self) -> bool:
        return self._tripped

    def step(self, t_ns: int) -> None:
        """Serve the commands that came since the last step at time t_ns, then apply the amplifiers' state."""
        if self._t0_ns is None:
            self._t0_ns = t_ns
        t_s = (t_ns - self._t0_ns) * 1e-9
        amp_faults = self.faults.has("amplifier_fault") or self._latched
        if amp_faults:
            for i, name in enumerate(self._names):
                if self.faults.active("amplifier_fault", t_s, name) is not None and not self._faulted[self._amp[i]]:
                    self._faulted[self._amp[i]] = True
                    self._latched = True
        for _ in range(MAX_DATAGRAMS_PER_STEP):
            try:
                nbytes, addr = self.sock.recvfrom_into(self._buf)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                continue
            data = memoryview(self._buf)[:nbytes]
            if codec.datagram_type(data) == codec.TYPE_JR3_COMMAND:
                self._jr3_command(data, t_ns, addr)
                continue
            try:
                cmd = self.codec.unpack_command(data)
            except codec.DatagramError as exc:
                self.counters["dropped_" + exc.reason] += 1
                continue
            self.counters["commands"] += 1
            self._last_valid_ns = self.host_cycle_ns = t_ns
            self._watchdog_ns = cmd.watchdog_ms * 1_000_000
            if cmd.watchdog_ms == 0:
                self.counters["watchdog_off"] += 1
            if self._tripped and not cmd.enable.any():
                self._tripped = False  # the host re-arms a tripped watchdog by disabling every channel
            if amp_faults:  # a latched amplifier fault clears when the host disables that channel (unless still injected)
                self._faulted &= cmd.enable | self._fault_forced(t_s)
                self._enable[:] = cmd.enable & ~self._faulted & (not self._tripped)
                self._latched = bool(self._faulted.any())
            else:  # nothing ever latched: _faulted stays all False
                np.logical_and(cmd.enable, not self._tripped, out=self._enable)
            self._current[:] = np.where(self._enable, cmd.current_a, 0.0)
            self._applied = False
            self._reply(cmd, t_ns, t_s, addr)
        if (self._last_valid_ns is not None and self._watchdog_ns > 0 and not self._tripped
                and t_ns - self._last_valid_ns > self._watchdog_ns):
            self._tripped = True
            self.counters["watchdog_trips"] += 1
            self._enable[:] = False
            self._current[:] = 0.0
            self._applied = False
        if not self._applied:  # the robot holds what it was last given: only a change is applied
            if self._identity_amp:
                self.io.apply(self._current, self._enable)
            else:
                self.io.apply(self._current[self._amp], self._enable[self._amp])
            self._applied = True

    def _jr3_command(self, data, t_ns: int, addr) -> None:
        try:
            cmd = codec.unpack_jr3_command(data)
        except codec.DatagramError as exc:
            self.counters["dropped_" + exc.reason] += 1
            return
        if self._jr3_last is not None and self._jr3_last[0] == cmd.seq:
            self.counters["jr3_repeats"] += 1  # the host's retry: its answer was lost; do not act twice
            answer = self._jr3_last[1]
        else:
            self.counters["jr3_commands"] += 1
            result = codec.JR3_DONE
            e = self.jr3
            if cmd.op == codec.JR3_STOP:
                e.stop(t_ns)
            elif cmd.op == codec.JR3_START:
                e.start(cmd.cutoff_hz)
            elif cmd.op == codec.JR3_ZERO:
                e.zero()
            elif cmd.op == codec.JR3_SET_FILTER:
                e.cutoff_hz = cmd.cutoff_hz
            elif cmd.op != codec.JR3_GET_STATE:
                result = codec.JR3_UNKNOWN_OP
            self._seq = (self._seq + 1) & 0xFFFFFFFF
            answer = codec.pack_jr3_answer(self._seq, cmd.host_time_ns, cmd.seq, cmd.op, result, e.started,
                                           e.cutoff_hz, *self._full_scales)
            self._jr3_last = (cmd.seq, answer)
        try:
            self.sock.sendto(answer, addr)
        except OSError:
            self.counters["replies_lost"] += 1

    def _fault_forced(self, t_s: float) -> np.ndarray:
        forced = np.zeros(self.codec.n_amp, dtype=bool)
        for i, name in enumerate(self._names):
            if self.faults.active("amplifier_fault", t_s, name) is not None:
                forced[self._amp[i]] = True
        return forced

    def _status(self) -> np.ndarray:
        # a handful of distinct states in a run: each computed once (read only)
        key = (self._enable.tobytes(), self._faulted.tobytes(), self._tripped)
        status = self._status_cache.get(key)
        if status is None:
            status = np.where(self._enable, AMP_ENABLED, 0).astype(np.uint8)
            status[self._faulted] |= AMP_FAULT
            if self._tripped:
                status |= AMP_WATCHDOG
            status.setflags(write=False)
            if len(self._status_cache) < 1024:
                self._status_cache[key] = status
        return status

    def _reply(self, cmd: codec.Command, t_ns: int, t_s: float, addr) -> None:
        if self.faults.hit("datagram_loss", t_s):
            self.counters["replies_lost"] += 1
            return
        if self._identity_enc:
            counts = self.io.encoder_counts()
        else:
            counts = np.zeros(self.codec.n_enc, dtype=np.int64)
            counts[self._enc] = self.io.encoder_counts()
        actual = getattr(self.io, "measured_current_a", None)
        if self._identity_amp:
            measured = actual if actual is not None else self._current
        else:
            measured = np.zeros(self.codec.n_amp)
            measured[self._amp] = actual if actual is not None else self._current[self._amp]
        jr3_counts, _, error = self.io.jr3_sample()
        jr3_counts = self.jr3.output(jr3_counts)
        frame = self.jr3.frame_counter(t_ns)
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        data = self.codec.pack_state(self._seq, cmd.host_time_ns, cmd.seq, t_ns, counts, self._status(), measured,
                                     jr3_counts, frame, error)
        if self.faults.hit("crc_corrupt", t_s):
            self.counters["replies_corrupted"] += 1
            data = data[:-1] + bytes([data[-1] ^ 0xFF])
        try:
            self.sock.sendto(data, addr)
            self.counters["replies"] += 1
        except OSError:
            self.counters["replies_lost"] += 1
