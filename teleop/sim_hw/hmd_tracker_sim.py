"""A simulated HMD tracker: a HeadMotion sampled at the tracker's rate, each sample one hmd_codec datagram.

`step(t_ns)` returns the datagrams due up to t_ns (sample times k / rate_hz from the start, the tracker's own
clock = the simulation's), and sends them to `destination` when a socket is given (`open_udp`): the bytes
the host driver decodes are the bytes a tracker sends. `tracking_lost` (fault injection) sends poses without
STATUS_TRACKING. Times are integer nanoseconds passed in; nothing sleeps or reads a clock.
"""

from __future__ import annotations

import socket

from teleop.drivers import hmd_codec as codec
from teleop.sim_hw.head_motion import HeadMotion


class HmdTrackerSim:
    """The tracker of `motion` at rate_hz; start_ns: the simulation time of its first sample."""

    def __init__(self, motion: HeadMotion, rate_hz: float, start_ns: int = 0):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz {rate_hz!r}: allowed > 0")
        self.motion = motion
        self.period_ns = round(1e9 / rate_hz)
        self._next_ns = start_ns
        self._start_ns = start_ns
        self._seq = 0
        self.tracking_lost = False
        self._sock: socket.socket | None = None
        self._destination: tuple[str, int] | None = None
        self.sent = 0

    def open_udp(self, destination: tuple[str, int], source_host: str = "127.0.0.1") -> None:
        """Send each datagram to destination (host, port) from source_host."""
        self.close()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((source_host, 0))
        self._destination = destination

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def step(self, t_ns: int) -> list[bytes]:
        """The datagrams sampled up to t_ns, each also sent when open_udp was called."""
        out = []
        while self._next_ns <= t_ns:
            t_s = (self._next_ns - self._start_ns) * 1e-9
            data = codec.pack_head_pose(self._seq, self._next_ns, self.motion.orientation(t_s).tolist(),
                                        tracking=not self.tracking_lost)
            self._seq = (self._seq + 1) & 0xFFFFFFFF
            self._next_ns += self.period_ns
            out.append(data)
            if self._sock is not None:
                try:
                    self._sock.sendto(data, self._destination)
                    self.sent += 1
                except OSError:
                    pass  # a lost datagram, as on a real network: the host counts the gap as a timeout
        return out
