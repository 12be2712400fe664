"""A 1 kHz loop on absolute CLOCK_MONOTONIC deadlines, as a node's, and its grading against the 1 ms budget.

`run_loop` sleeps with clock_nanosleep(TIMER_ABSTIME) to each deadline and records how late it woke; a wake
after the next deadline is an overrun, and the deadlines it passed are skipped (counted as missed cycles), as a
node does rather than running the missed cycles back to back. `grade_lateness` is pure: the same samples give
the same grade, so the thresholds are tested on synthetic samples.

Thresholds: a cycle's work has a p99 budget of CYCLE_P99_BUDGET_NS (DESIGN.md section 11, whole cycle with HAL
and link I/O), so a wake may be at most `period - CYCLE_P99_BUDGET_NS` late (the slack) for the cycle to end
before the next deadline. Fail: p99 lateness beyond the slack, or more than FAIL_OVERRUN_FRACTION of the cycles
overrun. Warning: any wake beyond the slack or any overrun, or p99 lateness above WARN_P99_NS (a tuned
PREEMPT_RT machine stays well below it; above it the node works with less margin). Otherwise ok.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import time
from dataclasses import dataclass

import numpy as np

CLOCK_MONOTONIC = 1
TIMER_ABSTIME = 1
EINTR = 4

CYCLE_P99_BUDGET_NS = 400_000
WARN_P99_NS = 100_000
FAIL_OVERRUN_FRACTION = 1e-3

OK, WARNING, FAIL = "ok", "warning", "fail"
_RANK = {OK: 0, WARNING: 1, FAIL: 2}


def worst(grades) -> str:
    return max(grades, key=_RANK.__getitem__, default=OK)


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


@dataclass(frozen=True)
class LoopResult:
    period_ns: int
    lateness_ns: np.ndarray  # (cycles,) wake time minus deadline, >= 0
    missed_cycles: int  # deadlines skipped after overruns
    elapsed_ns: int


def run_loop(period_ns: int, n_cycles: int) -> LoopResult:
    """Wake at n_cycles absolute deadlines `period_ns` apart (the first one period from now); real-time safe:
    nothing is allocated inside the loop and gc is off while it runs."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    nanosleep = libc.clock_nanosleep
    nanosleep.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.c_void_p]
    nanosleep.restype = ctypes.c_int
    ts = _Timespec()
    ts_ref = ctypes.byref(ts)
    now = time.clock_gettime_ns
    lateness = np.zeros(n_cycles, dtype=np.int64)
    missed = 0
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        start = now(CLOCK_MONOTONIC)
        deadline = start
        for k in range(n_cycles):
            deadline += period_ns
            ts.tv_sec, ts.tv_nsec = divmod(deadline, 1_000_000_000)
            while nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, ts_ref, None) == EINTR:
                pass
            t = now(CLOCK_MONOTONIC)
            late = t - deadline
            lateness[k] = late
            if late >= period_ns:  # overrun: skip the deadlines already passed
                skipped = late // period_ns
                missed += skipped
                deadline += skipped * period_ns
        elapsed = now(CLOCK_MONOTONIC) - start
    finally:
        if gc_was_enabled:
            gc.enable()
    return LoopResult(period_ns, lateness, int(missed), int(elapsed))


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
