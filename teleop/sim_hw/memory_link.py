"""One direction of the in-memory master<->slave link of the lockstep simulation.

A packet sent in cycle k arrives in cycle k + delay_cycles + ceil(latency / period), latency = delay_ms plus,
with jitter, a uniform draw in [0, jitter_ms] per packet (so packets can overtake each other), unless it is
lost (independent loss with the given probability). Every draw comes from one seeded generator, the loss draw
first and the jitter draw only when there is jitter, so a seed gives the same link every run and a link
without jitter draws what it always drew. The receiver drains what has arrived and keeps the packet sent
last, as the UDP endpoint keeps the newest; an overtaken packet that arrives after a newer one was taken is
still handed over, and the LinkSession refuses it as old (counted as reordered), as on the wire. The
lockstep simulation sends the link's encoded packets through it (teleop/link/packets.py), so what arrives is
checked by the same LinkSession as on the wire.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

DEFAULT_PERIOD_NS = 1_000_000


def latency_cycles(latency_ms: float, period_ns: int) -> int:
    """Whole cycles a packet of this network latency waits beyond the exchange's own cycles: the first poll at
    or after its arrival (1e-9 of a cycle of slack, so 10 ms at 1 ms periods is 10 cycles, not 11)."""
    return max(0, math.ceil(latency_ms * 1e6 / period_ns - 1e-9))


class MemoryLink:
    def __init__(self, delay_cycles: int, loss_probability: float, rng: np.random.Generator, *,
                 delay_ms: float = 0.0, jitter_ms: float = 0.0, period_ns: int = DEFAULT_PERIOD_NS):
        if delay_cycles < 1:
            raise ValueError(f"delay_cycles = {delay_cycles}: allowed >= 1 (a packet cannot arrive in the cycle it is sent)")
        if not 0.0 <= loss_probability < 1.0:
            raise ValueError(f"loss_probability = {loss_probability}: allowed 0 <= p < 1")
        if not (math.isfinite(delay_ms) and delay_ms >= 0.0):
            raise ValueError(f"delay_ms = {delay_ms}: allowed >= 0 [ms]")
        if not (math.isfinite(jitter_ms) and jitter_ms >= 0.0):
            raise ValueError(f"jitter_ms = {jitter_ms}: allowed >= 0 [ms]")
        self.delay_cycles = delay_cycles
        self.loss_probability = loss_probability
        self.delay_ms = float(delay_ms)
        self.jitter_ms = float(jitter_ms)
        self.period_ns = int(period_ns)
        # the fewest and most cycles a packet takes, sent to received
        self.min_cycles = delay_cycles + latency_cycles(self.delay_ms, self.period_ns)
        self.max_cycles = delay_cycles + latency_cycles(self.delay_ms + self.jitter_ms, self.period_ns)
        self._rng = rng
        self._in_flight: list = []  # heap of (arrival cycle, send cycle, packet)
        self.sent = 0
        self.lost = 0
        self.delivered = 0

    def draw(self, cycle: int) -> int | None:
        """The arrival cycle of the packet sent in `cycle`, or None if it is lost: the seeded draws, in order."""
        self.sent += 1
        if self.loss_probability and self._rng.random() < self.loss_probability:
            self.lost += 1
            return None
        if not self.jitter_ms:
            return cycle + self.min_cycles
        latency_ms = self.delay_ms + self.jitter_ms * self._rng.random()
        return cycle + self.delay_cycles + latency_cycles(latency_ms, self.period_ns)

    def send(self, cycle: int, packet) -> None:
        arrival = self.draw(cycle)
        if arrival is not None:
            heapq.heappush(self._in_flight, (arrival, cycle, packet))

    def receive(self, cycle: int):
        """The packet sent last of those that have arrived by `cycle` and not been received before, or None."""
        newest, newest_sent = None, -1
        while self._in_flight and self._in_flight[0][0] <= cycle:
            _, sent, packet = heapq.heappop(self._in_flight)
            self.delivered += 1
            if sent > newest_sent:
                newest, newest_sent = packet, sent
        return newest
