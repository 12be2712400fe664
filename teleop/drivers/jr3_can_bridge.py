"""Host side of the JR3 CAN bridge: set-up (full scales, start with the filter cut-off, zero), then the cycle.

Set-up (not real-time): STOP (a known state, counter at 0), GET_FS forces then moments (the full scales are
the device's, never assumed), START_SYNC with the configured cut-off; each answered by an ACK. ZERO on demand.

Cycle: the bridge answers each SYNC with a FORCES and a MOMENTS frame of one sensor frame. A sample is used
only when both halves carry the same frame counter; a half whose partner never came is dropped
(`jr3_unpaired`), a sample whose counter is not newer than the last one used (mod 2^16, within half the
range) is dropped (`jr3_stale`). The bridge sends no error word: an axis at the rail (|counts| >= 16384) is
reported with its saturation bit (jr3_codec.ERROR_SATURATED_AXIS).
"""

from __future__ import annotations

import numpy as np

from teleop.drivers import can_setup
from teleop.drivers import jr3_codec as jc
from teleop.errors import HardwareError

_FULL_SCALE = jc.COUNTS_FULL_SCALE
_unpack_axes = jc.AXES_FRAME.unpack


class Jr3CanBridge:
    """The bridge `name` at `node`; `cutoff_hz` its low-pass cut-off (0: none)."""

    def __init__(self, name: str, node: int, cutoff_hz: float):
        self.name = name
        self.node = node
        self.cutoff_payload = jc.pack_cutoff(cutoff_hz)
        self.forces_id = jc.OP_FORCES | node
        self.moments_id = jc.OP_MOMENTS | node
        self.ack_id = jc.OP_ACK | node
        self.bootup_id = jc.OP_BOOTUP | node
        self.full_scales = np.zeros(6, dtype=np.int64)
        self.counts: tuple[int, ...] = (0,) * 6  # fx fy fz mx my mz of the last sample used
        self.frame_counter = 0
        self.error_word = 0
        self.fresh = False
        self._forces: tuple[int, int, int, int] | None = None
        self._moments: tuple[int, int, int, int] | None = None
        self._last_used: int | None = None
        self.unpaired = 0
        self.stale = 0
        self.faults: list[str] = []

    def _command(self, bus, op: int, payload: bytes, what: str, idle, ack_size: int = jc.ACK_STATE.size) -> bytes:
        return can_setup.request(bus, op | self.node, payload, self.ack_id, f"{self.name}: {what}", idle,
                                 accept=lambda p: len(p) == ack_size)

    def setup(self, bus, idle=can_setup.sleep_briefly) -> None:
        """STOP, read the full scales, START_SYNC with the cut-off; HardwareError naming the step that failed."""
        self._command(bus, jc.OP_STOP, b"", "STOP", idle)
        fs_f = jc.unpack_full_scales(self._command(bus, jc.OP_GET_FS_FORCES, b"", "GET_FS forces", idle,
                                                   jc.ACK_FULL_SCALES.size))[1:]
        fs_m = jc.unpack_full_scales(self._command(bus, jc.OP_GET_FS_MOMENTS, b"", "GET_FS moments", idle,
                                                   jc.ACK_FULL_SCALES.size))[1:]
        if min(fs_f + fs_m) <= 0:
            raise HardwareError(f"{self.name}: the sensor reports full scales {fs_f} N, {fs_m} dN m (need > 0)")
        self.full_scales[:] = fs_f + fs_m
        self._command(bus, jc.OP_START_SYNC, self.cutoff_payload, "START_SYNC", idle)
        self._last_used = None

    def zero(self, bus, idle=can_setup.sleep_briefly) -> None:
        """ZERO: the bridge takes its next sensor frame as the offset."""
        self._command(bus, jc.OP_ZERO, b"", "ZERO", idle)

    # --- cycle -----------------------------------------------------------------------------------------

    def on_forces(self, data: bytes) -> None:
        if self._forces is not None:
            self.unpaired += 1  # its moments never came
        self._forces = _unpack_axes(data)
        if self._moments is not None:  # else nothing to pair yet (the frame of a cycle that comes first)
            self._pair()

    def on_moments(self, data: bytes) -> None:
        if self._moments is not None:
            self.unpaired += 1
        self._moments = _unpack_axes(data)
        if self._forces is not None:
            self._pair()

    def _pair(self) -> None:
        f, m = self._forces, self._moments
        if f is None or m is None:
            return
        if f[3] != m[3]:  # two samples: keep the newer half, drop the older
            if ((f[3] - m[3]) & 0xFFFF) < 0x8000:
                self._moments = None
            else:
                self._forces = None
            self.unpaired += 1
            return
        self._forces = self._moments = None
        n = f[3]
        if self._last_used is not None and not 0 < ((n - self._last_used) & 0xFFFF) < 0x8000:
            self.stale += 1
            return
        self._last_used = n
        self.counts = axes = (f[0], f[1], f[2], m[0], m[1], m[2])
        err = 0
        if max(axes) >= _FULL_SCALE or min(axes) <= -_FULL_SCALE:  # an axis at the rail (rare): which ones
            for i, v in enumerate(axes):
                if v >= _FULL_SCALE or v <= -_FULL_SCALE:
                    err |= jc.ERROR_SATURATED_AXIS[i]
        self.error_word = err
        self.frame_counter = n
        self.fresh = True

    def on_bootup(self) -> None:
        self.faults.append("bridge rebooted (BOOTUP): stopped, its zero offset lost")
