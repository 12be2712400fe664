"""A simulated JR3 CAN bridge (roboticslab-uc3m jr3-mbed-firmware-can), on the frames of drivers/jr3_codec.

Behaviour, with the firmware facts of DESIGN.md §4:
- a frame is for this bridge when the low 7 bits of its id are its node (the opcode is id & 0x780); SYNC
  (0x080, shared with CANopen) makes it send one FORCES and one MOMENTS frame of the same sensor frame, in
  synchronous and asynchronous mode alike (and also before START: the sensor runs from power-on);
- the frame counter counts the sensor's own frames (one per 128.5 us, ~7.8 kHz), not SYNCs, and restarts at
  0 on STOP and RESET;
- START_SYNC (cut-off in 0.01 Hz), START_ASYNC, STOP, ZERO, SET_FILTER, GET_STATE, GET_FS (forces, moments),
  RESET are answered by an ACK (0x100 + node) with the state byte (GET_FS: state + 3 full scales);
- ZERO takes the next sensor frame as the offset (that frame reads 0); the offset is lost on STOP, RESET and
  the first START_ASYNC; counts are the sensor's minus the offset, wrapped at 16 bits; RESET sends no BOOTUP
  (only power-on does);
- the bridge protocol has no error word: an axis the sensor reports saturated is sent at the rail
  (+-16384 counts, the sign of the sensor's clamped count), which the host driver takes as saturation.
Counter, offset and cut-off are the interface electronics' (jr3_electronics.py, shared with the I/O board).
Frames to send are appended to `outbox` as (can id, payload). Times are integer nanoseconds passed in.
"""

from __future__ import annotations

import numpy as np

from teleop.drivers import jr3_codec as jc
from teleop.sim_hw.jr3_electronics import SENSOR_FRAME_NS, Jr3Electronics

__all__ = ["SENSOR_FRAME_NS", "Jr3BridgeSim"]


class Jr3BridgeSim:
    """One bridge at `node`; full scales are the sensor's GET_FS integers (forces [N], moments [dN m])."""

    def __init__(self, node: int, full_scale_force_n, full_scale_moment_dnm):
        if not 1 <= node <= 127:
            raise ValueError(f"JR3 bridge node {node!r}: allowed 1..127")
        self.node = node
        self.full_scale_force_n = tuple(int(v) for v in full_scale_force_n)
        self.full_scale_moment_dnm = tuple(int(v) for v in full_scale_moment_dnm)
        self.outbox: list[tuple[int, bytes]] = [(jc.OP_BOOTUP | node, b"")]
        self.electronics = Jr3Electronics()
        self.asynchronous = False
        self._async_seen = False

    @property
    def started(self) -> bool:
        return self.electronics.started

    @property
    def cutoff_hz(self) -> float:
        return self.electronics.cutoff_hz

    def frame_counter(self, t_ns: int) -> int:
        """The sensor frame counter at t_ns (u16): frames since power-on or the last STOP/RESET."""
        return self.electronics.frame_counter(t_ns)

    def _ack(self, payload: bytes | None = None) -> None:
        state = jc.STATE_READY if self.started else jc.STATE_NOT_INITIALIZED
        self.outbox.append((jc.OP_ACK | self.node, payload if payload is not None else jc.ACK_STATE.pack(state)))

    def receive(self, can_id: int, data: bytes, t_ns: int) -> None:
        """Take one command frame (ids of other nodes, and SYNC, are not handled here)."""
        op, node = jc.split_can_id(can_id)
        if node != self.node:
            return
        e = self.electronics
        if op == jc.OP_START_SYNC and len(data) == jc.CUTOFF.size:
            e.start(jc.unpack_cutoff(data))
            self.asynchronous = False
            self._ack()
        elif op == jc.OP_START_ASYNC and len(data) == jc.START_ASYNC.size:
            if not self._async_seen:
                self._async_seen = True
                e.clear_offset()
            e.start(jc.CUTOFF.unpack(data[:2])[0] * 0.01)
            self.asynchronous = True
            self._ack()
        elif op in (jc.OP_STOP, jc.OP_RESET):
            e.stop(t_ns)
            self._ack()
        elif op == jc.OP_ZERO:
            e.zero()
            self._ack()
        elif op == jc.OP_SET_FILTER and len(data) == jc.CUTOFF.size:
            e.cutoff_hz = jc.unpack_cutoff(data)
            self._ack()
        elif op == jc.OP_GET_STATE:
            self._ack()
        elif op == jc.OP_GET_FS_FORCES:
            self._ack(jc.pack_full_scales(jc.STATE_READY if self.started else jc.STATE_NOT_INITIALIZED,
                                          *self.full_scale_force_n))
        elif op == jc.OP_GET_FS_MOMENTS:
            self._ack(jc.pack_full_scales(jc.STATE_READY if self.started else jc.STATE_NOT_INITIALIZED,
                                          *self.full_scale_moment_dnm))

    def sync(self, t_ns: int, counts: np.ndarray, error_word: int) -> None:
        """A SYNC: one FORCES and one MOMENTS frame of the sensor's latest counts (6,) and error word."""
        raw = np.asarray(counts, dtype=np.int64)
        out = self.electronics.output(raw)
        if error_word & jc.ERROR_SATURATED_ANY:
            for i, bit in enumerate(jc.ERROR_SATURATED_AXIS):
                if error_word & bit:
                    out[i] = jc.COUNTS_FULL_SCALE if raw[i] >= 0 else -jc.COUNTS_FULL_SCALE
        n = self.frame_counter(t_ns)
        forces, moments = jc.pack_sample(out.astype(np.int16), n)
        self.outbox.append((jc.OP_FORCES | self.node, forces))
        self.outbox.append((jc.OP_MOMENTS | self.node, moments))
