"""One direction of the in-memory master<->slave link of the lockstep simulation.

A packet sent in cycle k arrives in cycle k + delay_cycles unless it is lost (independent loss with the given
probability, from a seeded generator, so a seed gives the same losses every run). The receiver drains what
has arrived and keeps the newest, as the UDP endpoint does. The lockstep simulation sends the link's encoded
packets through it (teleop/link/packets.py), so what arrives is checked by the same LinkSession as on the wire.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class MemoryLink:
    def __init__(self, delay_cycles: int, loss_probability: float, rng: np.random.Generator):
        if delay_cycles < 1:
            raise ValueError(f"delay_cycles = {delay_cycles}: allowed >= 1 (a packet cannot arrive in the cycle it is sent)")
        if not 0.0 <= loss_probability < 1.0:
            raise ValueError(f"loss_probability = {loss_probability}: allowed 0 <= p < 1")
        self.delay_cycles = delay_cycles
        self.loss_probability = loss_probability
        self._rng = rng
        self._in_flight: deque = deque()
        self.sent = 0
        self.lost = 0
        self.delivered = 0

    def send(self, cycle: int, packet) -> None:
        self.sent += 1
        if self.loss_probability and self._rng.random() < self.loss_probability:
            self.lost += 1
            return
        self._in_flight.append((cycle + self.delay_cycles, packet))

    def receive(self, cycle: int):
        """The newest packet that has arrived by `cycle` and not been received before, or None."""
        newest = None
        while self._in_flight and self._in_flight[0][0] <= cycle:
            newest = self._in_flight.popleft()[1]
            self.delivered += 1
        return newest
