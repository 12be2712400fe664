"""The non-blocking UDP endpoint of one side (DESIGN.md section 7).

`poll(t_ns)` drains the socket and returns the newest valid packet of the cycle (or None); `send` stamps,
signs and sends one packet. Datagrams from any address but the configured peer are counted
('foreign_source') and dropped before they are parsed. Nothing blocks and nothing raises on what the network
delivers; a failed send is counted. No threads. With `peer=None` (the echo side of `teleop diag link`) any
source is heard and the endpoint sends to the source of its newest valid packet; a new client's sequence is
taken as the peer's restart (LinkSession), so with a key only holders of the key are answered.
"""

from __future__ import annotations

import socket

from teleop.link.address import bound_udp_socket
from teleop.link.packets import SIZES, Packet
from teleop.link.session import LinkSession

# the most datagrams discard_pending reads: far more than a socket's buffer holds of the link's packets
_DISCARD_MAX = 1 << 16


class LinkEndpoint:
    """A bound UDP socket and a LinkSession. Close it (or use it as a context manager)."""

    def __init__(self, local: tuple[str, int], peer: tuple[str, int] | None, session: LinkSession):
        self.session = session
        self.peer = peer
        self._follow = peer is None
        self._sock = bound_udp_socket(local)
        self.local = self._sock.getsockname()
        # one byte more than a packet: a longer datagram shows as oversized, not as a truncated valid packet
        self._rx = bytearray(max(SIZES.values()) + 1)
        self._rx_view = memoryview(self._rx)
        self.send_errors = 0
        self.receive_errors = 0

    def set_peer(self, peer: tuple[str, int]) -> None:
        """From now on hear only `peer` and send to it (e.g. once a proxy's address is known)."""
        self.peer, self._follow = peer, False

    @property
    def stats(self):
        return self.session.stats

    def fileno(self) -> int:
        return self._sock.fileno()

    def poll(self, t_ns: int, end_cycle: bool = True, max_datagrams: int = 1 << 30) -> Packet | None:
        """Drain the socket; the newest valid packet that arrived since the last poll, or None. Ends the
        session's cycle (success rate) unless end_cycle is False (a caller polling several times in a cycle
        ends it itself with session.end_cycle()); with max_datagrams, at most that many are read (an echo
        side answering each packet reads one at a time). Real-time safe apart from the decoded packet's objects."""
        newest = None
        sock, view, session = self._sock, self._rx_view, self.session
        follow = self._follow
        for _ in range(max_datagrams):
            try:
                n, source = sock.recvfrom_into(view)
            except BlockingIOError:
                break
            except OSError:  # e.g. an ICMP error reported on the socket: counted, the drain goes on
                self.receive_errors += 1
                continue
            if not follow and source != self.peer:
                session.stats.reject("foreign_source")
                continue
            packet = session.receive(bytes(view[:n]), t_ns)
            if packet is not None:
                newest = packet
                if follow:
                    self.peer = source
        if end_cycle:
            session.end_cycle()
        return newest

    def discard_pending(self) -> int:
        """Drop every datagram queued on the socket unread, without the session seeing it; the number dropped.
        A node calls it once, just before its loop's first cycle: what the peer sent while this side started
        up is stale, and a start-up longer than the socket's buffer holds would otherwise count the datagrams
        the kernel dropped meanwhile as lost (the session's first sequence is then the loop's first packet)."""
        dropped = 0
        sock, view = self._sock, self._rx_view
        for _ in range(_DISCARD_MAX):  # bounded: a peer sending faster than this drains never holds it here
            try:
                sock.recv_into(view)
            except BlockingIOError:
                break
            except OSError:  # an ICMP error reported on the socket: nothing queued behind it is lost
                self.receive_errors += 1
                continue
            dropped += 1
        return dropped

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
