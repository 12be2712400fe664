"""Graded reaction to a link that stops delivering (DESIGN.md section 7), as a pure state machine.

Each cycle the receiver reports whether a new valid packet arrived. By the age of the newest one:
  OK        fresh this cycle
  HOLDING   younger than damping_after: the last command is used, at the slave carried on by its twist
            (`hold_cycles`, command_hold.py; a lost packet or two change nothing)
  DAMPING   then, until stop_after: still the last command, the slave adds joint damping (`damping_gain` 1)
            and the master starts to fade the displayed force (`gain`, to zero over fade)
  LOST      from stop_after on: the safe stop. The slave drops the command (its clutch disengages and holds
            the pose) with the damping kept; the master displays no force. A packet that comes back is used
            again, and the slave re-engages only through the clutch, which re-anchors at the master's pose
            of that moment: no jump (teleop/controllers/engagement.py).
`LossPolicy` is the configured form (milliseconds): each side's `[link_loss]` (MasterConfig.link_loss,
SlaveConfig.link_loss), which its core runs in the node and in the simulation alike. Pure: no clock; the caller's
cycle is the time base.
"""

from __future__ import annotations

from dataclasses import dataclass

from teleop.schema import spec, validate_instance

OK, HOLDING, DAMPING, LOST = "ok", "holding", "damping", "lost"
STATE_CODES = {OK: 0, HOLDING: 1, DAMPING: 2, LOST: 3}  # the `state` byte of the packets


@dataclass(frozen=True, kw_only=True)
class LossPolicy:
    """The graded reaction to link loss, in milliseconds without a valid packet."""

    damping_after_ms: float = spec(10.0, gt=0, doc="hold the last command this long, then add damping")
    stop_after_ms: float = spec(20.0, gt=0, doc="then the safe stop: the command is dropped (as FCI, 20 ms)")
    fade_ms: float = spec(20.0, gt=0, doc="the master fades the displayed force to zero over this, from damping_after_ms")
    damping_n_m_s_per_rad: float = spec(5.0, ge=0, doc="joint damping the slave adds from damping_after_ms [N m s/rad]")
    extrapolate_hold: bool = spec(True, doc="slave: while holding, carry the last command on by the master's "
                                  "reference twist (command_hold.py); false: hold it as it is")

    def __post_init__(self):
        validate_instance(self)
        if self.damping_after_ms > self.stop_after_ms:
            raise ValueError(f"damping_after_ms = {self.damping_after_ms}: allowed <= stop_after_ms "
                             f"({self.stop_after_ms})")

    def freshness(self, period_ns: int) -> "LinkFreshness":
        """The state machine of this policy for a loop of period_ns [ns] (each time rounded to cycles, >= 1)."""
        cycles = lambda ms: max(1, round(ms * 1e6 / period_ns))  # noqa: E731
        return LinkFreshness(cycles(self.stop_after_ms), cycles(self.fade_ms), cycles(self.damping_after_ms))


class LinkFreshness:
    """Age of the newest valid packet [cycles] and what to do about it. Real-time safe."""

    def __init__(self, stop_cycles: int, fade_cycles: int = 1, damping_cycles: int | None = None):
        damping_cycles = stop_cycles if damping_cycles is None else damping_cycles
        if stop_cycles < 1 or fade_cycles < 1 or not 1 <= damping_cycles <= stop_cycles:
            raise ValueError(f"need stop_cycles >= 1, fade_cycles >= 1 and 1 <= damping_cycles <= stop_cycles, "
                             f"got {stop_cycles}, {fade_cycles}, {damping_cycles}")
        self.stop_cycles = stop_cycles
        self.fade_cycles = fade_cycles
        self.damping_cycles = damping_cycles
        self.age_cycles = stop_cycles  # nothing received yet: start LOST
        self.received_any = False
        self.lost_events = 0  # times the link went LOST after having delivered

    def update(self, received: bool) -> str:
        """Advance one cycle; returns the state OK (fresh this cycle), HOLDING, DAMPING or LOST."""
        if received:
            self.age_cycles = 0
            self.received_any = True
            return OK  # `state` at age 0, without the property's call (every cycle of a working link)
        self.age_cycles += 1
        if self.received_any and self.age_cycles == self.stop_cycles:
            self.lost_events += 1
        return self.state

    @property
    def state(self) -> str:
        age = self.age_cycles
        if age == 0:
            return OK
        if not self.received_any or age >= self.stop_cycles:
            return LOST
        return HOLDING if age < self.damping_cycles else DAMPING

    @property
    def code(self) -> int:
        return STATE_CODES[self.state]

    @property
    def hold_cycles(self) -> int:
        """Cycles to carry the held command on by its twist: its age while HOLDING, then the last HOLDING cycle's
        (no jump back at DAMPING); 0 when fresh or before anything arrived."""
        if not self.received_any:
            return 0
        return min(self.age_cycles, self.damping_cycles - 1)

    @property
    def damping_gain(self) -> float:
        """0 while the command is fresh or held, 1 from DAMPING on (the slave's added damping)."""
        return 1.0 if self.age_cycles >= self.damping_cycles and self.received_any else 0.0

    @property
    def gain(self) -> float:
        """1 while the packets are usable, then down to 0 linearly over fade_cycles (the displayed force), and
        0 from the safe stop on, whichever comes first."""
        if not self.received_any or self.age_cycles >= self.stop_cycles:
            return 0.0
        over = self.age_cycles - self.damping_cycles
        if over < 0:
            return 1.0
        return max(0.0, 1.0 - (over + 1) / self.fade_cycles)
