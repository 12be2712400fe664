"""A 1 kHz loop on absolute CLOCK_MONOTONIC deadlines, as a node's, and its grading against the 1 ms budget.

`run_loop` runs the nodes' own FixedRateLoop (clock_nanosleep TIMER_ABSTIME to each deadline) and records how
late each cycle woke; a wake after the next deadline is an overrun, and the deadlines it passed are skipped
(counted as missed cycles), rather than run back to back. `grade_lateness` is pure: the same samples give
the same grade, so the thresholds are tested on synthetic samples.

Thresholds: a cycle's work has a p99 budget of CYCLE_P99_BUDGET_NS (DESIGN.md section 11, whole cycle with HAL
and link I/O), so a wake may be at most `period - CYCLE_P99_BUDGET_NS` late (the slack) for the cycle to end
before the next deadline. Fail: p99 lateness beyond the slack, or more than FAIL_OVERRUN_FRACTION of the cycles
overrun. Warning: any wake beyond the slack or any overrun, or p99 lateness above WARN_P99_NS (a tuned
PREEMPT_RT machine stays well below it; above it the node works with less margin). Otherwise ok.
"""

from __future__ import annotations

import gc
from dataclasses import dataclass

import numpy as np

from teleop.rt.clocks import MonotonicClock
from teleop.rt.fixed_rate_loop import FixedRateLoop

CYCLE_P99_BUDGET_NS = 400_000
WARN_P99_NS = 100_000
FAIL_OVERRUN_FRACTION = 1e-3

OK, WARNING, FAIL = "ok", "warning", "fail"
_RANK = {OK: 0, WARNING: 1, FAIL: 2}


def worst(grades) -> str:
    return max(grades, key=_RANK.__getitem__, default=OK)


@dataclass(frozen=True)
class LoopResult:
    period_ns: int
    lateness_ns: np.ndarray  # (cycles,) wake time minus deadline, >= 0
    missed_cycles: int  # deadlines skipped after overruns
    elapsed_ns: int


def run_loop(period_ns: int, n_cycles: int) -> LoopResult:
    """The node's FixedRateLoop on the monotonic clock (clock_nanosleep TIMER_ABSTIME) for n_cycles, the first
    deadline one period from now, with a step that only records how late it woke; gc is off while it runs."""
    lateness = np.zeros(n_cycles, dtype=np.int64)
    cycle = [0]

    def record(deadline_ns: int, wake_ns: int) -> None:
        lateness[cycle[0]] = wake_ns - deadline_ns
        cycle[0] += 1

    clock = MonotonicClock()
    loop = FixedRateLoop(record, period_ns, clock)
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        start = clock.now_ns()
        stats = loop.run(n_cycles)
        elapsed = clock.now_ns() - start
    finally:
        if gc_was_enabled:
            gc.enable()
    return LoopResult(period_ns, lateness, int(stats.missed_deadlines), int(elapsed))


@dataclass(frozen=True)
class LoopGrade:
    grade: str
    cycles: int
    lateness_us_p50: float
    lateness_us_p99: float
    lateness_us_max: float
    overruns: int  # wakes at or after the next deadline
    beyond_slack: int  # wakes later than the slack (the cycle would overrun with its work at budget)
    missed_cycles: int
    slack_us: float
    reasons: list[str]

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def grade_lateness(lateness_ns: np.ndarray, period_ns: int, missed_cycles: int = 0) -> LoopGrade:
    """Grade wake lateness samples [ns] of a loop of period `period_ns` (see the module's thresholds)."""
    lateness_ns = np.asarray(lateness_ns, dtype=np.int64)
    if lateness_ns.ndim != 1 or len(lateness_ns) == 0:
        raise ValueError(f"lateness_ns: expected a non-empty 1-D array, got shape {lateness_ns.shape}")
    if period_ns <= CYCLE_P99_BUDGET_NS:
        raise ValueError(f"period_ns = {period_ns}: must exceed the cycle budget {CYCLE_P99_BUDGET_NS} ns")
    slack_ns = period_ns - CYCLE_P99_BUDGET_NS
    p50, p99 = (float(v) for v in np.percentile(lateness_ns, [50, 99]))
    worst_ns = int(lateness_ns.max())
    overruns = int(np.count_nonzero(lateness_ns >= period_ns))
    beyond = int(np.count_nonzero(lateness_ns > slack_ns))
    n = len(lateness_ns)
    reasons, grade = [], OK
    if p99 > slack_ns:
        grade = FAIL
        reasons.append(f"p99 lateness {p99 / 1e3:.0f} us leaves less than the {CYCLE_P99_BUDGET_NS / 1e3:.0f} us "
                       f"a cycle needs: more than 1 % of cycles would overrun")
    if overruns > FAIL_OVERRUN_FRACTION * n:
        grade = FAIL
        reasons.append(f"{overruns} of {n} wakes overran the {period_ns / 1e3:.0f} us period "
                       f"(allowed {FAIL_OVERRUN_FRACTION:.1%})")
    if grade == OK:
        if beyond:
            grade = WARNING
            reasons.append(f"{beyond} wakes later than the {slack_ns / 1e3:.0f} us slack (worst "
                           f"{worst_ns / 1e3:.0f} us): with its work at budget such a cycle overruns")
        if p99 > WARN_P99_NS:
            grade = WARNING
            reasons.append(f"p99 lateness {p99 / 1e3:.0f} us above {WARN_P99_NS / 1e3:.0f} us: little margin")
    return LoopGrade(grade, n, round(p50 / 1e3, 1), round(p99 / 1e3, 1), round(worst_ns / 1e3, 1), overruns,
                     beyond, int(missed_cycles), slack_ns / 1e3, reasons)
