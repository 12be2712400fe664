"""The non-blocking UDP endpoint of one side (DESIGN.md section 7).

`poll(t_ns)` drains the socket and returns the newest valid packet of the cycle (or None); `send` stamps,
signs and sends one packet. Datagrams from any address but the configured peer are counted
('foreign_source') and dropped before they are parsed. Nothing blocks and nothing raises on what the network
delivers; a failed send is counted. No threads. With `peer=None` the endpoint follows the first source whose
packet is valid (the echo side of `teleop diag link`), and no other afterwards.
"""

from __future__ import annotations

import socket

from teleop.link.packets import SIZES, Packet
from teleop.link.session import LinkSession


class LinkEndpoint:
    """A bound UDP socket and a LinkSession. Close it (or use it as a context manager)."""

    def __init__(self, local: tuple[str, int], peer: tuple[str, int] | None, session: LinkSession):
        self.session = session
        self.peer = peer
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setblocking(False)
            self._sock.bind(local)
        except OSError:
            self._sock.close()
            raise
        self.local = self._sock.getsockname()
        # one byte more than a packet: a longer datagram shows as oversized, not as a truncated valid packet
        self._rx = bytearray(max(SIZES.values()) + 1)
        self._rx_view = memoryview(self._rx)
        self.send_errors = 0
        self.receive_errors = 0

    @property
    def stats(self):
        return self.session.stats

    def fileno(self) -> int:
        return self._sock.fileno()

    def poll(self, t_ns: int) -> Packet | None:
        """Drain the socket; the newest valid packet that arrived since the last poll, or None. Ends the
        session's cycle (success rate). Real-time safe apart from the decoded packet's small objects."""
        newest = None
        sock, view, session = self._sock, self._rx_view, self.session
        while True:
            try:
                n, source = sock.recvfrom_into(view)
            except BlockingIOError:
                break
            except OSError:  # e.g. an ICMP error reported on the socket: counted, the drain goes on
                self.receive_errors += 1
                continue
            if self.peer is not None and source != self.peer:
                session.stats.reject("foreign_source")
                continue
            packet = session.receive(bytes(view[:n]), t_ns)
            if packet is not None:
                newest = packet
                if self.peer is None:
                    self.peer = source
        session.end_cycle()
        return newest

    def send_bytes(self, packet: bytes | bytearray) -> bool:
        """Send an encoded packet to the peer; False (and counted) if the kernel refused it or no peer yet."""
        if self.peer is None:
            return False
        try:
            self._sock.sendto(packet, self.peer)
            return True
        except OSError:
            self.send_errors += 1
            return False

    def close(self) -> None:
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
