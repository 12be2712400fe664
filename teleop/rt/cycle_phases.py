"""Where a node's cycle goes: the execution time of each phase of its step, in fixed histograms.

A cycle's step (teleop.rt.node.Node._step) runs, in order: the HAL's read, the link's poll, the devices beside
the arm (the slave's camera head, the master's trackers) with the requests' bookkeeping, the core, the HAL's
write (power and currents), the link's send with its energy statistics, and the recording (the record's fields,
the hand-off to the recorder, state changes, the watchdog). Each is timed with perf_counter_ns at its
boundaries, so the phases partition the step: their means add up to the step's mean execution time, which the
loop's own figure (`cycle_us_*`, wake-up to end of step) contains.

Real-time safe as the loop's statistics are: one Histogram.add per phase and cycle, no allocation.
"""

from __future__ import annotations

from teleop.rt.loop_statistics import Histogram

PHASES = ("hal_read", "link_poll", "devices", "core", "hal_write", "link_send", "record")


class CyclePhases:
    """Per-phase histograms of a node's steps (1 us bins up to `max_us`, as LoopStatistics)."""

    __slots__ = ("histograms",)

    def __init__(self, max_us: int = 10_000):
        self.histograms = tuple(Histogram(max_us) for _ in PHASES)

    def add(self, t0: int, t1: int, t2: int, t3: int, t4: int, t5: int, t6: int, t7: int) -> None:
        """One step's phase boundaries [ns, one monotonic clock]: phase i ran from t_i to t_(i+1)."""
        h = self.histograms
        h[0].add(t1 - t0)
        h[1].add(t2 - t1)
        h[2].add(t3 - t2)
        h[3].add(t4 - t3)
        h[4].add(t5 - t4)
        h[5].add(t6 - t5)
        h[6].add(t7 - t6)

    @property
    def steps(self) -> int:
        return self.histograms[0].count

    def summary(self) -> dict:
        """{phase: {"p50_us", "p99_us", "max_us", "mean_us"}} (an empty dict before the first step)."""
        if self.steps == 0:
            return {}
        out = {}
        for name, h in zip(PHASES, self.histograms):
            s = h.summary_us()
            out[name] = {"p50_us": s["p50_us"], "p99_us": s["p99_us"], "max_us": s["max_us"], "mean_us": s["mean_us"]}
        return out


def phases_text(phases: dict) -> str:
    """One line: each phase's p50 / p99 [us]."""
    return "  cycle phases p50 / p99 us: " + ", ".join(
        f"{name} {p['p50_us']:.0f} / {p['p99_us']:.0f}" for name, p in phases.items())
