"""Graded reaction to a link that stops delivering (DESIGN.md section 7), as a pure state machine.

Each cycle the receiver reports whether a new valid packet arrived. While the newest one is younger than
`hold_cycles` it is used as it is (a lost packet or two changes nothing); past that the link is LOST: the
slave drops the command (its clutch holds the pose; a later packet re-engages through the clutch) and the
master fades the displayed force to zero over `fade_cycles`.
"""

from __future__ import annotations

OK, HOLDING, LOST = "ok", "holding", "lost"


class LinkFreshness:
    """Age of the newest valid packet [cycles] and what to do about it. Real-time safe."""

    def __init__(self, hold_cycles: int, fade_cycles: int = 1):
        if hold_cycles < 1 or fade_cycles < 1:
            raise ValueError(f"need hold_cycles >= 1 and fade_cycles >= 1, got {hold_cycles}, {fade_cycles}")
        self.hold_cycles = hold_cycles
        self.fade_cycles = fade_cycles
        self.age_cycles = hold_cycles  # nothing received yet: start LOST
        self.received_any = False
        self.lost_events = 0

    def update(self, received: bool) -> str:
        """Advance one cycle; returns the state OK (fresh this cycle), HOLDING or LOST."""
        was_lost = self.state == LOST and self.received_any
        if received:
            self.age_cycles = 0
            self.received_any = True
        else:
            self.age_cycles += 1
            if self.received_any and not was_lost and self.state == LOST:
                self.lost_events += 1
        return self.state

    @property
    def state(self) -> str:
        if self.age_cycles == 0:
            return OK
        return HOLDING if self.age_cycles < self.hold_cycles and self.received_any else LOST

    @property
    def gain(self) -> float:
        """1 while the packets are usable, then down to 0 linearly over fade_cycles (the displayed force)."""
        if not self.received_any:
            return 0.0
        over = self.age_cycles - self.hold_cycles
        if over < 0:
            return 1.0
        return max(0.0, 1.0 - (over + 1) / self.fade_cycles)
