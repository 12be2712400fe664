"""An impairment proxy for the link on loopback (this kernel has no netem): delay, jitter, loss, duplication,
reordering and corruption, in both directions, from one seeded generator, with its own counts.

The client (the master) sends to the proxy's address; the proxy forwards to the server (the slave) from the
same socket, so the server's configured peer is the proxy. The client is the first source that is not the
server; datagrams from any other source are counted and dropped. Each datagram meets at most one fate, drawn
in this order: lost, corrupted (one bit flipped), held back to go after the next one (reordered), duplicated
(sent twice), else forwarded; every one that is sent is delayed by delay + uniform(0, jitter).

The counts are those a receiver can check: `reordered` counts intact datagrams sent after an intact later one,
`duplicated` intact datagrams sent again (both counted when sent, so a jitter that reorders is counted too).
A tool, not a 1 kHz node: one process, one select loop, no threads.
"""

from __future__ import annotations

import heapq
import random
import select
import socket
import time
from dataclasses import dataclass, field

from teleop.link.address import bound_udp_socket
from teleop.schema import spec, validate_instance

MAX_DATAGRAM = 65535
HOLD_TIMEOUT_NS = 20_000_000  # a datagram held for reordering goes on its own after this, if nothing follows
_SENT_MEMORY = 4096  # intact indexes remembered per direction, to tell duplicates from reordered ones


@dataclass(frozen=True, kw_only=True)
class Impairment:
    delay_ms: float = spec(0.0, ge=0, le=10000, doc="added one-way delay, each direction [ms]")
    jitter_ms: float = spec(0.0, ge=0, le=10000, doc="uniform extra delay in [0, jitter] [ms]")
    loss: float = spec(0.0, ge=0, le=1, doc="probability a datagram is dropped")
    duplicate: float = spec(0.0, ge=0, le=1, doc="probability a datagram is sent twice")
    reorder: float = spec(0.0, ge=0, le=1, doc="probability a datagram is held back behind the next one")
    corrupt: float = spec(0.0, ge=0, le=1, doc="probability one bit of a datagram is flipped")

    def __post_init__(self):
        validate_instance(self)
        total = self.loss + self.duplicate + self.reorder + self.corrupt
        if total > 1.0:
            raise ValueError(f"loss + duplicate + reorder + corrupt = {total:g}: allowed <= 1 (one fate per datagram)")


@dataclass
class DirectionCounts:
    received: int = 0
    sent: int = 0  # datagrams sent (a duplicate is two)
    lost: int = 0
    corrupted: int = 0
    reordered: int = 0
    duplicated: int = 0
    _max_intact: int = -1
    _intact: set = field(default_factory=set)

    def as_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}


