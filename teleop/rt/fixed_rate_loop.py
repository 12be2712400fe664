"""The fixed-rate loop: a step function called on absolute deadlines of one clock (DESIGN.md sections 3, 8, 11).

Cycle k's deadline is `start_ns + k period_ns` on the clock's own grid, so sleeping never accumulates error (a
relative sleep after each cycle would lose the step's time every cycle). Each cycle the loop sleeps to the
deadline, calls `step(deadline_ns, wake_ns)`, and records the lateness (wake - deadline) and the step's
execution time.

On an overrun (the step ended after the next deadline) the loop never bursts to catch up: it counts the
overrun and the deadlines that have passed, and continues at the first deadline of the grid still ahead, so
the phase of the grid is kept (a peer or a SYNC pattern that follows it stays in step). After a long stall,
more than `resync_after_cycles` deadlines missed at once, the grid is anchored anew at the stall's end and the
next cycle runs at once: the hardware has waited long enough, and the resync is counted. The loop decides no
policy beyond that: the node reads the statistics (the current run of misses) and faults when its bound is
passed (DESIGN.md section 8).

An exception from the step ends the loop and propagates to the caller, with the statistics kept: mapping it to a
safe state is the node's job (DESIGN.md section 8), not the loop's.

Real-time safe: the loop body allocates nothing but CPython's transient ints (the statistics are fixed arrays).
"""

from __future__ import annotations

from typing import Callable, Protocol

from teleop.errors import ConfigError
from teleop.rt.loop_statistics import LoopStatistics


class Clock(Protocol):
    def now_ns(self) -> int: ...

    def sleep_until(self, deadline_ns: int) -> None: ...


def _positive_int(name: str, value, upper: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1 or (upper is not None and value > upper):
        allowed = f"an integer 1 to {upper}" if upper is not None else "an integer >= 1"
        raise ConfigError(f"{name} = {value!r}: allowed {allowed}")
    return value


class FixedRateLoop:
    """Calls `step(deadline_ns, wake_ns)` every `period_ns` on `clock`. `stop()` (from a signal handler, or the
    step itself) ends the loop after the cycle in progress; it is final, so a SIGTERM that arrives before
    run() has begun is not lost (run() then returns at once)."""

    def __init__(self, step: Callable[[int, int], object], period_ns: int, clock: Clock,
                 resync_after_cycles: int = 100, histogram_max_us: int = 10_000):
        self.period_ns = _positive_int("period_ns", period_ns, 10 * 1_000_000_000)
        self.resync_after_cycles = _positive_int("resync_after_cycles", resync_after_cycles)
        self.step, self.clock = step, clock
        self.stats = LoopStatistics(histogram_max_us)
        self.start_ns: int | None = None
        self.next_deadline_ns: int | None = None
        self._stopping = False

    def stop(self) -> None:
        self._stopping = True

    def run(self, cycles: int | None = None, start_ns: int | None = None) -> LoopStatistics:
        """Run `cycles` cycles (None: until stop()); the first deadline is `start_ns` (default: one period from
        now). Returns the statistics, which are also kept in `self.stats` (they accumulate over calls)."""
        if cycles is not None:
            _positive_int("cycles", cycles)
        clock, step, stats = self.clock, self.step, self.stats
        period, resync_after = self.period_ns, self.resync_after_cycles
        deadline = clock.now_ns() + period if start_ns is None else start_ns
        self.start_ns = deadline
        remaining = -1 if cycles is None else cycles
        while remaining != 0 and not self._stopping:
            clock.sleep_until(deadline)
            wake = clock.now_ns()
            step(deadline, wake)
            end = clock.now_ns()
            lateness = wake - deadline
            deadline += period
            missed, resynced = 0, False
            if end > deadline:  # overrun: skip the deadlines that have passed, never run them late in a burst
                missed = (end - deadline + period - 1) // period  # the deadlines before `end`
                if missed > resync_after:
                    deadline, resynced = end, True
                else:
                    deadline += missed * period
            stats.record_cycle(lateness, end - wake, missed, resynced)
            remaining -= 1
        self.next_deadline_ns = deadline
        return stats
