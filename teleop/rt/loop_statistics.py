"""Per-cycle statistics of the fixed-rate loop, kept without allocation: fixed histograms and counters.

Lateness (wake-up time minus the cycle's deadline) and execution time go into 1 us bins up to a bound, with an
overflow bin and the exact maximum beside it, as `cyclictest -h` keeps its histogram; percentiles are read from
the bins the same way as from cyclictest's, so the two compare bin for bin. Recording a cycle only increments
array slots and counters: the memory in use does not grow with the number of cycles.
"""

from __future__ import annotations

from array import array

from teleop.errors import ConfigError

NS_PER_US = 1000


class Histogram:
    """Counts of integer-nanosecond samples in 1 us bins [0, max_us); larger samples in one overflow bin, negative
    ones in bin 0 (with the true minimum kept)."""

    __slots__ = ("max_us", "_counts", "count", "max_ns", "min_ns", "sum_ns")

    def __init__(self, max_us: int = 10_000):
        if isinstance(max_us, bool) or not isinstance(max_us, int) or max_us < 1:
            raise ConfigError(f"histogram max_us = {max_us!r}: allowed an integer >= 1")
        self.max_us = max_us
        self._counts = array("q", bytes(8 * (max_us + 1)))  # the last slot is the overflow bin
        self.count = 0
        self.max_ns = -(1 << 62)
        self.min_ns = 1 << 62
        self.sum_ns = 0

    def add(self, value_ns: int) -> None:
        """Real-time safe: no allocation beyond CPython's small-int arithmetic."""
        i = value_ns // NS_PER_US
        if i < 0:
            i = 0
        elif i > self.max_us:
            i = self.max_us
        self._counts[i] += 1
        self.count += 1
        self.sum_ns += value_ns
        if value_ns > self.max_ns:
            self.max_ns = value_ns
        if value_ns < self.min_ns:
            self.min_ns = value_ns

    def add_counts(self, counts_by_us: dict[int, int]) -> None:
        """Fill from a histogram of whole microseconds (cyclictest's): bin -> count. Not for the loop."""
        for us, n in counts_by_us.items():
            if n:
                self._counts[min(max(us, 0), self.max_us)] += n
                self.count += n
                self.sum_ns += us * NS_PER_US * n
                self.max_ns = max(self.max_ns, us * NS_PER_US)
                self.min_ns = min(self.min_ns, us * NS_PER_US)

    def merge(self, other: "Histogram") -> None:
        """Add another histogram of the same bins (runs made in rounds). Not for the loop."""
        if other.max_us != self.max_us:
            raise ValueError(f"histograms of {self.max_us} and {other.max_us} bins cannot be merged")
        for i, n in enumerate(other._counts):
            self._counts[i] += n
        self.count += other.count
        self.sum_ns += other.sum_ns
        self.max_ns = max(self.max_ns, other.max_ns)
        self.min_ns = min(self.min_ns, other.min_ns)

    @property
    def overflows(self) -> int:
        return self._counts[self.max_us]

    def percentile_us(self, q: float) -> float:
        """The smallest whole microsecond b with at least q percent of the samples below b + 1 us (the bin a sample
        falls in is its value rounded down, as in cyclictest). A percentile in the overflow bin is the maximum."""
        if not 0 <= q <= 100:
            raise ValueError(f"percentile q = {q!r}: allowed 0 to 100")
        if self.count == 0:
            return float("nan")
        need = q / 100 * self.count
        seen = 0
        for b in range(self.max_us):
            seen += self._counts[b]
            if seen >= need and seen > 0:
                return float(b)
        return self.max_ns / NS_PER_US

    def summary_us(self) -> dict:
        if self.count == 0:
            return {"samples": 0}
        return {"samples": self.count, "p50_us": self.percentile_us(50), "p99_us": self.percentile_us(99),
                "p99_9_us": self.percentile_us(99.9), "max_us": self.max_ns / NS_PER_US,
                "mean_us": round(self.sum_ns / self.count / NS_PER_US, 3), "overflows": self.overflows}


class LoopStatistics:
    """What a fixed-rate loop reports: lateness and execution-time histograms, overruns (cycles whose step ended
    after the next deadline), the deadlines skipped because of them, the longest run of consecutive missed
    deadlines (the longest time the loop left its work undone, in periods), the current run, and resyncs."""

    __slots__ = ("lateness", "execution", "cycles", "overruns", "missed_deadlines", "miss_run",
                 "longest_miss_run", "resyncs")

    def __init__(self, histogram_max_us: int = 10_000):
        self.lateness = Histogram(histogram_max_us)
        self.execution = Histogram(histogram_max_us)
        self.cycles = 0
        self.overruns = 0
        self.missed_deadlines = 0
        self.miss_run = 0  # deadlines missed in a row up to now (0 after a cycle on time)
        self.longest_miss_run = 0
        self.resyncs = 0

    def record_cycle(self, lateness_ns: int, execution_ns: int, missed: int, resynced: bool) -> None:
        """One cycle: its lateness, its step's execution time, and the deadlines its overrun skipped (0 on time)."""
        self.cycles += 1
        self.lateness.add(lateness_ns)
        self.execution.add(execution_ns)
        if missed:
            self.overruns += 1
            self.missed_deadlines += missed
            self.miss_run += missed
            if self.miss_run > self.longest_miss_run:
                self.longest_miss_run = self.miss_run
            if resynced:
                self.resyncs += 1
        else:
            self.miss_run = 0

    def merge(self, other: "LoopStatistics") -> None:
        """Add the statistics of another run (a benchmark made in rounds). Not for the loop."""
        self.lateness.merge(other.lateness)
        self.execution.merge(other.execution)
        for name in ("cycles", "overruns", "missed_deadlines", "resyncs"):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        self.longest_miss_run = max(self.longest_miss_run, other.longest_miss_run)
        self.miss_run = other.miss_run

    def as_dict(self) -> dict:
        lat, ex = self.lateness.summary_us(), self.execution.summary_us()
        out = {"cycles": self.cycles, "overruns": self.overruns, "missed_deadlines": self.missed_deadlines,
               "longest_miss_run": self.longest_miss_run, "resyncs": self.resyncs}
        out.update({f"lateness_{k}": v for k, v in lat.items() if k != "samples"})
        out.update({f"execution_{k}": v for k, v in ex.items() if k != "samples"})
        return out
