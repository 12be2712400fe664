"""The one interface between a side's robot hardware and its wire: CAN (drives + JR3 bridge) or the I/O board.

A Transport moves raw values only: encoder counts as received (32-bit, not unwrapped), each joint's amplifier
status bits, JR3 counts with their frame counter and error word, and motor currents [A] out. Turning counts into
angles, counts into a wrench and torques into currents is the robot hardware's job (robot_hardware.py), the same
over every transport.

Lifecycle, called by the robot hardware:
    configure()   not real-time: open buses/sockets, NMT and SDO set-up, JR3 start, full scales read
    activate()    request power: the drives' state machines then step one step per write()
    read/write    the hot path, once per cycle each, never blocking, never raising on bad data from the wire
    deactivate()  remove power (amplifiers disabled), communication stays up
    close()       release everything; idempotent
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

# bits of one joint's amplifier status (RawSample.amp_status); the I/O board sends these bits as they are, the
# CAN transport maps the CiA 402 statusword onto them
AMP_ENABLED = 0x01
"""The amplifier is powered and follows its current setpoint (CiA 402: OPERATION ENABLED)."""
AMP_FAULT = 0x02
"""The amplifier is in its fault state (CiA 402: FAULT or FAULT REACTION ACTIVE)."""
AMP_OVER_CURRENT = 0x04
"""The amplifier limited or cut its current (over-current trip)."""
AMP_WATCHDOG = 0x08
"""The device disabled the amplifier because no valid command came in time (board watchdog, drive heartbeat
consumer)."""


class DeviceFault(NamedTuple):
    """A fault a transport saw this cycle: the device's configured name and why, in words."""

    device: str
    reason: str


@dataclass(slots=True)
class RawSample:
    """What one read() returned: the newest raw values of every device, and what went wrong since the last read.

    counts: (n,) int64, each joint's 32-bit encoder counter as received (signed, not unwrapped).
    amp_status: (n,) uint8, AMP_* bits per joint.
    joints_fresh: (n,) bool, True where a new position arrived this cycle (else counts holds the last one).
    jr3_counts: (6,) int16, fx fy fz mx my mz counts (+-16384 = full scale).
    jr3_frame_counter: the sensor's frame counter of jr3_counts (u16).
    jr3_error_word: the JR3 error word (jr3_codec.ERROR_* bits).
    jr3_fresh: True when a new, complete (paired) JR3 sample arrived this cycle.
    faults: the faults first seen this cycle (a persisting fault is reported once).
    counters: running totals since configure(): dropped frames or datagrams by reason, bus errors, ...
    sample_t_ns: the host time [ns] of the request the positions answer (the SYNC or command datagram that
        made the devices sample them), 0 when unknown; the encoder plausibility check measures the time
        between two positions with it, so a late answer is not mistaken for a jump.
    """

    counts: np.ndarray
    amp_status: np.ndarray
    joints_fresh: np.ndarray
    jr3_counts: np.ndarray
    jr3_frame_counter: int = 0
    jr3_error_word: int = 0
    jr3_fresh: bool = False
    faults: list[DeviceFault] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    sample_t_ns: int = 0

    @classmethod
    def empty(cls, n_joints: int) -> RawSample:
        """A sample with nothing received yet: zero counts, no status, nothing fresh."""
        return cls(counts=np.zeros(n_joints, dtype=np.int64), amp_status=np.zeros(n_joints, dtype=np.uint8),
                   joints_fresh=np.zeros(n_joints, dtype=bool), jr3_counts=np.zeros(6, dtype=np.int16))


class Transport(Protocol):
    """The wire of one side: n joints (encoder + amplifier each) and one JR3."""

    @property
    def n_joints(self) -> int:
        """Number of joints this transport serves."""
        ...

    @property
    def jr3_full_scales(self) -> np.ndarray:
        """(6,) ints: the JR3's full scales as read from the device at configure() (3 forces [N], 3 moments
        [dN m]); jr3_codec.lsb_per_count turns them into physical units."""
        ...

    def configure(self) -> None:
        """Open the buses or sockets and set the devices up; not real-time. Raises teleop.errors.HardwareError
        when a device does not answer or refuses its set-up."""
        ...

    def activate(self) -> None:
        """Request power; the amplifiers come up over the next write() calls (one state-machine step each)."""
        ...

    def deactivate(self) -> None:
        """Remove power from every amplifier; communication stays up, read() goes on."""
        ...

    def close(self) -> None:
        """Release buses and sockets; safe to call twice and before configure()."""
        ...

    def read(self, t_ns: int, period_ns: int) -> RawSample:
        """Drain everything pending without blocking; the newest values. Never raises on bad data from the
        wire: it is dropped and counted in RawSample.counters."""
        ...

    def write(self, t_ns: int, period_ns: int, enable: bool, current_a: np.ndarray) -> None:
        """Send the cycle's commands: amplifiers enabled (or not) with motor currents current_a (n,) [A]
        (the CAN transport converts them to per-mille target torque through each drive's torque constant and
        rated torque 0x6076, then sends the RPDOs and SYNC)."""
        ...

    def zero_jr3(self) -> None:
        """Take the JR3's current reading as its offset (the device's ZERO); not real-time."""
        ...