class ImpairmentProxy:
    """Bound at `listen` (port 0: any free port, see .address), forwarding to `forward`. Close it when done."""

    def __init__(self, listen: tuple[str, int], forward: tuple[str, int], impairment: Impairment, seed: int = 0):
        self.forward = forward
        self.impairment = impairment
        self._rng = random.Random(seed)
        self._sock = bound_udp_socket(listen)
        self.address = self._sock.getsockname()
        self.client: tuple[str, int] | None = None
        self.counts = {"to_server": DirectionCounts(), "to_client": DirectionCounts()}
        self.foreign = 0
        self.no_client = 0  # server datagrams dropped before any client had sent
        self.send_errors = 0
        self._queue: list = []  # (due_ns, order, direction, index, data, intact)
        self._order = 0
        self._held: dict[str, tuple | None] = {"to_server": None, "to_client": None}  # (index, data, since_ns)

    def report(self) -> dict:
        return {"listen": f"{self.address[0]}:{self.address[1]}", "forward": f"{self.forward[0]}:{self.forward[1]}",
                "client": None if self.client is None else f"{self.client[0]}:{self.client[1]}",
                "foreign": self.foreign, "no_client": self.no_client, "send_errors": self.send_errors, "in_flight": self.in_flight(),
                **{d: c.as_dict() for d, c in self.counts.items()}}

    def in_flight(self) -> int:
        return len(self._queue) + sum(h is not None for h in self._held.values())

    def run(self, until_ns: int | None = None) -> None:
        """Serve until the monotonic clock reaches until_ns (forever if None); KeyboardInterrupt ends it too."""
        while until_ns is None or time.monotonic_ns() < until_ns:
            self.step(0.05 if until_ns is None else min(0.05, max(0.0, (until_ns - time.monotonic_ns()) * 1e-9)))

    def step(self, max_wait_s: float) -> None:
        """Wait up to max_wait_s for a datagram or the next due one; receive and send what is due."""
        now = time.monotonic_ns()
        wait = max_wait_s
        if self._queue:
            wait = min(wait, max(0.0, (self._queue[0][0] - now) * 1e-9))
        for held in self._held.values():
            if held is not None:
                wait = min(wait, max(0.0, (held[2] + HOLD_TIMEOUT_NS - now) * 1e-9))
        readable, _, _ = select.select([self._sock], [], [], wait)
        if readable:
            self._drain(time.monotonic_ns())
        self._flush(time.monotonic_ns())

    def _drain(self, now: int) -> None:
        while True:
            try:
                data, source = self._sock.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:
                return
            except OSError:
                self.send_errors += 1  # an ICMP error of an earlier send
                continue
            if source == self.forward:
                if self.client is None:
                    self.no_client += 1
                    continue
                direction = "to_client"
            elif self.client is None or source == self.client:
                self.client = source
                direction = "to_server"
            else:
                self.foreign += 1
                continue
            self._admit(direction, data, now)

    def _admit(self, direction: str, data: bytes, now: int) -> None:
        c = self.counts[direction]
        index = c.received
        c.received += 1
        imp, rng = self.impairment, self._rng
        fate, delay = rng.random(), (imp.delay_ms + imp.jitter_ms * rng.random()) * 1e6
        bit = rng.randrange(8 * len(data)) if data else 0
        due = now + int(delay)
        if fate < imp.loss:
            c.lost += 1
            return
        fate -= imp.loss
        if fate < imp.corrupt:
            c.corrupted += 1
            flipped = bytearray(data)
            if flipped:
                flipped[bit >> 3] ^= 1 << (bit & 7)
            self._schedule(due, direction, index, bytes(flipped), intact=False)
            return
        fate -= imp.corrupt
        if fate < imp.reorder and self._held[direction] is None:
            self._held[direction] = (index, data, now)
            return
        fate -= imp.reorder
        self._schedule(due, direction, index, data, intact=True)
        if fate < imp.duplicate:
            self._schedule(due, direction, index, data, intact=True)
        held = self._held[direction]
        if held is not None:  # the held one goes right after this one
            self._held[direction] = None
            self._schedule(due, direction, held[0], held[1], intact=True)

    def _schedule(self, due: int, direction: str, index: int, data: bytes, intact: bool) -> None:
        self._order += 1
        heapq.heappush(self._queue, (due, self._order, direction, index, data, intact))

    def _flush(self, now: int) -> None:
        for direction, held in self._held.items():
            if held is not None and now - held[2] >= HOLD_TIMEOUT_NS:  # nothing came after it: it goes alone
                self._held[direction] = None
                delay = self.impairment.delay_ms * 1e6
                self._schedule(held[2] + int(delay), direction, held[0], held[1], intact=True)
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, index, data, intact = heapq.heappop(self._queue)
            dest = self.forward if direction == "to_server" else self.client
            try:
                self._sock.sendto(data, dest)
            except OSError:
                self.send_errors += 1
                continue
            c = self.counts[direction]
            c.sent += 1
            if intact:
                if index in c._intact:
                    c.duplicated += 1
                elif index < c._max_intact:
                    c.reordered += 1
                    c._intact.add(index)
                else:
                    c._max_intact = index
                    c._intact.add(index)
                if len(c._intact) > 2 * _SENT_MEMORY:
                    c._intact = {i for i in c._intact if i > c._max_intact - _SENT_MEMORY}

    def close(self) -> None:
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

